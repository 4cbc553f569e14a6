"""MorphGap benchmarks (not tests): throughput, the scripted baseline, Monte-Carlo compile time.

Run: ``python benchmarks/bench_env.py [throughput] [baseline] [rigid] [mc-compile]
[--episodes N] [--compare-pipelines] [--devices 1,2] [--section NAME] [--layout array|scalar] [float32]
[float64]`` (no section: throughput, baseline and mc-compile). Each section runs in a fresh
process (cold compile; float32 or float64 and the CPU device count chosen before any array is
built) and merges its figures into ``benchmarks/results_env.json`` with the load average seen
at its start and end: the 2-core machine is shared with other work, so the figures are lower
bounds of what a quiet machine gives.

- throughput: env-steps/s of the batched, jitted step at 256 envs (20 ms agent step, 2 ms
  control, 1 kHz RK4 physics, the full morphing dynamics and the clearance to the wall),
  float32 (``jax_enable_x64`` off) and float64, on 1 CPU device (``jax.vmap``) and 2
  (``morphquad.envs.shard_vmap``: one half of the envs per core); the default task (position
  mode) in ``MorphGapParams.layout`` ``--layout`` (section ``throughput``: array,
  ``throughput_scalar``: scalar), compiled with ``morphquad.envs.compiler_options_for`` the
  task (``--compare-pipelines``: the other option set too). Cases: ``far`` (the reset states,
  every env over 1 m from the wall, zero actions), ``near_wall`` (every env 0.4 m before the
  wall's plane: every bound within 0.5 m, none negative), ``near_wall_exact_0.5`` (the same
  states with ``exact_clearance_within = 0.5``, the simulator's threshold: the clearance's
  exact step for every env), ``rollout`` (the scripted baseline with autoreset by
  ``morphquad.envs.reset_done``, 200 warm-up then 3 timed runs of 100 agent steps: the mix a
  training run sees) and ``rollout_exact_0.5`` (the same at the 0.5 m threshold). Each rate is
  the median of three timed runs (``best`` and ``runs`` beside it). ``--section NAME`` writes
  the figures under another name (a repeat beside the full section).
- baseline: the scripted baseline (planner shape + GPI-ADRC cascade in position mode) on
  held-out episodes (keys from seed 2026, never used in training), success rate and its 95 %
  Wilson interval, outcome counts.
- rigid: the same scripted policy on ``morphquad/MorphGapRigid-v0`` (arms frozen at the X).
- mc-compile: the first call of ``simulate_batch`` (1000 runs of 1 s of the built-in
  ``hover`` scenario, summary only, body mass varied 5 %), array and scalarised layouts, each
  in its own process (almost all of it is compilation): wall and processor seconds of both
  calls, and JAX's own split of the first one (tracing, lowering, XLA's compilation).
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
OUT = HERE / "results_env.json"
N_ENVS = 256
TARGET = 40_000  # env-steps/s, the throughput target (256 envs, 2 cores)


def _merge(section: str, data: dict) -> None:
    res = json.loads(OUT.read_text()) if OUT.exists() else {}
    res["machine"] = {
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "note": "2-core VM shared with other agents' jobs: figures are lower bounds",
    }
    res[section] = data
    OUT.write_text(json.dumps(res, indent=2) + "\n")


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _timed(f, state, steps: int, repeats: int = 3) -> tuple[list[float], float]:
    """Wall times of ``repeats`` runs of ``steps`` calls of ``f`` from ``state``, and the
    processor/wall ratio of the fastest."""
    import jax

    walls, ratio = [], 0.0
    for _ in range(repeats):
        s = state
        t0, c0 = time.perf_counter(), _cpu_s()
        for _ in range(steps):
            o, s, *_ = f(s)
        jax.block_until_ready(o)
        wall = time.perf_counter() - t0
        if not walls or wall < min(walls):
            ratio = (_cpu_s() - c0) / wall
        walls.append(wall)
    return walls, ratio


def _rates(walls: list[float], steps: int) -> dict:
    """env-steps/s of each timed run: the median (the headline), the best and all of them."""
    import numpy as np

    r = [N_ENVS * steps / w for w in walls]
    return {"median": float(np.median(r)), "best": max(r), "runs": r}


def _rollout_fn(p, devices, opts):
    """The scripted baseline with autoreset: one batched, compiled agent step of the mix.

    Each device's block replaces its ended envs by fresh episodes with
    ``morphquad.envs.reset_done`` (only those envs are reset).
    """
    import jax
    import jax.numpy as jnp

    from morphquad.envs import reset_done, shard_batched, step
    from morphquad.envs.baseline import ScriptedPolicy, scripted_policy, scripted_shape

    pol = ScriptedPolicy(jnp.asarray(scripted_shape(p)))
    v_step = jax.vmap(lambda k, s, o: step(k, s, scripted_policy(pol, o, p), p))

    def block_step(keys, obs, state):
        ks = jax.vmap(jax.random.split)(keys)
        obs2, st2, _, term, trunc, info = v_step(ks[:, 0], state, obs)
        done = term | trunc
        obs2, st2 = reset_done(ks[:, 1], done, obs2, st2, p)
        return obs2, st2, done, info["success"], info["clearance"]

    return shard_batched(block_step, devices, opts)


def _rollout(p, devices, reset_fn, warmup: int, steps: int, opts, windows: int = 3) -> dict:
    """Rollout: ``warmup`` untimed agent steps from reset, then ``windows`` timed runs of
    ``steps`` (the episodes go on from one run to the next)."""
    import jax
    import numpy as np

    f = _rollout_fn(p, devices, opts)
    keys0 = jax.random.split(jax.random.PRNGKey(1), N_ENVS)
    obs, st = reset_fn(keys0)
    base = jax.random.PRNGKey(2)
    t0 = time.perf_counter()
    out = f(jax.random.split(jax.random.fold_in(base, 0), N_ENVS), obs, st)
    jax.block_until_ready(out[0])
    compile_s = time.perf_counter() - t0
    obs, st = out[0], out[1]
    for i in range(1, warmup):
        obs, st, *_ = f(jax.random.split(jax.random.fold_in(base, i), N_ENVS), obs, st)
    walls, cpus, rows = [], [], []
    for w in range(windows):
        keys = [
            jax.random.split(jax.random.fold_in(base, warmup + w * steps + i), N_ENVS)
            for i in range(steps)
        ]
        jax.block_until_ready((obs, keys))
        t0, c0 = time.perf_counter(), _cpu_s()
        for k in keys:
            obs, st, done, ok, clr = f(k, obs, st)
            rows.append((done, ok, clr))
        jax.block_until_ready(obs)
        walls.append(time.perf_counter() - t0)
        cpus.append(_cpu_s() - c0)
    done, ok, clr = (np.stack([np.asarray(r[j]) for r in rows]) for j in range(3))
    within = p.exact_clearance_within
    return {
        "compile_s": compile_s,
        "env_steps_per_s": _rates(walls, steps),
        "warmup_steps": warmup,
        "timed_steps": steps * windows,
        "cpu_per_wall": sum(cpus) / sum(walls),
        "episodes_ended": int(done.sum()),
        "successes": int(ok.sum()),
        "fraction_env_steps_within_0.5_m": float((clr < 0.5).mean()),
        "exact_clearance_within_m": within,
        "fraction_env_steps_exact_step": float((clr < within).mean()) if within > 0 else None,
    }


def throughput(
    dtype: str,
    n_devices: int = 1,
    steps: int = 20,
    rollout: tuple[int, int] = (200, 100),
    compare_pipelines: bool = False,
    layout: str = "array",
) -> dict:
    """Env-steps/s at 256 envs on ``n_devices`` CPU devices (one: plain vmap), ``layout``."""
    import jax

    # before any JAX computation (importing morphquad builds no arrays, but do it first anyway)
    jax.config.update("jax_num_cpu_devices", n_devices)
    if dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    import equinox as eqx
    import jax.numpy as jnp

    from morphquad.envs import MorphGapParams, compiler_options_for, reset, shard_vmap, step
    from morphquad.scalarize import COMPILER_OPTIONS, FAST_COMPILE_OPTIONS

    devices = jax.local_devices()
    assert len(devices) == n_devices, devices
    out: dict = {
        "dtype": dtype,
        "n_envs": N_ENVS,
        "n_devices": n_devices,
        "batching": "jax.shard_map over the env axis" if n_devices > 1 else "jax.vmap",
        "layout": layout,
        "load_avg_start": os.getloadavg()[0],
        "load_avg_start_1_5_15": list(os.getloadavg()),
    }
    p = MorphGapParams(layout=layout)
    # the simulator's threshold: the clearance's exact step wherever a bound is within 0.5 m
    p_exact = MorphGapParams(layout=layout, exact_clearance_within=0.5)
    keys = jax.random.split(jax.random.PRNGKey(0), N_ENVS)
    reset_fn = shard_vmap(lambda k: reset(k, p), devices)
    obs, st = reset_fn(keys)
    acts = jnp.zeros((N_ENVS, p.action_dim), obs.dtype)
    # every env 0.4 m before the wall's plane: every bound within 0.5 m, none negative
    pos = st.sim.plant.pos_w.at[:, 0].set(st.episode.opening[:, 0] - 0.4)
    near = eqx.tree_at(lambda s: s.sim.plant.pos_w, st, pos)
    named = [("COMPILER_OPTIONS", COMPILER_OPTIONS), ("FAST_COMPILE_OPTIONS", FAST_COMPILE_OPTIONS)]
    library = compiler_options_for(p)
    named.sort(key=lambda n: n[1] != library)  # the library's choice first, then the other
    pipelines = [("library", named[0][1], named[0][0])]
    if compare_pipelines:
        pipelines.append(("other", named[1][1], named[1][0]))
    for name, opts, opts_name in pipelines:
        g = shard_vmap(lambda k, s, a: step(k, s, a, p), devices, compiler_options=opts)
        g_exact = shard_vmap(lambda k, s, a: step(k, s, a, p_exact), devices, compiler_options=opts)

        def f(s, g=g):
            return g(keys, s, acts)

        def f_exact(s, g=g_exact):
            return g(keys, s, acts)

        t0 = time.perf_counter()
        o, *_ = f(st)
        jax.block_until_ready(o)
        compile_s = time.perf_counter() - t0
        jax.block_until_ready(f_exact(st)[0])
        (far_w, far_cpu), (near_w, near_cpu) = _timed(f, st, steps), _timed(f, near, steps)
        ex_w, ex_cpu = _timed(f_exact, near, steps)
        far = _rates(far_w, steps)
        out[name] = {
            "compiler_options": opts_name,
            "compile_s": compile_s,
            "far": far,
            "physics_steps_per_s_far": far["median"] * 20,
            "near_wall": _rates(near_w, steps),
            "near_wall_exact_0.5": _rates(ex_w, steps),
            "cpu_per_wall_far": far_cpu,
            "cpu_per_wall_near_wall": near_cpu,
            "cpu_per_wall_near_wall_exact": ex_cpu,
            "obs_dtype": str(o.dtype),
        }
        if rollout[1] > 0:
            out[name]["rollout"] = _rollout(p, devices, reset_fn, *rollout, opts)
            out[name]["rollout_exact_0.5"] = _rollout(p_exact, devices, reset_fn, *rollout, opts)
    out["load_avg_end"] = os.getloadavg()[0]
    out["load_avg_end_1_5_15"] = list(os.getloadavg())
    return out


def baseline(n: int, batch: int = 250, rigid: bool = False) -> dict:
    import jax
    import numpy as np

    from morphquad.envs import MorphGapParams
    from morphquad.envs.baseline import ScriptedPolicy, scripted_policy, scripted_shape
    from morphquad.envs.evaluate import OUTCOMES, episode_outcomes, wilson_interval
    from morphquad.scalarize import FAST_COMPILE_OPTIONS

    t_start = time.perf_counter()
    p = MorphGapParams(rigid=rigid)
    shape = scripted_shape(MorphGapParams())
    pol = ScriptedPolicy(jax.numpy.asarray(shape))
    run = jax.jit(
        lambda k: episode_outcomes(p, lambda o: scripted_policy(pol, o, p), k),
        compiler_options=FAST_COMPILE_OPTIONS,
    )
    keys = jax.random.split(jax.random.PRNGKey(2026), n)  # held out: training uses other seeds
    parts = [jax.device_get(run(keys[i : i + batch])) for i in range(0, n, batch)]
    res = {k: np.concatenate([q[k] for q in parts]) for k in parts[0]}
    k_ok = int(res["success"].sum())
    lo, hi = wilson_interval(k_ok, n)
    return {
        "episodes": n,
        "rigid": rigid,
        "held_out_seed": 2026,
        "shape_deg": np.rad2deg(shape).round(2).tolist(),
        "success_rate": k_ok / n,
        "wilson95": [lo, hi],
        "counts": {o: int(res[o].sum()) for o in OUTCOMES},
        "mean_steps": float(res["steps"].mean()),
        "wall_s": time.perf_counter() - t_start,
        "load_avg_start": os.getloadavg()[0],
        "x64": bool(jax.config.read("jax_enable_x64")),
    }


def mc_compile(layout: str) -> dict:
    import jax

    jax.config.update("jax_enable_x64", True)
    import morphquad as mq
    from morphquad.montecarlo import simulate_batch

    sc = dataclasses.replace(mq.load_scenario("hover"), duration=1.0)
    load = os.getloadavg()[0]
    events: dict[str, float] = {}

    def listen(event: str, seconds: float, **_: object) -> None:
        name = event.rsplit("/", 1)[-1]
        if name in (
            "jaxpr_trace_duration",
            "jaxpr_to_mlir_module_duration",
            "backend_compile_duration",
        ):
            events[name] = events.get(name, 0.0) + seconds

    jax.monitoring.register_event_duration_secs_listener(listen)

    def cpu() -> float:
        r = resource.getrusage(resource.RUSAGE_SELF)
        return r.ru_utime + r.ru_stime

    def batch() -> float:
        t0 = time.perf_counter()
        simulate_batch(
            sc,
            1000,
            vary={"airframe.body_mass": "scale_normal:0.05"},
            summary_only=True,
            chunk_size=1000,
            layout=layout,
        )
        return time.perf_counter() - t0

    c0 = cpu()
    first = batch()  # compilation and run
    c1 = cpu()
    first_events = dict(events)
    second = batch()  # run only (compiled)
    c2 = cpu()
    return {
        "trace_s": first_events.get("jaxpr_trace_duration", 0.0),
        "lower_s": first_events.get("jaxpr_to_mlir_module_duration", 0.0),
        "xla_compile_s": first_events.get("backend_compile_duration", 0.0),
        "first_call_cpu_s": c1 - c0,
        "second_call_cpu_s": c2 - c1,
        "scenario": "hover, 1 s",
        "n_steps": sc.n_steps,
        "layout": layout,
        "first_call_s": first,
        "second_call_s": second,
        "compile_s_estimate": first - second,
        "load_avg_start": load,
        "load_avg_end": os.getloadavg()[0],
    }


def _child(args: list[str]) -> dict:
    out = subprocess.run(
        [sys.executable, __file__, "--child", *args], capture_output=True, text=True, check=False
    )
    if out.returncode != 0:
        return {"error": out.stderr[-2000:]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def _opt(argv: list[str], name: str, default: int) -> int:
    return int(argv[argv.index(name) + 1]) if name in argv else default


def _code_state() -> dict:
    """The commit measured and the source files that differed from it (a shared checkout)."""

    def git(*a: str) -> str:
        r = subprocess.run(["git", *a], cwd=HERE.parent, capture_output=True, text=True)
        return r.stdout.strip()

    return {
        "commit": git("rev-parse", "--short", "HEAD"),
        "modified_src": git("status", "--short", "--", "src").splitlines(),
        "utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def _throughput_section(argv: list[str]) -> None:
    """Every dtype on 1 and 2 CPU devices, each in its own process, one after the other."""
    extra = ["--compare-pipelines"] if "--compare-pipelines" in argv else []
    for name in ("--warmup", "--rollout-steps"):
        if name in argv:
            extra += [name, str(_opt(argv, name, 0))]
    devices = (
        [int(d) for d in (argv[argv.index("--devices") + 1].split(","))]
        if ("--devices" in argv)
        else [1, 2]
    )
    dtypes = [d for d in ("float32", "float64") if d in argv] or ["float32", "float64"]
    layout = argv[argv.index("--layout") + 1] if "--layout" in argv else "array"
    extra += ["--layout", layout]
    section = "throughput" if layout == "array" else f"throughput_{layout}"
    if "--section" in argv:  # e.g. a repeat of some cases beside the full section
        section = argv[argv.index("--section") + 1]
    data: dict = {"target_env_steps_per_s": TARGET}  # a fresh section: no stale entries
    data["code"] = _code_state()
    for n in devices:
        for d in dtypes:
            key = d if n == 1 else f"{d}_{n}_devices"
            data[key] = _child(["throughput", d, str(n), *extra])
            r = data[key]
            if "error" not in r:
                for name in ("library", "other"):
                    if name not in r:
                        continue
                    c = r[name]
                    roll = {k: c[k]["env_steps_per_s"]["median"] for k in c if "rollout" in k}
                    print(
                        f"{key} [{c['compiler_options']}]: far {c['far']['median']:.0f}, "
                        f"near_wall {c['near_wall']['median']:.0f}, near_wall_exact_0.5 "
                        f"{c['near_wall_exact_0.5']['median']:.0f}, "
                        + ", ".join(f"{k} {v:.0f}" for k, v in roll.items())
                        + f" env-steps/s (load {r['load_avg_start']:.2f} -> "
                        f"{r['load_avg_end']:.2f})",
                        flush=True,
                    )
            else:
                print(key, r["error"], flush=True)
            _merge(section, data)


def main() -> None:
    argv = sys.argv[1:]
    if argv and argv[0] == "--child":
        kind, arg = argv[1], argv[2]
        import warnings

        warnings.simplefilter("ignore")  # the reference vehicle's clearance warning
        if kind == "throughput":
            res = throughput(
                arg,
                n_devices=int(argv[3]),
                rollout=(_opt(argv, "--warmup", 200), _opt(argv, "--rollout-steps", 100)),
                compare_pipelines="--compare-pipelines" in argv,
                layout=argv[argv.index("--layout") + 1] if "--layout" in argv else "array",
            )
            print(json.dumps(res))
        elif kind == "baseline":
            print(json.dumps(baseline(int(arg))))
        elif kind == "rigid":
            print(json.dumps(baseline(int(arg), rigid=True)))
        else:
            print(json.dumps(mc_compile(arg)))
        return
    episodes = 1000
    if "--episodes" in argv:
        episodes = int(argv[argv.index("--episodes") + 1])
    sections = [a for a in argv if a in ("throughput", "baseline", "rigid", "mc-compile")] or [
        "throughput",
        "baseline",
        "mc-compile",
    ]
    if "throughput" in sections:
        _throughput_section(argv)
    if "baseline" in sections:
        _merge("baseline", _child(["baseline", str(episodes)]))
        print(json.dumps(json.loads(OUT.read_text())["baseline"], indent=1))
    if "rigid" in sections:
        _merge("baseline_rigid", _child(["rigid", str(episodes)]))
        print(json.dumps(json.loads(OUT.read_text())["baseline_rigid"], indent=1))
    if "mc-compile" in sections:
        _merge("mc_compile", {lay: _child(["mc", lay]) for lay in ("array", "scalar")})
        print(json.dumps(json.loads(OUT.read_text())["mc_compile"], indent=1))


if __name__ == "__main__":
    main()
