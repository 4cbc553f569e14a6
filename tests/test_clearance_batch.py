"""The per-sample clearance under ``vmap``: the compacted exact step (morphquad.sim.collision).

A batch refines only the part-piece pairs whose bound is under the threshold, each kind of part
(discs, arms, body) gathered in passes of ``ceil(B k REFINED_PIECES / PAIR_DIVISOR)`` slots
(one or several passes, by how many pairs are wanted). The reference of every value is the same function without
``vmap``: a Python loop over the envs calling the jitted single-env clearance, whose
``lax.cond`` runs the exact step exactly for the envs with a bound under ``EXACT_WITHIN``. The
same inputs through the same function must give the same float64 bits, so the comparisons are
exact.
"""

from __future__ import annotations

import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import morphquad as mq
from morphquad.airframe import footprint, load_airframe
from morphquad.sim.collision import (
    EXACT_WITHIN,
    PAIR_DIVISOR,
    REFINED_PIECES,
    clearance_bounds,
    sample_clearance,
)
from morphquad.world import Wall, World, pieces, vehicle_parts

# every test compiles the clearance's exact step, some under vmap and grad (10-30 s each)
pytestmark = pytest.mark.slow

B = 16  # envs in the batch
# one pass of a kind of part holds ceil(B k REFINED_PIECES / PAIR_DIVISOR) wanted pairs
DISC_SLOTS = math.ceil(B * 4 * REFINED_PIECES / PAIR_DIVISOR)
THETA_X = jnp.deg2rad(jnp.full(4, 45.0))


@pytest.fixture(scope="module")
def fp():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mq.ClearanceWarning)  # 5 in propellers overlap at H
        return footprint(load_airframe("default"), THETA_X)


def _world(center: jax.Array) -> World:
    return World(walls=[Wall(center_ned=center, kind="window", width=0.6, height=0.5)])


def _poses(n_near: int, seed: int = 0) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Wall centres, positions and attitudes of ``B`` envs, ``n_near`` of them (at random rows)
    0.1-0.35 m before their wall, the others 1.5-2.5 m before it (every bound above 0.5 m)."""
    rng = np.random.default_rng(seed)
    wall = np.stack([rng.uniform(0.5, 1.5, B), rng.uniform(-0.2, 0.2, B), np.full(B, -1.0)], -1)
    gap = rng.uniform(1.5, 2.5, B)
    near = rng.permutation(B)[:n_near]
    gap[near] = rng.uniform(0.1, 0.35, n_near)
    pos = wall + np.stack([-gap, rng.uniform(-0.3, 0.3, B), rng.uniform(-0.2, 0.2, B)], -1)
    q = rng.normal(size=(B, 4)) * [1.0, 0.15, 0.15, 0.5]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return jnp.asarray(wall), jnp.asarray(pos), jnp.asarray(q)


def _count_near(fp, wall, pos, q) -> int:
    def least_bound(w, p, qq):
        pc = pieces(_world(w))
        return jnp.min(clearance_bounds(vehicle_parts(fp, p, qq), pc.center, pc.rot, pc.half))

    return int(jnp.sum(jax.vmap(least_bound)(wall, pos, q) < EXACT_WITHIN))


def _wanted_disc_pairs(fp, wall, pos, q) -> int:
    """Disc-piece pairs the batch refines: each disc's REFINED_PIECES smallest bounds (a NumPy
    sort, independent of the module's selection) that are under EXACT_WITHIN."""

    def disc_bounds(w, p, qq):
        pc = pieces(_world(w))
        return clearance_bounds(vehicle_parts(fp, p, qq), pc.center, pc.rot, pc.half)[:4]

    b = np.sort(np.asarray(jax.vmap(disc_bounds)(wall, pos, q)), -1)[..., :REFINED_PIECES]
    return int(np.sum(b < EXACT_WITHIN))


def _single(fp):
    def one(w, p, qq):
        c = sample_clearance(_world(w), vehicle_parts(fp, p, qq))
        return c.minimum, c.part, c.obstacle

    return one


@pytest.fixture(scope="module")
def fns(fp):
    one = _single(fp)
    return jax.jit(one), jax.jit(jax.vmap(one)), jax.jit(jax.vmap(one, in_axes=(None, 0, 0)))


