"""MorphGap benchmarks (not tests): throughput, the scripted baseline, Monte-Carlo compile time.

Run: ``python benchmarks/bench_env.py [throughput] [baseline] [rigid] [mc-compile]
[--episodes N] [--default-pipeline]`` (no section: throughput, baseline and mc-compile). Each section runs in a fresh process (cold compile; float32 or
float64 chosen before any array is built) and merges its figures into
``benchmarks/results_env.json`` with the load average seen at its start: the 2-core machine
is shared with other work, so the figures are lower bounds of what a quiet machine gives.

- throughput: env-steps/s of the vmapped, jitted step at 256 envs (20 ms agent step, 2 ms
  control, 1 kHz RK4 physics, the full morphing dynamics and the clearance to the wall),
  float32 (``jax_enable_x64`` off) and float64; the default task (position mode), compiled
  with ``FAST_COMPILE_OPTIONS`` (``--default-pipeline``: XLA's defaults too). Two starts:
  ``far`` (the reset states, every env over 1 m from the wall) and ``near_wall`` (every env
  0.4 m before the wall's plane, where the clearance's exact step runs for the batch).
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


def _merge(section: str, data: dict) -> None:
    res = json.loads(OUT.read_text()) if OUT.exists() else {}
    res["machine"] = {
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "note": "2-core VM shared with other agents' jobs: figures are lower bounds",
    }
    res[section] = data
    OUT.write_text(json.dumps(res, indent=2) + "\n")


def throughput(dtype: str, steps: int = 20, default_pipeline: bool = False) -> dict:
    import equinox as eqx
    import jax

    if dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    from morphquad.envs import MorphGapParams, reset, step
    from morphquad.scalarize import FAST_COMPILE_OPTIONS

    out: dict = {"dtype": dtype, "n_envs": N_ENVS, "load_avg_start": os.getloadavg()[0]}
    p = MorphGapParams()
    keys = jax.random.split(jax.random.PRNGKey(0), N_ENVS)
    obs, st = jax.jit(jax.vmap(reset, in_axes=(0, None)))(keys, p)
    acts = jnp.zeros((N_ENVS, p.action_dim), obs.dtype)
    # every env 0.4 m before the wall's plane: the clearance's exact step runs at every sample
    # (it runs for the whole batch as soon as one env is within EXACT_WITHIN of the wall)
    pos = st.sim.plant.pos_w.at[:, 0].set(st.episode.opening[:, 0] - 0.4)
    near = eqx.tree_at(lambda s: s.sim.plant.pos_w, st, pos)
    pipelines = [("fast_compile", FAST_COMPILE_OPTIONS)]
    if default_pipeline:
        pipelines.append(("default_pipeline", None))
    for name, opts in pipelines:
        f = jax.jit(jax.vmap(step, in_axes=(0, 0, 0, None)), compiler_options=opts)
        t0 = time.perf_counter()
        o, s2, *_ = f(keys, st, acts, p)
        jax.block_until_ready(o)
        compile_s = time.perf_counter() - t0
        rates = {}
        for case, start in (("far", st), ("near_wall", near)):
            best = float("inf")
            for _ in range(3):
                s = start
                t0 = time.perf_counter()
                for _ in range(steps):
                    o, s, *_ = f(keys, s, acts, p)
                jax.block_until_ready(o)
                best = min(best, time.perf_counter() - t0)
            rates[case] = N_ENVS * steps / best
        out[name] = {
            "compile_s": compile_s,
            "env_steps_per_s": rates["far"],
            "physics_steps_per_s": rates["far"] * 20,
            "env_steps_per_s_near_wall": rates["near_wall"],
            "obs_dtype": str(o.dtype),
        }
    out["load_avg_end"] = os.getloadavg()[0]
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


def main() -> None:
    argv = sys.argv[1:]
    if argv and argv[0] == "--child":
        kind, arg = argv[1], argv[2]
        import warnings

        warnings.simplefilter("ignore")  # the reference vehicle's clearance warning
        if kind == "throughput":
            print(json.dumps(throughput(arg, default_pipeline="--default-pipeline" in argv)))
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
        extra = ["--default-pipeline"] if "--default-pipeline" in argv else []
        _merge(
            "throughput",
            {d: _child(["throughput", d, *extra]) for d in ("float32", "float64")},
        )
        print(json.dumps(json.loads(OUT.read_text())["throughput"], indent=1))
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
