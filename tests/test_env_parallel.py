"""MorphGap batches split over CPU devices (morphquad.envs.parallel, docs/morphgap.md).

The test process has one CPU device (tests/conftest.py starts JAX before any test runs), so
the two-device comparison runs in a subprocess started with
``XLA_FLAGS=--xla_force_host_platform_device_count=2``. The argument checks run here.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import jax
import pytest

from morphquad.envs.parallel import check_batch, resolve_devices, shard_vmap, use_cpu_devices
from morphquad.errors import ConfigError

# --------------------------------------------------------------------------------------------
# Light tests (no compilation)


def test_batch_not_divisible_by_the_devices_is_refused_by_name():
    with pytest.raises(ConfigError) as err:
        check_batch(3, 2)
    assert err.value.field == "n_envs"
    assert err.value.value == 3
    assert "multiple of the 2 devices" in err.value.expected
    # the nearest multiples of 2 around 3 are 2 and 4
    assert err.value.fix is not None and "use 4 or 2 envs" in err.value.fix
    with pytest.raises(ConfigError, match="use 2 envs"):
        check_batch(1, 2)  # no smaller multiple than 2 itself
    check_batch(256, 2)
    check_batch(3, 1)


def test_device_lists_are_checked():
    dev = jax.local_devices()[0]
    assert resolve_devices(None) == tuple(jax.local_devices())
    assert resolve_devices([dev]) == (dev,)
    with pytest.raises(ConfigError) as err:
        resolve_devices([])
    assert err.value.field == "devices"
    with pytest.raises(ConfigError, match="distinct devices"):
        resolve_devices([dev, dev])


def test_cpu_device_count_after_jax_started():
    have = len(jax.devices("cpu"))  # the backend runs from here on
    use_cpu_devices(have)  # already in place: nothing to do
    with pytest.raises(ConfigError) as err:
        use_cpu_devices(have + 1)
    assert err.value.field == "use_cpu_devices.n"
    assert err.value.fix is not None and "at the top of the script" in err.value.fix
    with pytest.raises(ConfigError):
        use_cpu_devices(0)


def test_one_device_is_plain_vmap():
    f = shard_vmap(lambda x: 2.0 * x, [jax.local_devices()[0]])
    # exact: a doubling of 1 and 2
    assert f(jax.numpy.asarray([1.0, 2.0])).tolist() == [2.0, 4.0]


def test_vector_env_refuses_a_repeated_device():
    pytest.importorskip("gymnasium")
    from morphquad.envs.gym import MorphGapVectorEnv, vector_devices

    dev = jax.local_devices()[0]
    assert vector_devices(3, None) == (dev,)  # one device here: 3 envs on it
    with pytest.raises(ConfigError, match="distinct devices"):
        MorphGapVectorEnv(4, devices=[dev, dev])


# --------------------------------------------------------------------------------------------
# Two CPU devices (subprocess, compile-heavy)

_SCRIPT = textwrap.dedent(
    """
    import json, warnings
    import jax
    jax.config.update("jax_enable_x64", True)
    warnings.simplefilter("ignore")  # the reference vehicle's clearance warning
    import equinox as eqx
    import jax.numpy as jnp
    import numpy as np
    from morphquad.envs import MorphGapParams
    from morphquad.envs.gym import MorphGapVectorEnv, batched_functions, compiled_functions
    from morphquad.errors import ConfigError

    devs = jax.local_devices()
    assert len(devs) == 2, devs
    # the wall 0.45-0.55 m ahead: every env within the clearance's exact range, so both
    # devices' blocks and the whole batch take the same branch of its batch-wide test
    p = MorphGapParams(wall_distance_range=(0.45, 0.55), max_episode_steps=4)
    n = 4
    two = batched_functions(p, devs)
    _, _, r1, s1 = compiled_functions(p)  # plain jit(vmap), one device
    out = {"devices": [str(d) for d in two.devices]}
    keys = jax.random.split(jax.random.PRNGKey(7), n)
    obs2, st2 = two.reset(keys)
    obs1, st1 = r1(keys)
    # env 0 inside the wall's solid part (0.3 m beside the opening's centre, 5 cm before the
    # mid-plane): a contact, terminated at the first step
    pos = st1.sim.plant.pos_w
    pos = pos.at[0, 0].add(st1.episode.opening[0, 0] - 0.05 - pos[0, 0])
    pos = pos.at[0, 1].set(st1.episode.opening[0, 1] + 0.3)
    st1 = eqx.tree_at(lambda s: s.sim.plant.pos_w, st1, pos)
    st2 = eqx.tree_at(lambda s: s.sim.plant.pos_w, st2, pos)

    def leaves(tree):
        return [np.asarray(x) for x in jax.tree.leaves(tree)]

    out["reset_exact"] = all(
        np.array_equal(a, b) for a, b in zip(leaves((obs1, st1)), leaves((obs2, st2)))
    )
    worst, term = 0.0, []
    for i in range(4):
        k = jax.random.split(jax.random.PRNGKey(100 + i), n)
        a = jnp.clip(jnp.sin(jnp.arange(n * p.action_dim) * (i + 1.0)), -1, 1)
        a = a.reshape(n, p.action_dim)
        res2 = two.step(k, st2, a)
        res1 = s1(k, st1, a)
        for x, f in zip(leaves(res2), leaves(res1)):
            if x.dtype.kind in "biu":
                assert np.array_equal(x, f)
                continue
            if not x.size:
                continue
            scale = max(float(np.nanmax(np.abs(f))), 1e-300)
            worst = max(worst, float(np.nanmax(np.abs(x - f))) / scale)
        term.append(np.asarray(res2[3]).tolist())
        st2, st1 = res2[1], res1[1]
    out.update(worst_rel=worst, terminated=term)
    try:
        two.step(keys[:3], jax.tree.map(lambda x: x[:3], st2), jnp.zeros((3, p.action_dim)))
    except ConfigError as err:
        out["odd_batch"] = [err.field, err.value]
    # the vector env: the same autoreset, step by step, on two devices and on one
    rows = {}
    for name, d in (("two", None), ("one", devs[:1])):
        for mode in ("NextStep", "SameStep"):
            env = MorphGapVectorEnv(n, p, autoreset_mode=mode, devices=d)
            o, _ = env.reset(seed=3)
            seq = [o]
            for i in range(7):  # truncated at step 4: both modes reset in between
                act = np.full((n, p.action_dim), 0.1 * (i % 3), np.float32)
                o, rew, te, tr, info = env.step(act)
                seq.append((o, rew, te, tr, info.get("_final_obs")))
            rows[name, mode] = (len(env.devices), seq)
    vec = {}
    for mode in ("NextStep", "SameStep"):
        (n2, a2), (n1, a1) = rows["two", mode], rows["one", mode]
        diffs = [float(np.max(np.abs(a2[0] - a1[0])))]
        same = True
        for x, y in zip(a2[1:], a1[1:]):
            diffs += [float(np.max(np.abs(x[0] - y[0]))), float(np.max(np.abs(x[1] - y[1])))]
            same &= bool(np.array_equal(x[2], y[2]) and np.array_equal(x[3], y[3]))
            same &= (x[4] is None) == (y[4] is None)
            same &= x[4] is None or bool(np.array_equal(x[4], y[4]))
        ends = [int(np.sum(x[2] | x[3])) for x in a2[1:]]
        vec[mode] = {"devices": [n2, n1], "max_diff": max(diffs), "flags_same": same,
                     "ended": ends}
    out["vector"] = vec
    print(json.dumps(out))
    """
)


@pytest.mark.slow  # two compiles of the env step and two of reset (10-30 s each)
def test_two_devices_give_the_vmapped_numbers():
    flags = os.environ.get("XLA_FLAGS", "")  # conftest's fast-compile flag is kept
    env = {**os.environ, "XLA_FLAGS": f"{flags} --xla_force_host_platform_device_count=2"}
    proc = subprocess.run(
        [sys.executable, "-c", _SCRIPT], capture_output=True, text=True, env=env, check=False
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    print(json.dumps(out))  # the measured differences, for pytest -s
    assert len(out["devices"]) == 2
    # reset: the same per-env computation on each device's block, bit for bit
    assert out["reset_exact"]
    # step: the same per-env computation, but XLA compiles the sharded program (a 2-env
    # block per device) and plain vmap over the 4 envs separately (other fusions and vector
    # widths; even plain vmap over one device's half differs from the sharded block), so the
    # last bits of float64 operations differ: seen up to 1 ulp of a leaf's largest magnitude
    # (2.3e-13 on rotor speeds of ~1e3 rad/s, 2e-16 relative) after one step, 8.5e-15 of a
    # leaf's scale after 4 agent steps (40 control samples of a stable closed loop); the
    # bound 1e-9 leaves room for other XLA versions' code while a real error (a wrong env
    # block, a missed reset) would be of the order of the values themselves. Integer
    # and boolean leaves (flags, step counts, statuses) are compared exactly in the script.
    assert out["worst_rel"] < 1e-9, out
    # env 0 was put into the wall: a contact at the first step; every env truncates at 4
    assert out["terminated"][0][0] is True
    assert out["odd_batch"] == ["n_envs", 3]
    for mode, v in out["vector"].items():
        assert v["devices"] == [2, 1], mode
        assert v["flags_same"], mode
        # float32 observations of float64 values that differ in their last bits: at most a
        # float32 rounding step of the observation's scale (entries up to a few m, rad/s);
        # seen: identical (0.0)
        assert v["max_diff"] < 1e-5, mode
        assert sum(v["ended"]) >= 4, mode  # at least the truncation of all 4 envs


def test_importing_morphquad_leaves_the_device_count_open() -> None:
    # expected: 2 devices, i.e. no module of morphquad starts JAX's backend when imported
    # (a module-level JAX array would, and use_cpu_devices would then raise)
    code = (
        "import morphquad, morphquad.envs, morphquad.world, morphquad.sim, morphquad.cli\n"
        "from morphquad.envs import use_cpu_devices\n"
        "use_cpu_devices(2)\n"
        "import jax\n"
        "print(len(jax.devices()))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=False
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[-1] == "2"