@pytest.mark.parametrize("n_near", [0, 1, 2, 3, 5, B - 1, B])
def test_vmapped_clearance_equals_the_per_env_loop_bit_for_bit(fp, fns, n_near):
    single, batched, _ = fns
    wall, pos, q = _poses(n_near)
    if n_near == B:  # the disc pairs need several passes of DISC_SLOTS
        assert _wanted_disc_pairs(fp, wall, pos, q) > 2 * DISC_SLOTS
    # the poses put exactly n_near envs within EXACT_WITHIN: 0 skips the exact step, a few
    # near envs fill part of one pass per kind of part, all of them several passes
    assert _count_near(fp, wall, pos, q) == n_near
    got = batched(wall, pos, q)
    for j in range(B):
        ref = single(wall[j], pos[j], q[j])
        for g, r in zip(got, ref, strict=True):
            np.testing.assert_array_equal(np.asarray(g[j]), np.asarray(r))


@pytest.mark.parametrize("n_near", [1, B])
def test_an_unbatched_world_gives_the_per_env_values(fp, fns, n_near):
    # one world for every env (its pieces unbatched under vmap, the poses batched)
    single, _, shared = fns
    wall, pos, q = _poses(n_near, seed=1)
    pos = pos - wall + wall[0]  # the same offsets from the one wall
    got = shared(wall[0], pos, q)
    for j in range(B):
        ref = single(wall[0], pos[j], q[j])
        for g, r in zip(got, ref, strict=True):
            np.testing.assert_array_equal(np.asarray(g[j]), np.asarray(r))


def test_compaction_keeps_the_exact_values_near_and_the_bounds_far(fp, fns):
    # a compacted near env equals its single-env value, which within EXACT_WITHIN of the wall
    # is the exact step's (below the least bound of a far env: the far rows kept their bounds)
    _, batched, _ = fns
    wall, pos, q = _poses(1, seed=2)
    got = np.asarray(batched(wall, pos, q)[0])
    gap = np.asarray(wall[:, 0] - pos[:, 0])
    assert np.all(got[gap < 1.0] < EXACT_WITHIN) and np.all(got[gap > 1.0] >= EXACT_WITHIN)


def _losses(fp):
    one = _single(fp)

    def loss_one(w, p, qq):
        return one(w, p, qq)[0]

    return loss_one, lambda w, p, qq: jnp.sum(jax.vmap(loss_one)(w, p, qq))


@pytest.mark.parametrize("n_near", [1, B])
def test_the_gradient_under_vmap_is_the_per_env_gradient(fp, n_near):
    # jax.grad goes through the plain conditional (custom_jvp), not the batching rule: the
    # vmapped gradient equals the per-env gradients of the non-vmapped function
    loss_one, _ = _losses(fp)
    grad_one = jax.grad(loss_one, argnums=(0, 1))
    wall, pos, q = _poses(n_near, seed=3)
    got = jax.jit(jax.vmap(grad_one))(wall, pos, q)
    single = jax.jit(grad_one)
    for j in range(B):
        ref = single(wall[j], pos[j], q[j])
        assert np.all(np.isfinite(np.asarray(ref[1])))
        for g, r in zip(got, ref, strict=True):
            np.testing.assert_array_equal(np.asarray(g[j]), np.asarray(r))


@pytest.mark.parametrize("n_near", [1, B])
def test_the_gradient_of_a_vmapped_loss(fp, n_near):
    # the gradient of a loss summed over the batch is each env's gradient (the envs share
    # nothing): expected values from the non-vmapped function, env by env. The custom_jvp
    # rule's tangent is a select, not a lax.cond, which JAX 0.10.2 cannot transpose once the
    # rule is vmapped inside grad ("Transpose rule for stop_gradient")
    loss_one, loss_batch = _losses(fp)
    wall, pos, q = _poses(n_near, seed=3)
    got = jax.jit(jax.grad(loss_batch, argnums=(0, 1)))(wall, pos, q)
    single = jax.jit(jax.grad(loss_one, argnums=(0, 1)))
    for j in range(B):
        ref = single(wall[j], pos[j], q[j])
        for g, r in zip(got, ref, strict=True):
            assert np.all(np.isfinite(np.asarray(r)))
            # the same operations per env; XLA may fuse the batched reverse pass differently
            np.testing.assert_allclose(np.asarray(g[j]), np.asarray(r), rtol=1e-12, atol=1e-14)
