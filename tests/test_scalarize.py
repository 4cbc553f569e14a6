"""The scalarising evaluator (morphquad.scalarize) computes what the function computes.

Reference of every test: the same function evaluated by JAX directly (an independent
evaluation path: no object arrays, XLA's own dot/reduce kernels). Sums are reassociated
(pairwise), so agreement is to rounding (rtol 1e-13), not bitwise. Derivatives: the same
function differentiated by JAX directly, exact values where the rule gives them (relu at 0,
a clipping custom_vjp), and central finite differences for the Monte-Carlo gradient.

The suite runs in strict mode (tests/conftest.py sets MORPHQUAD_SCALARIZE_STRICT=1): a model
operation that would fall back to whole arrays fails these tests.
"""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import morphquad.montecarlo.batch as batch_mod
import morphquad.scalarize as scalarize_mod
from morphquad.errors import ConfigError
from morphquad.montecarlo import run_study, scenario_for_run, simulate_batch
from morphquad.montecarlo.batch import batch_run
from morphquad.observers import GPIObserver
from morphquad.scalarize import (
    COMPILER_OPTIONS,
    ScalarizeFallbackError,
    jit_with_barriers,
    scalarize,
    scan_scalarized,
    strict,
)
from morphquad.scenario import load_scenario
from morphquad.sim import build_model, simulate
from test_montecarlo import ATOL, RTOL, SCENARIO, SEED, VARY

RNG = np.random.default_rng(0)
A3 = jnp.asarray(RNG.normal(size=(3, 3)))
A4 = jnp.asarray(RNG.normal(size=(4, 4)))
B = jnp.asarray(RNG.normal(size=(2, 3, 4)))
V3 = jnp.asarray(RNG.normal(size=3))
BIG = jnp.asarray(RNG.normal(size=200))

CASES = {
    "matvec": (lambda a, v: a @ v, (A3, V3)),
    "matmat": (lambda a: a @ a.T @ a, (A4,)),
    "batched_dot": (lambda b: jnp.einsum("bij,bkj->bik", b, b), (B,)),
    "reductions": (
        lambda b: (b.sum(), b.sum((0, 2)), b.max(1), b.min(-1), jnp.prod(b[0], 0)),
        (B,),
    ),
    "structure": (
        lambda b: (
            jnp.concatenate([b[0], b[1, ::-1]], 0).T.reshape(-1, 2),
            jnp.stack([b[0, 0], b[1, 2]], -1),
            jnp.split(b, [1], axis=2)[1].sum(-1),
            jnp.broadcast_to(b[1, :, 1:2], (3, 5)),
            jnp.flip(b, 1)[:, 0],
        ),
        (B,),
    ),
    "elementwise": (
        lambda v: (
            jnp.sin(v) * jnp.cos(v) / (1 + v**2),
            jnp.arctan2(v, 1 - v),
            jnp.where(v > 0, jnp.sqrt(jnp.abs(v)), -jnp.exp(v)),
            jnp.clip(v, -0.5, 0.5),
            jnp.linalg.norm(v),
            jnp.cross(v, v[::-1]),
            v.astype(jnp.float32).astype(jnp.float64),
        ),
        (V3,),
    ),
    "constant_index": (lambda v: v[jnp.array(1)] + v[-1], (V3,)),
    "transposing_reshape": (lambda a: jax.lax.reshape(a, (4, 4), dimensions=(1, 0)) * 2.0, (A4,)),
    "traced_index": (lambda v, k: v[k] * 2.0, (V3, jnp.array(2))),
    "traced_slice_clamped": (
        lambda a, k: (jax.lax.dynamic_slice(a, (k, k - 1), (2, 3)), a[k + 5]),
        (A4, jnp.array(1)),
    ),
    "searchsorted": (
        lambda v, t: jnp.searchsorted(v, t, side="right"),  # a short scan, unrolled
        (jnp.sort(V3), jnp.asarray(0.1)),
    ),
    "bitcast": (lambda v: jax.lax.bitcast_convert_type(v, jnp.int64) % 7, (V3,)),
    "custom_derivatives": (
        lambda v: (jax.nn.relu(v), jax.nn.softplus(v) @ A3, jax.nn.logsumexp(v)),
        (V3,),
    ),
    "while_loop": (
        lambda v: jax.lax.while_loop(lambda c: c[0] < 3, lambda c: (c[0] + 1, c[1] * v), (0, v)),
        (V3,),
    ),
    "large_array": (lambda x, v: (x * 2.0).sum() + v, (BIG, V3)),
    "jvp": (lambda v: jax.jvp(lambda x: jnp.sin(x) @ A3 @ x, (v,), (v[::-1],)), (V3,)),
}


