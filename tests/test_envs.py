"""MorphGap (morphquad.envs): parameters, Gymnasium conformance, the JAX core, the physics.

The compile-heavy tests (each compiled env costs 10-30 s on two cores) share one task,
``TASK``, and its compiled functions through module-scoped fixtures; they are marked slow.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import textwrap

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import morphquad as mq
from morphquad.envs import (
    REWARD_TERMS,
    MorphGapParams,
    RewardWeights,
    true_observation,
)
from morphquad.envs.evaluate import wilson_interval
from morphquad.errors import ConfigError

gymnasium = pytest.importorskip("gymnasium")

from morphquad.envs.gym import MorphGapEnv, MorphGapVectorEnv, compiled_functions  # noqa: E402

# One task for every compiled test: a short episode and a near wall, so that a timeout and a
# contact both happen within its 40 steps (0.8 s).
TASK = {"wall_distance_range": (0.45, 0.55), "max_episode_steps": 40}


# --------------------------------------------------------------------------------------------
# Light tests (no compilation)


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"width_range": (0.3, 0.2)}, "MorphGapParams.width_range"),
        ({"width_range": (-0.1, 0.2)}, "MorphGapParams.width_range[0]"),
        ({"rotor_lag_range": (0.0,)}, "MorphGapParams.rotor_lag_range"),
        ({"action_mode": "rate"}, "MorphGapParams.action_mode"),
        ({"agent_dt": 0.021}, "MorphGapParams.agent_dt"),
        ({"observation_delay_range": (0.0, 0.1)}, "MorphGapParams.observation_delay_range"),
        ({"physics_substeps": 0}, "MorphGapParams.physics_substeps"),
        ({"drag_coeffs": (0.1, 0.1)}, "MorphGapParams.drag_coeffs"),
    ],
)
def test_bad_parameters_are_refused_by_name(kw, field):
    with pytest.raises(ConfigError) as err:
        MorphGapParams(**kw)
    assert err.value.field == field


def test_reward_weights_are_validated():
    with pytest.raises(ConfigError, match="RewardWeights.crash"):
        RewardWeights(crash=-1.0)


def test_action_mode_suggests_the_closest_name():
    with pytest.raises(ConfigError, match="did you mean 'rates'"):
        MorphGapParams(action_mode="rate")


def test_dimensions_of_each_variant():
    # 21 state and geometry entries plus the last action (docs/morphgap.md, "Observations")
    for kw, act in (({}, 7), ({"rigid": True}, 3), ({"action_mode": "rates"}, 8)):
        p = MorphGapParams(**kw)
        assert p.action_dim == act
        assert p.obs_dim == 21 + act
    p = MorphGapParams()
    assert p.samples_per_step == 10  # 20 ms / 2 ms
    assert p.delay_buffer == 5  # 80 ms / 20 ms + 1
    # physics at 1 kHz: 2 RK4 steps per 2 ms control sample
    assert p.physics_substeps / p.control_dt == pytest.approx(1000.0)


def test_ids_are_registered_on_import_of_envs():
    assert "morphquad/MorphGap-v0" in gymnasium.registry
    assert "morphquad/MorphGapRigid-v0" in gymnasium.registry
    assert gymnasium.registry["morphquad/MorphGapRigid-v0"].kwargs == {"rigid": True}


def test_core_imports_without_gymnasium_and_core_does_not_register():
    code = textwrap.dedent(
        """
        import sys
        sys.modules["gymnasium"] = None  # an import of gymnasium now fails
        import morphquad
        assert "morphquad.envs" not in sys.modules
        import morphquad.envs as envs
        assert "morphquad.envs.gym" not in sys.modules
        print(envs.MorphGapParams().obs_dim)
        """
    )
    out = subprocess.run(
        [sys.executable, "-W", "ignore", "-c", code], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "28"


def test_wilson_interval_matches_scipy():
    from scipy.stats import binomtest

    # independent computation: scipy's Wilson interval (no continuity correction)
    for k, n in ((990, 1000), (0, 50), (50, 50), (17, 40)):
        ci = binomtest(k, n).proportion_ci(0.95, method="wilson")
        # rounding of the two formulas only (the bound at 0 is 7e-18 here, 0 in scipy)
        np.testing.assert_allclose(wilson_interval(k, n), (ci.low, ci.high), rtol=1e-9, atol=1e-12)


def test_make_vec_builds_the_vector_env_with_its_declared_mode():
    v = gymnasium.make_vec(
        "morphquad/MorphGap-v0", num_envs=3, vectorization_mode="vector_entry_point"
    )
    assert isinstance(v, MorphGapVectorEnv) and v.num_envs == 3
    assert v.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    assert v.observation_space.shape == (3, 28) and v.action_space.shape == (3, 7)


def test_vector_env_refuses_unsupported_autoreset_mode():
    with pytest.raises(ConfigError, match="autoreset_mode"):
        MorphGapVectorEnv(2, autoreset_mode=gymnasium.vector.AutoresetMode.DISABLED)


# --------------------------------------------------------------------------------------------
# Compiled tests (slow tier)


@pytest.fixture(scope="module")
def task() -> MorphGapParams:
    return MorphGapParams(**TASK)


@pytest.fixture(scope="module")
def fns(task):
    return compiled_functions(task)


def _rollout(fns, key, actions):
    r, s, _, _ = fns
    obs, st = r(key)
    out = [(obs, st, None)]
    for i, a in enumerate(actions):
        obs, st, rew, term, trunc, info = s(jax.random.fold_in(key, i), st, a)
        out.append((obs, st, (rew, term, trunc, info)))
        if bool(term) or bool(trunc):
            break
    return out


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_check_env_passes(task):
    from gymnasium.utils.env_checker import check_env

    # through gymnasium.make: the env then has the spec that check_env's render checks use
    env = gymnasium.make("morphquad/MorphGap-v0", render_mode="rgb_array", **TASK).unwrapped
    assert isinstance(env, MorphGapEnv)
    check_env(env, skip_render_check=False)
    env.reset(seed=1)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_gymnasium_make_builds_both_ids():
    env = gymnasium.make("morphquad/MorphGapRigid-v0", **TASK)
    assert env.action_space.shape == (3,)
    assert env.unwrapped.params.rigid


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_same_key_same_episode_and_vmap_equals_loop(task, fns):
    r, s, vr, vs = fns
    keys = jax.random.split(jax.random.PRNGKey(3), 3)
    actions = jnp.asarray(np.random.default_rng(0).uniform(-1, 1, (3, task.action_dim)))
    o1, st1 = r(keys[0])
    o2, st2 = r(keys[0])
    np.testing.assert_array_equal(o1, o2)  # same key: the same draw, bit for bit
    vo, vst = vr(keys)
    step_keys = jax.random.split(jax.random.PRNGKey(4), 3)
    vo2, vst2, vrew, *_ = vs(step_keys, vst, actions)
    for i in range(3):
        oi, sti = r(keys[i])
        np.testing.assert_allclose(vo[i], oi, rtol=0, atol=1e-12)
        oi2, _, rewi, *_ = s(step_keys[i], sti, actions[i])
        # vmapped against looped: the same arithmetic up to reassociation by XLA's batching
        np.testing.assert_allclose(vo2[i], oi2, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(vrew[i], rewi, rtol=1e-9, atol=1e-9)


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_reward_is_the_sum_of_its_terms_and_timeout_truncates(task, fns):
    hover = jnp.concatenate([jnp.zeros(3), jnp.zeros(4)])  # X shape is a = 0 on [0, 90] deg
    out = _rollout(fns, jax.random.PRNGKey(5), [hover] * task.max_episode_steps)
    for _, _, res in out[1:]:
        rew, _, _, info = res
        total = sum(float(info["reward_terms"][k]) for k in REWARD_TERMS)
        assert float(rew) == pytest.approx(total, rel=1e-12, abs=1e-12)
    rew, term, trunc, info = out[-1][2]
    assert len(out) - 1 == task.max_episode_steps  # hovering in place: to the last step
    assert bool(trunc) and not bool(term) and bool(info["timeout"])


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_driving_into_the_wall_is_a_contact(task, fns):
    # full speed ahead in the X shape: the opening (<= 370 mm) is narrower than the X (381 mm),
    # and offset so that the body may meet the frame
    ahead = jnp.concatenate([jnp.array([1.0, 0.0, 0.0]), jnp.zeros(4)])
    out = _rollout(fns, jax.random.PRNGKey(6), [ahead] * task.max_episode_steps)
    rew, term, trunc, info = out[-1][2]
    assert bool(term) and bool(info["contact"]) and not bool(info["success"])
    assert float(info["reward_terms"]["crash"]) == -task.reward.crash
    assert int(info["status"]) == mq.ExitStatus.COLLISION.code
    assert float(info["clearance"]) < 0  # the contact: a negative signed distance


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_observation_delay_is_exact(task, fns):
    r, s, _, _ = fns
    obs, st = r(jax.random.PRNGKey(7))
    d = 3  # agent steps (60 ms), within the buffer of 5
    st = eqx.tree_at(lambda x: x.episode.delay, st, jnp.asarray(d, st.episode.delay.dtype))
    truth = [true_observation(st)]
    rng = np.random.default_rng(1)
    for k in range(1, 8):
        a = jnp.asarray(rng.uniform(-0.3, 0.3, task.action_dim))
        obs, st, *_ = s(jax.random.PRNGKey(k), st, a)
        truth.append(true_observation(st))
        # obs at k = true state at k - d (the start's state before step d); the truth here is
        # evaluated eagerly, the env's inside jit: the Euler angles may differ by 1 ulp
        want = truth[max(k - d, 0)]
        np.testing.assert_allclose(obs[:16], want[:16], rtol=1e-15, atol=1e-17)
        np.testing.assert_allclose(obs[18:21], want[16:19], rtol=1e-15, atol=1e-17)
        np.testing.assert_array_equal(obs[21:], jnp.clip(a, -1, 1))  # the last action: not delayed


def _vector_steps(task, mode, n_steps):
    env = MorphGapVectorEnv(2, task, autoreset_mode=mode)
    obs, _ = env.reset(seed=0)
    # env 0 hovers (a timeout at step 40), env 1 flies into the wall (a contact before)
    acts = np.zeros((2, task.action_dim), np.float32)
    acts[1, 0] = 1.0
    rows = []
    for _ in range(n_steps):
        rows.append(env.step(acts))
    return env, obs, rows


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_vector_next_step_autoreset_step_by_step(task):
    mode = gymnasium.vector.AutoresetMode.NEXT_STEP
    env, _, rows = _vector_steps(task, mode, task.max_episode_steps + 2)
    assert env.metadata["autoreset_mode"] == mode
    ended = None
    for i, (obs, rew, term, trunc, _info) in enumerate(rows):
        assert obs.shape == (2, task.obs_dim) and obs.dtype == np.float32
        if ended is not None:
            j, k = ended
            # Gymnasium NEXT_STEP: the step after the end is the reset: reward 0, not done,
            # the reset's observation (at the start: 1.5 m or more before the opening... here
            # the near task's wall, 0.45-0.55 m)
            assert rew[j] == 0.0 and not term[j] and not trunc[j]
            assert -0.6 < obs[j, 0] < -0.4 and np.all(obs[j, 21:] == 0)
            ended = None
        done = term | trunc
        for j in np.flatnonzero(done):
            ended = (j, i)
    assert rows[-3][3][0]  # env 0: truncated at its 40th step (index 39)
    assert any(r[2][1] for r in rows)  # env 1: terminated by its contact


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_vector_same_step_autoreset_step_by_step(task):
    mode = gymnasium.vector.AutoresetMode.SAME_STEP
    env, _, rows = _vector_steps(task, mode, task.max_episode_steps + 1)
    assert env.metadata["autoreset_mode"] == mode
    seen = 0
    for obs, _rew, term, trunc, info in rows:
        done = term | trunc
        if done.any():
            assert np.array_equal(info["_final_obs"], done)
            for j in np.flatnonzero(done):
                seen += 1
                final = info["final_obs"][j]
                # the returned obs is the new episode's first (start before the wall, no
                # last action); the final one is where the old episode ended
                assert -0.6 < obs[j, 0] < -0.4 and np.all(obs[j, 21:] == 0)
                assert not np.array_equal(final, obs[j])
                assert info["final_info"]["timeout"][j] or info["final_info"]["contact"][j]
        else:
            assert "final_obs" not in info
    assert seen >= 2


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_env_trajectory_equals_simulate(task, fns):
    """Physics agreement: the env against morphquad.simulate on the same episode's scenario."""
    from morphquad.config.scenario import InitialConditions
    from morphquad.disturbances import Gust, Wind
    from morphquad.envs import arm_action
    from morphquad.envs.params import task_scenario
    from morphquad.morphing import ServoStep
    from morphquad.world import Wall

    r, s, _, _ = fns
    obs, st = r(jax.random.PRNGKey(11))
    ep = st.episode
    p0 = np.asarray(st.sim.plant.pos_w)
    v0 = np.asarray(st.sim.plant.vel_w)
    sp = p0 + np.array([0.2, 0.05, -0.05])  # a constant set point (m, NED)
    a_arm = jnp.asarray([-0.5, 0.5, -0.5, 0.5])
    n = 25
    traj = [p0]
    for k in range(n):
        a_pos = (jnp.asarray(sp) - st.sim.plant.pos_w) / task.position_scale
        obs, st, *_ = s(jax.random.PRNGKey(k), st, jnp.concatenate([a_pos, a_arm]))
        traj.append(np.asarray(st.sim.plant.pos_w))
    nominal = task.vehicle()
    true_af = nominal.with_options(
        body_mass=nominal.body_mass * ep.mass_scale,
        body_inertia=nominal.body_inertia * ep.inertia_scale,
        rotor_time_constant=jnp.asarray(ep.rotor_lag),
    )
    wall = Wall(
        center_ned=ep.opening, width=ep.width, height=ep.height, thickness=task.wall_thickness
    )
    g = ep.gust
    init = InitialConditions(pos_w=tuple(map(float, p0)), vel_w=tuple(map(float, v0)))
    sc = task_scenario(
        task,
        true_af,
        task.template.controller.airframe,  # the controller's model (nominal rotor lag)
        wall,
        sp,
        np.asarray(arm_action(task, jnp.concatenate([jnp.zeros(3), a_arm]))),
        duration=n * task.agent_dt,
        initial=init,
        wind=Wind(gust=Gust(g.amplitude_w, g.t0, g.duration)),
    )
    # the env starts in the X shape and commands the arms from its first step: a step of the
    # command from X to the target at t = dt/2 (the servo then moves at its own rate limit)
    target = sc.morph(0.0)
    x = np.full(4, np.pi / 4)
    sc = dataclasses.replace(sc, morph=ServoStep(x, target, 0.5 * task.control_dt, 1e6))
    res = mq.simulate(sc)
    ref = res["pos_w"][:: task.samples_per_step]
    got = np.asarray(traj)[: len(ref)]
    # independent computation of the same physics (simulate's scan over the scenario's
    # model against the env's agent steps); float64 rounding only
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_ppo_example_smoke(tmp_path):
    from helpers import load_example

    pytest.importorskip("optax")
    mod = load_example("train_morphgap_ppo")
    out = mod.main(["--smoke", "--out", str(tmp_path)])
    assert (tmp_path / "curve.csv").exists() and (tmp_path / "delay_stress.json").exists()
    assert [r["delay_ms"] for r in out["stress"]] == [0, 20, 40, 80]
    assert out["curve"][0]["env_steps"] == 16  # 4 envs x 4 steps per update


