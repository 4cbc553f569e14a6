"""The compile- and throughput-driven rewrites of issue 15 compute what the plain code computes.

- :func:`morphquad.plant.rk4_step` (stages 2 to 4 as a loop) equals the classical RK4 step
  written out stage by stage, in value and in ``jax.grad``;
- the Monte-Carlo batch compiled with :data:`morphquad.scalarize.FAST_COMPILE_OPTIONS` gives
  the numbers of XLA's default pipeline (an independent compilation), world clearance included.
"""

from __future__ import annotations

import dataclasses
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import morphquad as mq
from morphquad import plant
from morphquad.frames import quat_normalize


def _rk4_unrolled(
    state: plant.PlantState, inp: plant.PlantInput, dt: float, af: mq.Airframe
) -> plant.PlantState:
    """The classical RK4 step (Butcher tableau 1/2, 1/2, 1; weights 1, 2, 2, 1 over 6)."""
    no_lag = ~(af.rotor_time_constant > 0)
    state = eqx.tree_at(
        lambda s: s.rotor_speed, state, jnp.where(no_lag, inp.rotor_command, state.rotor_speed)
    )

    def f(s: plant.PlantState) -> plant.PlantState:
        return plant.dynamics(s, inp, af)

    def axpy(a: float, x: plant.PlantState, y: plant.PlantState) -> plant.PlantState:
        return jax.tree_util.tree_map(lambda xi, yi: yi + a * xi, x, y)

    k1 = f(state)
    k2 = f(axpy(dt / 2, k1, state))
    k3 = f(axpy(dt / 2, k2, state))
    k4 = f(axpy(dt, k3, state))
    incr = jax.tree_util.tree_map(lambda a, b, c, d: (a + 2 * b + 2 * c + d) / 6, k1, k2, k3, k4)
    new = axpy(dt, incr, state)
    return eqx.tree_at(lambda s: s.quat_wb, new, quat_normalize(new.quat_wb))


def _random_case(seed: int) -> tuple[plant.PlantState, plant.PlantInput]:
    rng = np.random.default_rng(seed)

    def r(n: int) -> jax.Array:
        return jnp.asarray(rng.normal(size=n))

    q = r(4)
    state = plant.PlantState(
        r(3), r(3), q / jnp.linalg.norm(q), r(3), 1000 + 10 * r(4), 0.7 + 0.1 * r(4)
    )
    inp = plant.PlantInput(1000 + 10 * r(4), 0.3 * r(4), r(3), r(3), r(3))
    return state, inp


def test_rk4_loop_equals_the_unrolled_step_and_its_gradient() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the reference vehicle's clearance warning
        af = mq.load_airframe("default")
    for seed in range(3):
        state, inp = _random_case(seed)
        new = jax.jit(lambda s, i: plant.rk4_step(s, i, 1e-3, af))(state, inp)
        ref = jax.jit(lambda s, i: _rk4_unrolled(s, i, 1e-3, af))(state, inp)
        for a, b in zip(
            jax.tree_util.tree_leaves(new), jax.tree_util.tree_leaves(ref), strict=True
        ):
            # the same operations in the same order; XLA's fusion may round differently in
            # the last bit (1e-14 relative: a few ulps, nothing of the method)
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-14, atol=1e-14)

        def loss(
            step: object, mass: jax.Array, s0: plant.PlantState = state, u: plant.PlantInput = inp
        ) -> jax.Array:
            a2 = eqx.tree_at(lambda x: x.body_mass, af, mass)
            s = step(s0, u, 1e-3, a2)  # type: ignore[operator]
            return jnp.sum(s.vel_w**2) + jnp.sum(s.omega_b**2)

        g_new = jax.jit(jax.grad(lambda m: loss(plant.rk4_step, m)))(af.body_mass)
        g_ref = jax.jit(jax.grad(lambda m: loss(_rk4_unrolled, m)))(af.body_mass)
        # same derivative up to rounding of the two compilations (1e-12 relative)
        np.testing.assert_allclose(np.asarray(g_new), np.asarray(g_ref), rtol=1e-12)


@pytest.mark.slow  # two compilations of a batch (about 20 s)
@pytest.mark.parametrize(("name", "layout"), [("gap-slot", "array"), ("paper-case2", "scalar")])
def test_batch_fast_compile_gives_the_default_pipelines_numbers(name: str, layout: str) -> None:
    # The batch compiles with FAST_COMPILE_OPTIONS (XLA's older fusion generator, LLVM -O1);
    # the same function compiled with XLA's defaults is an independent compilation. gap-slot
    # crosses a wall's slot: the clearance's exact step (discs, capsules, boxes) runs there.
    from morphquad.montecarlo import batch

    sc = mq.load_scenario(name)
    sc = dataclasses.replace(sc, duration=min(sc.duration, 1.5))
    vary = {"airframe.body_mass": "scale_normal:0.05"}
    plan = batch._plan(sc, vary)
    base = batch.build_model(sc)
    leaves, _, seeds, _ = batch._chunk_inputs(sc, base, plan, 0, np.arange(8))
    keys = jax.vmap(jax.random.PRNGKey)(jnp.asarray(seeds))
    args = (base, tuple(jnp.asarray(x) for x in leaves), keys, batch._plan_key(plan), True)
    scalar = layout == "scalar"
    fast = batch._run_batched(*args, scalar)
    # XLA's defaults, whatever XLA_FLAGS the suite sets (tests/conftest.py)
    defaults = {"xla_cpu_use_fusion_emitters": True}
    default = eqx.filter_jit(batch._run_batched_impl, compiler_options=defaults)(*args, scalar)
    np.testing.assert_array_equal(np.asarray(fast[1]), np.asarray(default[1]))  # status
    np.testing.assert_array_equal(np.asarray(fast[2]), np.asarray(default[2]))  # step_end
    for k in fast[0]:
        # closed-loop float64 sums of two compilations: rounding only (1e-9 relative, as
        # tests/test_xla_level.py); a miscompiled kernel differs by far more
        np.testing.assert_allclose(
            np.asarray(fast[0][k]), np.asarray(default[0][k]), rtol=1e-9, atol=1e-15, err_msg=k
        )