FALLS_BACK = {"while_loop"}
"""Cases with an operation on small arrays that runs whole (strict mode refuses them)."""


@pytest.mark.parametrize("name", sorted(CASES))
def test_scalarized_equals_direct(name):
    fun, args = CASES[name]
    expected = fun(*args)
    sfun = scalarize(fun, strict=False if name in FALLS_BACK else None)
    got = jax.jit(sfun, compiler_options=COMPILER_OPTIONS)(*args)
    for e, g in zip(
        jax.tree_util.tree_leaves(expected), jax.tree_util.tree_leaves(got), strict=True
    ):
        assert np.shape(e) == np.shape(g) and np.asarray(e).dtype == np.asarray(g).dtype
        np.testing.assert_allclose(np.asarray(g), np.asarray(e), rtol=1e-13, atol=1e-15)


def test_scalarized_under_vmap():
    fun = lambda a, v: (a @ v) * jnp.sin(v).sum()  # noqa: E731
    vs = jnp.asarray(RNG.normal(size=(5, 3)))
    expected = jax.vmap(fun, (None, 0))(A3, vs)
    got = jax.jit(jax.vmap(scalarize(fun), (None, 0)), compiler_options=COMPILER_OPTIONS)(A3, vs)
    np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-15)


def test_scan_scalarized_equals_scan_for_an_observer():
    obs = GPIObserver(extended_states=4, bandwidth=50.0, dt=1e-3)
    t = jnp.arange(300) * 1e-3
    ys = jnp.sin(3.0 * t) + 0.1 * t

    def body(state, y):
        new = obs.step(state, y, 0.5, 2.0)
        return new, obs.estimate(new).f

    s0 = obs.init(ys[0])
    ref_state, ref_f = jax.lax.scan(body, s0, ys)
    # a scalar loop (no vmap): XLA fuses a barrier here and cannot compile it; the wrapper
    # compiles it again without barriers and warns
    run = jit_with_barriers(lambda s, y: scan_scalarized(body, s, y))
    with pytest.warns(RuntimeWarning, match="barriers"):
        state, f = run(s0, ys)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the second call goes straight to the safe compile
        run(s0, ys)
    np.testing.assert_allclose(f, ref_f, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(state, ref_state, rtol=1e-11, atol=1e-12)


def test_shared_expensive_values_are_kept_in_memory():
    # s = sin(x) is used by two outputs: with the options the compiled code keeps a barrier
    def fun(x):
        s = jnp.sin(x[0]) * jnp.cos(x[1]) + jnp.sqrt(x[2] ** 2 + 1.0)
        return s * x, s + x

    text = jax.jit(scalarize(fun), compiler_options=COMPILER_OPTIONS).lower(V3).compile().as_text()
    assert "opt-barrier" in text
    plain = jax.jit(scalarize(fun, materialize=None), compiler_options=COMPILER_OPTIONS)
    assert "opt-barrier" not in plain.lower(V3).compile().as_text()


@pytest.mark.slow  # compiles a scalarised batch (~20 s on 2 cores)
def test_scalarized_batch_equals_looped_runs():
    sc = SCENARIO.replace(duration=0.2)
    res = simulate_batch(sc, 2, seed=SEED, vary=VARY, chunk_size=2, layout="scalar")
    for i in range(2):
        single = simulate(scenario_for_run(sc, i, SEED, VARY))
        for name in ("pos_w", "euler", "rotor_command", "est_f", "f_true", "inertia"):
            np.testing.assert_allclose(
                res.logs[name][i], single[name], rtol=RTOL, atol=ATOL, err_msg=name
            )


def _custom_scenario():
    from morphquad.airframe import load_airframe
    from morphquad.disturbances import ForceTorque, Sine, Zero
    from morphquad.sim import ControllerConfig, ObserverConfig, Scenario

    return Scenario(
        name="everything",
        duration=0.1,
        airframe=load_airframe("lagged"),
        force_torque=ForceTorque(
            force=(Sine(0.2, 3.0), Zero(), Zero()), torque=(Zero(), Sine(0.01, 5.0), Zero())
        ),
        controller=ControllerConfig(
            position="adrc", monitors=(ObserverConfig(kind="nleso"), ObserverConfig(kind="eso"))
        ),
    )


@pytest.mark.slow  # one scalarised batch compile per case (~20 s each on 2 cores)
@pytest.mark.parametrize("which", ["gusty", "lagged-hover", "custom"])
def test_scalarized_batch_covers_the_scenario_features(which):
    # wind with turbulence and sensor noise (gusty), rotor lag (lagged-hover), body-frame
    # force and torque, position ADRC and two monitors (custom): scalarised = looped runs
    sc = _custom_scenario() if which == "custom" else load_scenario(which).replace(duration=0.1)
    vary = {"airframe.body_mass": "scale_normal:0.05"}
    res = simulate_batch(sc, 2, seed=3, vary=vary, chunk_size=2, layout="scalar")
    assert np.all(res.ok)
    for i in range(2):
        single = simulate(scenario_for_run(sc, i, 3, vary))
        for name, value in res.logs.items():
            np.testing.assert_allclose(
                value[i], single[name], rtol=RTOL, atol=ATOL, err_msg=f"{which}: {name}"
            )


def test_layout_policy_and_bad_layout(tmp_path):
    sc = SCENARIO  # 400 steps
    assert not batch_mod._scalarized(sc, 1000, 1000)  # 4e5 drone-steps: compile would dominate
    assert batch_mod._scalarized(sc, 60_000, 1000)  # 2.4e7 drone-steps
    assert not batch_mod._scalarized(sc, 60_000, 32)  # chunks too small to vectorise
    assert batch_mod._scalarized(sc, 2, 2, "scalar") and not batch_mod._scalarized(
        sc, 10**6, 1024, "array"
    )
    with pytest.raises(ConfigError, match="layout.*'auto', 'scalar' or 'array'"):
        simulate_batch(sc, 2, layout="fast")  # type: ignore[arg-type]
    run_study(sc, 2, tmp_path, max_chunks=0, layout="array", figures=False, progress=False)
    with pytest.raises(ConfigError, match="another study.*layout"):
        run_study(sc, 2, tmp_path, max_chunks=0, layout="scalar", figures=False, progress=False)


# -- derivatives --------------------------------------------------------------------------------


@jax.custom_vjp
def _clipped_identity(x):
    return x


_clipped_identity.defvjp(lambda x: (x, None), lambda _, g: (jnp.clip(g, -0.1, 0.1),))


@pytest.mark.parametrize("materialize", [12, None])
def test_custom_jvp_rule_survives(materialize):
    # relu's custom_jvp gives 0 at 0; differentiating its primal max(x, 0) would give 0.5
    fun = lambda x: jax.nn.relu(x).sum()  # noqa: E731
    sfun = scalarize(fun, materialize=materialize)
    x0 = jnp.zeros(3)
    np.testing.assert_array_equal(jax.grad(sfun)(x0), np.zeros(3))
    np.testing.assert_array_equal(jax.jit(jax.grad(sfun))(x0), np.zeros(3))
    t = jnp.array([1.0, -2.0, 0.5])
    for x in (x0, jnp.array([0.3, -0.2, 0.0])):
        (p, d), (sp, sd) = jax.jvp(fun, (x,), (t,)), jax.jvp(sfun, (x,), (t,))
        np.testing.assert_array_equal([sp, sd], [p, d])
        np.testing.assert_array_equal(jax.grad(sfun)(x), jax.grad(fun)(x))


@pytest.mark.parametrize("materialize", [12, None])
def test_custom_vjp_rule_survives(materialize):
    # the backward pass clips the cotangent 3 to 0.1; the primal (identity) would give 3
    fun = lambda x: (3.0 * _clipped_identity(x)).sum()  # noqa: E731
    sfun = scalarize(fun, materialize=materialize)
    np.testing.assert_array_equal(jax.grad(sfun)(jnp.zeros(3)), np.full(3, 0.1))
    np.testing.assert_array_equal(jax.jit(jax.grad(sfun))(V3), np.full(3, 0.1))
    with pytest.raises(TypeError, match="custom_vjp"):  # as for the plain function
        jax.jvp(sfun, (V3,), (V3,))


def test_derivatives_of_a_mixed_function_under_vmap():
    def fun(x):
        y = jnp.sin(jax.nn.relu(x - 0.1) * jax.nn.softplus(x)) @ A3 @ x
        return y + jax.nn.logsumexp(x) + jnp.sum(_clipped_identity(x * x) ** 2)

    xs = jnp.asarray(RNG.normal(size=(4, 3)))
    grad = lambda f: jax.jit(jax.vmap(jax.grad(f)))  # noqa: E731
    np.testing.assert_allclose(grad(scalarize(fun))(xs), grad(fun)(xs), rtol=1e-13, atol=1e-15)
    smooth = lambda x: jnp.sin(x) @ A3 @ jax.nn.softplus(x)  # noqa: E731
    np.testing.assert_allclose(
        jax.hessian(scalarize(smooth))(V3), jax.hessian(smooth)(V3), rtol=1e-13, atol=1e-15
    )


def test_derivatives_through_scan_scalarized():
    def body(c, y):
        return c * 0.9 + jax.nn.relu(c - y) + _clipped_identity(c) * y, jnp.sum(c**2)

    def smooth_body(c, y):
        return c * 0.9 + jax.nn.relu(c - y), jnp.sum(c**2)

    def run(c0, scan, body=body):
        final, ys = scan(body, c0, jnp.linspace(0.0, 1.0, 20))
        return final.sum() + ys.sum()

    c0 = jnp.array([0.2, 0.0, -0.3])
    ref = jax.grad(run)(c0, jax.lax.scan)
    np.testing.assert_allclose(jax.grad(run)(c0, scan_scalarized), ref, rtol=1e-13)
    t = jnp.array([1.0, -1.0, 0.5])
    ref_p, ref_t = jax.jvp(lambda c: run(c, jax.lax.scan, smooth_body), (c0,), (t,))
    p, d = jax.jvp(lambda c: run(c, scan_scalarized, smooth_body), (c0,), (t,))
    np.testing.assert_allclose([p, d], [ref_p, ref_t], rtol=1e-13)


# -- strict mode, rule tables, layout policy ----------------------------------------------------


def test_strict_mode_refuses_an_unlisted_fallback(monkeypatch):
    fun, args = CASES["while_loop"]
    with pytest.raises(ScalarizeFallbackError, match="'while'.*_FALLBACK_OK"):
        jax.make_jaxpr(scalarize(fun, strict=True))(*args)
    with strict(False):  # the context decides where the call does not
        jax.make_jaxpr(scalarize(fun))(*args)
        with strict(), pytest.raises(ScalarizeFallbackError):
            jax.make_jaxpr(scalarize(fun))(*args)
    monkeypatch.setenv(scalarize_mod.STRICT_ENV, "0")  # and the environment where neither does
    jax.make_jaxpr(scalarize(fun))(*args)
    monkeypatch.setenv(scalarize_mod.STRICT_ENV, "1")
    with pytest.raises(ScalarizeFallbackError):
        jax.make_jaxpr(scalarize(fun))(*args)
    # a long scan on small arrays is not unrolled: a fallback too
    long_scan = lambda v: jax.lax.scan(lambda c, _: (c * v, None), v, None, length=20)[0]  # noqa: E731
    with pytest.raises(ScalarizeFallbackError, match="'scan'"):
        jax.make_jaxpr(scalarize(long_scan))(V3)


_SLOW = pytest.mark.slow  # ~10 s of tracing each on 2 cores; the first three cover most features


@pytest.mark.parametrize(
    "which",
    [
        "montecarlo",
        "gusty",
        "custom",
        pytest.param("lagged-hover", marks=_SLOW),
        pytest.param("paper-morph", marks=_SLOW),
    ],
)
@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_models_pass_strict_mode(which):
    # tracing only (no compile): every operation of the scalarised model on small arrays has a
    # rule; features: waypoints/searchsorted (montecarlo), wind and noise (gusty), rotor lag,
    # monitors and body-frame force/torque (custom), morphing (paper-morph)
    sc = {"montecarlo": SCENARIO, "custom": _custom_scenario()}.get(which) or load_scenario(which)
    model = build_model(sc.replace(duration=0.01))
    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(2))
    with strict():
        jax.make_jaxpr(
            lambda m: batch_run(model, lambda x: x.airframe.body_mass, m, keys, layout="scalar")
        )(jnp.full(2, model.airframe.body_mass))


