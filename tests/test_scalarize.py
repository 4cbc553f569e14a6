"""The scalarising evaluator (morphquad.scalarize) computes what the function computes.

Reference of every test: the same function evaluated by JAX directly (an independent
evaluation path: no object arrays, XLA's own dot/reduce kernels). Sums are reassociated
(pairwise), so agreement is to rounding (rtol 1e-13), not bitwise.
"""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import morphquad.montecarlo.batch as batch_mod
from morphquad.errors import ConfigError
from morphquad.montecarlo import run_study, scenario_for_run, simulate_batch
from morphquad.observers import GPIObserver
from morphquad.scalarize import COMPILER_OPTIONS, jit_with_barriers, scalarize, scan_scalarized
from morphquad.scenario import load_scenario
from morphquad.sim import simulate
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
    "while_loop": (
        lambda v: jax.lax.while_loop(lambda c: c[0] < 3, lambda c: (c[0] + 1, c[1] * v), (0, v)),
        (V3,),
    ),
    "large_array": (lambda x, v: (x * 2.0).sum() + v, (BIG, V3)),
    "jvp": (lambda v: jax.jvp(lambda x: jnp.sin(x) @ A3 @ x, (v,), (v[::-1],)), (V3,)),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_scalarized_equals_direct(name):
    fun, args = CASES[name]
    expected = fun(*args)
    got = jax.jit(scalarize(fun), compiler_options=COMPILER_OPTIONS)(*args)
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
