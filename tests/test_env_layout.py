"""MorphGap's ``layout="scalar"`` (the control samples through ``scan_scalarized``) against
``layout="array"``: the same values and the same ``jax.grad``.

Source of the expected values: the array layout itself, an independent evaluation of the same
operations. ``scan_scalarized`` changes how the step is laid out for XLA, not what it computes;
only sums (matrix products, reductions) are taken in another order, so the two agree to
rounding (tolerances below).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from morphquad.envs import MorphGapParams, reset, step
from morphquad.errors import ConfigError
from morphquad.scalarize import FAST_COMPILE_OPTIONS

pytestmark = pytest.mark.slow  # two layouts of the batched step: ~40 s of compilation

N_ENVS = 4


def _rollout(params: MorphGapParams, steps: int) -> list[tuple[np.ndarray, ...]]:
    keys = jax.random.split(jax.random.PRNGKey(7), N_ENVS)
    obs, st = jax.jit(jax.vmap(reset, in_axes=(0, None)))(keys, params)
    # env 0 starts 0.3 m before the wall: the clearance's exact step runs in the batch
    pos = st.sim.plant.pos_w.at[0, 0].set(st.episode.opening[0, 0] - 0.3)
    st = eqx.tree_at(lambda s: s.sim.plant.pos_w, st, pos)
    f = jax.jit(jax.vmap(step, in_axes=(0, 0, 0, None)), compiler_options=FAST_COMPILE_OPTIONS)
    acts = jax.random.uniform(
        jax.random.PRNGKey(3), (steps, N_ENVS, params.action_dim), minval=-1.0, maxval=1.0
    )
    out = []
    for a in acts:
        obs, st, rew, term, trunc, info = f(keys, st, a, params)
        out.append(tuple(np.asarray(x) for x in (obs, rew, term, info["clearance"])))
    return out


def test_scalar_layout_matches_array_layout() -> None:
    steps = 6
    arr = _rollout(MorphGapParams(), steps)
    sca = _rollout(MorphGapParams(layout="scalar"), steps)
    for k, (a, s) in enumerate(zip(arr, sca, strict=True)):
        obs_a, rew_a, term_a, clr_a = a
        obs_s, rew_s, term_s, clr_s = s
        # rounding of reordered sums, grown over k x 10 control samples of a stable loop
        np.testing.assert_allclose(obs_s, obs_a, rtol=1e-9, atol=1e-11, err_msg=f"step {k}")
        np.testing.assert_allclose(rew_s, rew_a, rtol=1e-9, atol=1e-11, err_msg=f"step {k}")
        np.testing.assert_array_equal(term_s, term_a)
        np.testing.assert_allclose(clr_s, clr_a, rtol=1e-9, atol=1e-11, err_msg=f"step {k}")


def test_scalar_layout_has_the_same_gradient() -> None:
    def loss(params: MorphGapParams):
        def f(action: jax.Array) -> jax.Array:
            obs, st = reset(jax.random.PRNGKey(1), params)
            obs, st, rew, *_ = step(jax.random.PRNGKey(2), st, action, params)
            return rew + jnp.sum(obs[:3] ** 2)

        return f

    a0 = jnp.array([0.3, -0.2, 0.1, 0.5, -0.5, 0.5, -0.5])
    # one agent step of 2 control samples keeps the reverse-mode compile short
    short = {"agent_dt": 0.004}
    # XLA's fast pipeline: its default one takes minutes on the scalarised reverse pass
    opts = FAST_COMPILE_OPTIONS
    g_arr = jax.jit(jax.grad(loss(MorphGapParams(**short))), compiler_options=opts)(a0)
    g_sca = jax.jit(
        jax.grad(loss(MorphGapParams(layout="scalar", **short))), compiler_options=opts
    )(a0)
    assert np.all(np.isfinite(g_arr)) and np.any(np.asarray(g_arr) != 0)
    # the same derivative rules on reordered sums: agreement to rounding
    np.testing.assert_allclose(g_sca, g_arr, rtol=1e-8, atol=1e-12)


def test_layout_is_validated() -> None:
    with pytest.raises(ConfigError, match="layout"):
        MorphGapParams(layout="scalars")  # type: ignore[arg-type]
