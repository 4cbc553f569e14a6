"""``morphquad.envs.reset_done``: the ended envs reset, the others kept, bit for bit.

Reference: the full batched reset followed by a ``where`` on the ended rows (what a rollout
without compaction computes), on the same keys.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from morphquad.envs import MorphGapParams, reset, reset_done, step
from morphquad.envs.autoreset import RESET_DIVISOR
from morphquad.errors import ConfigError

pytestmark = pytest.mark.slow  # the reset compiles under vmap inside a loop (~10 s)

B = 16
SLOTS = math.ceil(B / RESET_DIVISOR)


@pytest.fixture(scope="module")
def setup():
    p = MorphGapParams()
    obs, st = jax.jit(jax.vmap(lambda k: reset(k, p)))(jax.random.split(jax.random.PRNGKey(0), B))
    acts = jnp.zeros((B, p.action_dim), obs.dtype)
    keys = jax.random.split(jax.random.PRNGKey(1), B)
    # one step on: the kept envs differ from any fresh reset
    obs, st, *_ = jax.jit(jax.vmap(lambda k, s, a: step(k, s, a, p)))(keys, st, acts)
    fresh = jax.jit(jax.vmap(lambda k: reset(k, p)))
    compact = jax.jit(lambda k, d, o, s: reset_done(k, d, o, s, p))
    return p, obs, st, fresh, compact


@pytest.mark.parametrize("n_done", [0, 1, SLOTS, SLOTS + 1, B - 1, B])
def test_reset_done_equals_the_full_reset_where_done(setup, n_done):
    # 0: no pass; 1 and SLOTS: one pass; SLOTS + 1: two, the second part-filled; B: all passes
    _, obs, st, fresh, compact = setup
    rng = np.random.default_rng(n_done)
    done = np.zeros(B, bool)
    done[rng.permutation(B)[:n_done]] = True
    keys = jax.random.split(jax.random.PRNGKey(2), B)
    got_obs, got_st = compact(keys, jnp.asarray(done), obs, st)
    o0, s0 = fresh(keys)

    def pick(new, old):
        return jnp.where(jnp.asarray(done).reshape((-1,) + (1,) * (new.ndim - 1)), new, old)

    ref_obs, ref_st = pick(o0, obs), jax.tree_util.tree_map(pick, s0, st)
    np.testing.assert_array_equal(np.asarray(got_obs), np.asarray(ref_obs))
    for g, r in zip(
        jax.tree_util.tree_leaves(got_st), jax.tree_util.tree_leaves(ref_st), strict=True
    ):
        np.testing.assert_array_equal(np.asarray(g), np.asarray(r))
    if 0 < n_done < B:  # the test can fail: kept and reset rows differ
        assert not np.array_equal(np.asarray(o0)[~done], np.asarray(obs)[~done])


def test_reset_done_rejects_a_bad_divisor(setup):
    p, obs, st, _, _ = setup
    keys = jax.random.split(jax.random.PRNGKey(2), B)
    with pytest.raises(ConfigError, match="divisor"):
        reset_done(keys, jnp.zeros(B, bool), obs, st, p, divisor=0)