@pytest.mark.slow  # compile-heavy, in a fresh process (the device count is fixed at JAX's start)
def test_ppo_example_smoke_two_devices(tmp_path):
    import json
    from pathlib import Path

    pytest.importorskip("optax")
    script = Path(__file__).resolve().parent.parent / "examples" / "train_morphgap_ppo.py"
    subprocess.run(
        [sys.executable, str(script), "--smoke", "--devices", "2", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        check=True,
        timeout=900,
    )
    meta = json.loads((tmp_path / "curve.json").read_text())["meta"]
    curve = json.loads((tmp_path / "curve.json").read_text())["curve"]
    # the update ran shard_mapped over 2 CPU devices, 2 envs each
    assert meta["devices"] == 2
    assert curve[0]["env_steps"] == 16  # 4 envs x 4 steps per update, over both devices
    # the replicated agent stayed finite through the pmean-ed Adam step
    assert np.isfinite(curve[0]["loss"]) and np.isfinite(curve[0]["mean_std"])
    rows = json.loads((tmp_path / "delay_stress.json").read_text())["rows"]
    assert [r["delay_ms"] for r in rows] == [0, 20, 40, 80]


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_rates_mode_hovers_and_follows_a_roll_rate():
    p = MorphGapParams(
        action_mode="rates",
        mass_scale_range=(1.0, 1.0),
        inertia_scale_range=(1.0, 1.0),
        rotor_lag_range=(0.015, 0.015),  # the controller's own model: no mismatch
        gust_speed_range=(0.0, 0.0),
        observation_delay_range=(0.0, 0.0),
        start_position_noise=0.0,
        start_velocity_noise=0.0,
        max_episode_steps=40,
    )
    r, s, _, _ = compiled_functions(p)
    obs, st = r(jax.random.PRNGKey(0))
    p0 = np.asarray(st.sim.plant.pos_w)
    hover = jnp.zeros(8)  # zero rates, thrust m g (nominal = true mass), X shape
    for k in range(10):
        obs, st, *_ = s(jax.random.PRNGKey(k), st, hover)
    # at rest at hover thrust: the rotors start at hover speed and the mass is the nominal one;
    # 2 mm over 0.2 s leaves room for the rotor model's start-up transient
    np.testing.assert_allclose(np.asarray(st.sim.plant.pos_w), p0, atol=2e-3)
    roll = jnp.zeros(8).at[0].set(0.1)  # p = 0.3 rad/s
    for k in range(10):
        obs, st, *_ = s(jax.random.PRNGKey(100 + k), st, roll)
    # a first-order rate loop (kd = 20 1/s: 50 ms) reaches 0.3 rad/s within 0.2 s; the roll
    # angle after 0.2 s is about 0.3 (0.2 - 0.05) = 0.045 rad (analytic first-order response)
    assert obs[9] == pytest.approx(0.3, rel=0.1)
    assert obs[6] == pytest.approx(0.045, rel=0.25)


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_float32_without_x64():
    code = textwrap.dedent(
        """
        import warnings
        warnings.simplefilter("ignore")
        import jax, jax.numpy as jnp
        from morphquad.envs import MorphGapParams, reset, step
        p = MorphGapParams(max_episode_steps=5)
        obs, st = jax.jit(lambda k: reset(k, p))(jax.random.PRNGKey(0))
        f = jax.jit(lambda k, s, a: step(k, s, a, p))
        for k in range(3):
            obs, st, rew, term, trunc, info = f(jax.random.PRNGKey(k), st, jnp.zeros(7))
        leaves = jax.tree_util.tree_leaves(st)
        floats = {str(x.dtype) for x in leaves if jnp.issubdtype(x.dtype, jnp.floating)}
        print(obs.dtype, rew.dtype, sorted(floats), bool(jnp.all(jnp.isfinite(obs))))
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=600
    )
    # JAX's default float without jax_enable_x64: every float of the state is float32
    assert out.stdout.split() == ["float32", "float32", "['float32']", "True"]
