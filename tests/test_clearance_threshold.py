"""The exact step's threshold (``exact_within`` of ``sample_clearance``,
``MorphGapParams.exact_clearance_within``): every threshold >= 0 gives the same contacts.

References: the simulator's threshold (``EXACT_WITHIN`` = 0.5 m, whose values the exact-distance
tests check) and the bounds themselves (:func:`clearance_bounds`, the value where no exact step
runs). The argument: a part-piece bound never exceeds the exact distance, so a negative exact
distance has a negative bound, below any threshold >= 0, and is refined the same way.
"""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import morphquad as mq
from morphquad.airframe import footprint, load_airframe
from morphquad.envs import MorphGapParams, reset, step
from morphquad.envs.baseline import ScriptedPolicy, scripted_policy, scripted_shape
from morphquad.errors import ConfigError
from morphquad.sim.collision import EXACT_WITHIN, clearance_bounds, sample_clearance
from morphquad.world import Wall, World, pieces, vehicle_parts

# the exact step compiles under jit and vmap, the env step twice (10-40 s each)
pytestmark = pytest.mark.slow

N = 64
THETA_X = jnp.deg2rad(jnp.full(4, 45.0))
WORLD = World(
    walls=[Wall(center_ned=jnp.array([1.0, 0.0, -1.0]), kind="window", width=0.5, height=0.4)]
)


@pytest.fixture(scope="module")
def fp():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mq.ClearanceWarning)  # the H shape's propellers overlap
        return footprint(load_airframe("default"), THETA_X)


def _poses(seed: int = 0):
    """``N`` poses straddling the window's plane (0.3 m after it to 1.2 m before), off its
    centre by up to 0.25 m sideways and 0.2 m vertically: contacts, negative bounds without
    contact, and bounds within 0.5 m all occur (asserted by the tests)."""
    rng = np.random.default_rng(seed)
    c = np.array([1.0, 0.0, -1.0])
    pos = c + np.stack(
        [-rng.uniform(-0.3, 1.2, N), rng.uniform(-0.25, 0.25, N), rng.uniform(-0.2, 0.2, N)], -1
    )
    q = rng.normal(size=(N, 4)) * [1.0, 0.1, 0.1, 0.3]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return jnp.asarray(pos), jnp.asarray(q)


def _clearance(fp, within):
    def one(p, q):
        return sample_clearance(WORLD, vehicle_parts(fp, p, q), within).minimum

    return jax.jit(jax.vmap(one))


def _least_bound(fp):
    pc = pieces(WORLD)

    def one(p, q):
        return jnp.min(clearance_bounds(vehicle_parts(fp, p, q), pc.center, pc.rot, pc.half))

    return jax.jit(jax.vmap(one))


def test_every_threshold_gives_the_same_contacts_and_exact_values_where_refined(fp):
    pos, q = _poses()
    bound = np.asarray(_least_bound(fp)(pos, q))
    ref = np.asarray(_clearance(fp, EXACT_WITHIN)(pos, q))
    # the poses exercise each case: contact, a negative bound without contact, a bound in
    # [0, 0.5) (refined at 0.5 m only), and a bound beyond 0.5 m
    assert np.any(ref < 0) and np.any((bound < 0) & (ref >= 0))
    assert np.any((bound >= 0) & (bound < EXACT_WITHIN)) and np.any(bound >= EXACT_WITHIN)
    for within in (0.0, 0.05):
        got = np.asarray(_clearance(fp, within)(pos, q))
        np.testing.assert_array_equal(got < 0, ref < 0)  # the same contacts
        refined = bound < within
        np.testing.assert_array_equal(got[refined], ref[refined])  # the same exact step
        # elsewhere the value is the least bound (no exact step), never above the exact value
        np.testing.assert_array_equal(got[~refined], bound[~refined])
        assert np.all(got <= ref)


def test_the_threshold_is_validated():
    parts = vehicle_parts(
        footprint(load_airframe("default"), THETA_X), jnp.zeros(3), jnp.array([1.0, 0, 0, 0])
    )
    for bad in (-0.1, float("nan"), "0.1", True):
        with pytest.raises(ConfigError, match="exact_within"):
            sample_clearance(WORLD, parts, bad)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="MorphGapParams.exact_clearance_within"):
        MorphGapParams(exact_clearance_within=-1.0)


def test_an_episode_is_the_same_at_every_threshold():
    # the scripted baseline flies 4 envs through the opening at the env's default (0) and at
    # the simulator's 0.5 m: observations, rewards and flags bit for bit (the clearance only
    # ends an episode through a contact, and the contacts are the same); info["clearance"]
    # equal where the default refined it (negative bound) and never above the 0.5 m value
    runs = []
    keys = jax.random.split(jax.random.PRNGKey(7), 4)
    for within in (0.0, EXACT_WITHIN):
        p = MorphGapParams(exact_clearance_within=within)
        pol = ScriptedPolicy(jnp.asarray(scripted_shape(p)))
        obs, st = jax.jit(jax.vmap(lambda k, p=p: reset(k, p)))(keys)
        f = jax.jit(
            jax.vmap(lambda k, s, o, p=p, pol=pol: step(k, s, scripted_policy(pol, o, p), p))
        )
        rows = []
        for _ in range(300):
            obs, st, rew, term, trunc, info = f(keys, st, obs)
            rows.append((obs, rew, term, trunc, info["clearance"], info["success"]))
        runs.append([np.stack([np.asarray(r[j]) for r in rows]) for j in range(6)])
    (obs0, rew0, term0, trunc0, clr0, ok0), (obs1, rew1, term1, trunc1, clr1, ok1) = runs
    assert ok1.any(axis=0).all()  # every env got through (the wall was passed)
    for a, b in ((obs0, obs1), (rew0, rew1), (term0, term1), (trunc0, trunc1), (ok0, ok1)):
        np.testing.assert_array_equal(a, b)
    assert np.all(clr0 <= clr1) and np.any(clr0 < clr1)  # the thresholds did differ
    np.testing.assert_array_equal(clr0[clr0 < 0], clr1[clr0 < 0])