def _installed_primitive_names() -> set[str]:
    from jax.extend import core as jcore
    from jax.extend.core import primitives

    mods = (primitives, jax.lax)
    names = {v.name for m in mods for v in vars(m).values() if isinstance(v, jcore.Primitive)}

    # custom_vmap's primitive is exported nowhere: take its name from a traced custom_vmap
    @jax.custom_batching.custom_vmap
    def ident(x: jax.Array) -> jax.Array:
        return x

    ident.def_vmap(lambda axis_size, in_batched, x: (x, in_batched[0]))
    names.update(e.primitive.name for e in jax.make_jaxpr(ident)(1.0).eqns)
    from jax._src import pjit  # reshard's primitive: exported by no public module either

    names.add(pjit.reshard_p.name)
    return names


def test_rule_table_names_exist_in_the_installed_jax():
    # a renamed primitive would silently stop matching its rule (JAX 0.7 renamed pjit to jit)
    names = _installed_primitive_names()
    tables = {
        "_RULES": scalarize_mod._RULES,
        "_ELEMENTWISE": scalarize_mod._ELEMENTWISE,
        "_REDUCERS": scalarize_mod._REDUCERS,
        "_INLINE": scalarize_mod._INLINE,
        "_IDENTITY": scalarize_mod._IDENTITY,
        "_CUSTOM_DERIVATIVES": scalarize_mod._CUSTOM_DERIVATIVES,
        "_EXPENSIVE": scalarize_mod._EXPENSIVE,
        "_FALLBACK_OK": scalarize_mod._FALLBACK_OK,
    }
    missing = {t: sorted(set(v) - names) for t, v in tables.items() if set(v) - names}
    assert not missing, f"not primitives of jax {jax.__version__}: {missing}"


def test_auto_layout_scalarises_on_cpu_only(monkeypatch):
    sc = SCENARIO  # 400 steps: 60 000 runs are 2.4e7 drone-steps, over the threshold
    assert batch_mod._scalarized(sc, 60_000, 1000)
    monkeypatch.setattr(jax, "default_backend", lambda: "gpu")
    assert not batch_mod._scalarized(sc, 60_000, 1000)  # tuned on a CPU; XLA's layout on a GPU
    assert batch_mod._scalarized(sc, 2, 2, "scalar")  # an explicit layout is kept


# -- a Monte-Carlo gradient through a whole scalarised batch -------------------------------------


@pytest.mark.slow  # two gradient compiles of the closed loop (~4.5 min on 2 shared cores)
def test_monte_carlo_gradient_scalarised_equals_array_and_finite_differences():
    model = build_model(SCENARIO.replace(duration=0.2))
    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(2))
    channels = model.controller.attitude
    where = lambda m: (m.airframe.body_mass, *(ch.kp for ch in m.controller.attitude))  # noqa: E731
    spread = jnp.array([1.0, 1.1])  # two runs: nominal and +10 % body mass

    def loss(scales, layout):
        # mean position plus attitude RMSE over the batch, against a scale of the body mass
        # (physical: the plant's; the controller keeps its nominal model) and of the attitude
        # kp of all three channels (controller)
        mass = model.airframe.body_mass * scales[0] * spread
        kps = tuple(ch.kp * scales[1] * jnp.ones(2) for ch in channels)
        metrics, status, _ = batch_run(model, where, (mass, *kps), keys, layout=layout)
        return jnp.mean(metrics["pos_rmse"]) + jnp.mean(metrics["att_rmse"]), status

    x0 = jnp.ones(2)
    g_arr, status = jax.jit(jax.grad(lambda x: loss(x, "array"), has_aux=True))(x0)
    assert np.all(np.asarray(status) == 0)  # every run succeeds: no status switch inside
    g_sc, _ = jax.jit(jax.grad(lambda x: loss(x, "scalar"), has_aux=True))(x0)
    # scalarised vs array: the same operations, sums reassociated (rounding only)
    np.testing.assert_allclose(g_sc, g_arr, rtol=1e-8)
    # central differences, h = 1e-5 relative: the truncation error (h^2 f3 / 6, f3 the third
    # derivative) measured at h = 1e-4 is 8e-6 relative, so ~8e-8 at 1e-5; rounding,
    # eps |f| / (h |f'|), is 2e-12 for the mass and 6e-9 for kp (|f| = 2e-3, f' = 2e-2 and
    # 7e-6): rtol 1e-6 covers both
    f = jax.jit(lambda x: loss(x, "array")[0])
    h = 1e-5
    fd = [(f(x0.at[i].add(h)) - f(x0.at[i].add(-h))) / (2 * h) for i in range(2)]
    np.testing.assert_allclose(g_sc, fd, rtol=1e-6)


@pytest.mark.parametrize(
    "x",
    [
        [3.0, 1.0, 1.0, 5.0, 0.0, 0.0, 7.0, 2.0, 9.0, 9.0, -1.0, -1.0],  # ties: the first wins
        [3.0, np.nan, 1.0, 5.0, 0.0, np.nan, 7.0, 2.0, 9.0, 9.0, -1.0, -1.0],  # the first NaN
        [0.0] * 12,
    ],
)
def test_argmin_argmax_rule_matches_jax(x: list[float]) -> None:
    # expected: jax.numpy's own argmin/argmax on the same array (first index on ties, NaN first)
    def f(v: jax.Array) -> tuple[jax.Array, ...]:
        m = v.reshape(3, 4)
        return jnp.argmin(v), jnp.argmax(v), jnp.argmin(m, axis=1), jnp.argmax(m, axis=0)

    v = jnp.asarray(x)
    batch = jnp.stack([v, v[::-1]])
    for want, got in zip(
        jax.vmap(f)(batch), jax.jit(jax.vmap(scalarize(f, strict=True)))(batch), strict=True
    ):
        np.testing.assert_array_equal(got, want)
