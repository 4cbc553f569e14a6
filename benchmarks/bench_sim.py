"""Simulation throughput benchmark (not a test): writes benchmarks/results.json, prints a table.

Run:  /work/venv/bin/python benchmarks/bench_sim.py [--quick]

Cases
- single: one closed-loop run, paper-case2-like (the paper's X->H morph at 7-8 s, sine channel
  disturbances, GPI(m=4) ADRC attitude + PD position cascade, RK4, 1 kHz, 10 s): compile time
  and steps/s after compilation.
- batch N: ``simulate_batch(..., summary_only=True)`` with the body mass varied, N = 1, 100,
  1000, 10000 drone runs in chunks of at most 1000 (durations per case in the JSON; the large
  cases use shorter durations to keep the benchmark to a few minutes on a small CPU). They run
  in the layout simulate_batch picks: scalarised from 2e7 drone-steps, so only N = 10000.
- layouts: N = 1000 in the scalarised and in the array layout, same process, as a ratio.
- crazyflow: the same hover task in crazyflow (if it installs and runs), as a ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

import jax
import numpy as np

# the recorded results are float64: chosen before any array is built (morphquad leaves it alone)
jax.config.update("jax_enable_x64", True)

from morphquad.disturbances import ChannelDisturbance, Sine  # noqa: E402
from morphquad.montecarlo import compute_chunk, simulate_batch  # noqa: E402
from morphquad.morphing import paper_schedule  # noqa: E402
from morphquad.sim import Scenario, _run_jit, build_model  # noqa: E402

HERE = Path(__file__).resolve().parent


def rss_mb() -> float:
    try:
        import psutil

        return psutil.Process().memory_info().rss / 2**20
    except ImportError:
        return float("nan")


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: kB


def paper_case2(duration: float = 10.0) -> Scenario:
    d = ChannelDisturbance(roll=Sine(8.0, 2.0), pitch=Sine(8.0, 2.0), yaw=Sine(2.0, 2.0))
    return Scenario(
        name="paper-case2-like", duration=duration, morph=paper_schedule(), disturbance=d
    )


def bench_single(duration: float) -> dict:
    sc = paper_case2(duration)
    model = build_model(sc)
    t0 = time.perf_counter()
    out = _run_jit(model, jax.random.PRNGKey(0))
    jax.block_until_ready(out)
    first = time.perf_counter() - t0
    times = []
    for k in range(3):
        t0 = time.perf_counter()
        jax.block_until_ready(_run_jit(model, jax.random.PRNGKey(k + 1)))
        times.append(time.perf_counter() - t0)
    run = min(times)
    return {
        "duration_s": duration,
        "steps": sc.n_steps,
        "status": int(out[1]),
        "compile_s": first - run,
        "run_s": run,
        "steps_per_s": sc.n_steps / run,
    }


def bench_batch(n: int, duration: float) -> dict:
    sc = paper_case2(duration)
    vary = {"airframe.body_mass": "scale_normal:0.05"}
    chunk = min(n, 1000)
    rss0 = rss_mb()
    t0 = time.perf_counter()  # compile: the first chunk of this very study (same layout)
    compute_chunk(sc, n, 0, chunk, vary=vary, summary_only=True)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = simulate_batch(sc, n, vary=vary, summary_only=True, chunk_size=chunk)
    run = time.perf_counter() - t0
    return {
        "n": n,
        "duration_s": duration,
        "chunk_size": chunk,
        "drone_steps": n * sc.n_steps,
        "first_call_s": first,
        "run_s": run,
        "drone_steps_per_s": n * sc.n_steps / run,
        "failed": int(np.sum(~res.ok)),
        "rss_before_mb": rss0,
        "rss_after_mb": rss_mb(),
        "peak_rss_mb": peak_mb(),
    }


def bench_layouts(n: int, duration: float, reps: int = 3) -> dict:
    """The same batch in the scalarised layout (the default for chunks of >= 64 runs) and in the
    array layout (plain ``vmap``), in this process, runs interleaved and the best of ``reps``
    kept for each (this VM's speed drifts by up to 2x over minutes): the ratio isolates
    morphquad.scalarize."""
    import morphquad.montecarlo.batch as batch_mod

    sc = paper_case2(duration)
    vary = {"airframe.body_mass": "scale_normal:0.05"}
    layouts = {"scalarized": 0, "arrays": 10**18}  # SCALARIZE_MIN_DRONE_STEPS
    out: dict = {"n": n, "duration_s": duration, "reps": reps}
    saved = batch_mod.SCALARIZE_MIN_DRONE_STEPS
    try:
        for name, threshold in layouts.items():  # compile both first
            batch_mod.SCALARIZE_MIN_DRONE_STEPS = threshold
            t0 = time.perf_counter()
            simulate_batch(sc, n, vary=vary, summary_only=True, chunk_size=n)
            out[name] = {"first_call_s": time.perf_counter() - t0, "run_s": float("inf")}
        for _ in range(reps):
            for name, threshold in layouts.items():
                batch_mod.SCALARIZE_MIN_DRONE_STEPS = threshold
                t0 = time.perf_counter()
                simulate_batch(sc, n, vary=vary, summary_only=True, chunk_size=n)
                out[name]["run_s"] = min(out[name]["run_s"], time.perf_counter() - t0)
    finally:
        batch_mod.SCALARIZE_MIN_DRONE_STEPS = saved
    for name in layouts:
        out[name]["drone_steps_per_s"] = n * sc.n_steps / out[name]["run_s"]
    out["ratio_scalarized_over_arrays"] = (
        out["scalarized"]["drone_steps_per_s"] / out["arrays"]["drone_steps_per_s"]
    )
    return out


def bench_memory(n: int, duration: float) -> dict:
    """Peak RSS of a summary-only study of ``n`` runs, measured in a fresh process.

    In summary mode the metrics are accumulated in the scan carry, so memory does not depend on
    the duration: the cases at two durations show it, and the 10 s figure follows. Measured in
    the scalarised layout, the one ``layout="auto"`` picks for 100 000 runs of 10 s.
    """
    import subprocess

    code = (
        "import json, resource, sys; sys.argv = ['x'];"
        "import morphquad; from benchmarks.bench_sim import paper_case2;"
        "from morphquad.montecarlo import compute_chunk, simulate_batch;"
        f"r = simulate_batch(paper_case2({duration}), {n}, vary={{'airframe.body_mass': "
        "'scale_normal:0.05'}, summary_only=True, chunk_size=1000, layout='scalar');"
        "print(json.dumps({'peak_rss_mb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss"
        " / 1024, 'failed': int((~r.ok).sum())}))"
    )
    t0 = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=HERE.parent, check=True
    )
    res = json.loads(out.stdout.strip().splitlines()[-1])
    return {"n": n, "duration_s": duration, "wall_s": time.perf_counter() - t0, **res}


def bench_crazyflow(duration: float, ours_steps_per_s: float) -> dict:
    try:
        import crazyflow  # noqa: F401
        from crazyflow.sim import Sim
    except Exception as exc:  # noqa: BLE001  (record any install/import failure)
        return {"ok": False, "reason": f"import failed: {type(exc).__name__}: {exc}"}
    try:
        from crazyflow.sim.integration import Integrator

        integ = getattr(Integrator, "rk4", Integrator.euler)
        # hover task: state (position) control to 1 m, physics at 1 kHz
        sim = Sim(n_worlds=1, n_drones=1, control="state", freq=1000, integrator=integ)
        sim.reset()
        cmd = np.zeros((1, 1, 16))  # crazyflow 0.4 state command layout
        cmd[..., 2] = 1.0
        n = int(duration * 1000)
        steps_per_call = max(sim.freq // sim.control_freq, 1)
        sim.state_control(cmd)
        sim.step(steps_per_call)  # compile
        t0 = time.perf_counter()
        done = 0
        while done < n:
            sim.state_control(cmd)
            sim.step(steps_per_call)
            done += steps_per_call
        run = time.perf_counter() - t0
        rate = done / run
        return {
            "ok": True,
            "integrator": integ.name,
            "steps_per_call": steps_per_call,
            "steps_per_s": rate,
            "ratio_morphquad_over_crazyflow": ours_steps_per_s / rate,
        }
    except Exception as exc:  # noqa: BLE001
        return {"ok": False, "reason": f"run failed: {type(exc).__name__}: {str(exc)[:300]}"}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--quick", action="store_true", help="shorter durations (smoke test)")
    a = p.parse_args()
    q = 0.2 if a.quick else 1.0
    res: dict = {
        "machine": {
            "platform": platform.platform(),
            "python": sys.version.split()[0],
            "cpu_count": os.cpu_count(),
            "processor": platform.processor(),
            "jax": jax.__version__,
            "backend": jax.default_backend(),
            "dtype": "float64",
        },
        "targets": {
            "single_steps_per_s": 200_000,
            "batched_drone_steps_per_s_at_N>=1000": 10_000_000,
            "compile_s": 3.0,
            "memory_100k_summary_runs_10s_mb": 2048,
        },
    }
    res["single"] = bench_single(10.0 * q)
    res["batch"] = [
        bench_batch(n, d * q) for n, d in ((1, 10.0), (100, 10.0), (1000, 5.0), (10000, 2.0))
    ]
    res["layouts"] = bench_layouts(1000, 1.0 * q)
    res["crazyflow"] = bench_crazyflow(2.0, res["single"]["steps_per_s"])
    res["memory"] = [bench_memory(n, d) for n, d in ((10_000, 0.01), (10_000, 0.05))]
    res["memory"].append(bench_memory(100_000 if not a.quick else 20_000, 0.01))
    res["peak_rss_mb"] = peak_mb()
    out = HERE / ("results_quick.json" if a.quick else "results.json")
    out.write_text(json.dumps(res, indent=2))
    s = res["single"]
    print(f"{'case':<28}{'measured':>16}{'target':>14}")
    print(f"{'single compile (s)':<28}{s['compile_s']:>16.2f}{'< 3':>14}")
    print(f"{'single steps/s':<28}{s['steps_per_s']:>16,.0f}{'>= 200,000':>14}")
    for b in res["batch"]:
        label = f"batch N={b['n']} ({b['duration_s']:g} s)"
        tgt = ">= 1e7" if b["n"] >= 1000 else ""
        print(
            f"{label:<28}{b['drone_steps_per_s']:>16,.0f}{tgt:>14}   peak RSS "
            f"{b['peak_rss_mb']:.0f} MB, first call {b['first_call_s']:.1f} s"
        )
    lay = res["layouts"]
    print(
        f"{'N=1000 scalarized/arrays':<28}{lay['ratio_scalarized_over_arrays']:>16.2f}"
        f"   ({lay['scalarized']['drone_steps_per_s']:,.0f} vs "
        f"{lay['arrays']['drone_steps_per_s']:,.0f} drone-steps/s)"
    )
    for mem in res["memory"]:
        label = f"memory {mem['n']} runs ({mem['duration_s']:g} s)"
        print(f"{label:<28}{mem['peak_rss_mb']:>13,.0f} MB{'< 2048 MB':>14}")
    cf = res["crazyflow"]
    print(
        "crazyflow:",
        f"ratio {cf['ratio_morphquad_over_crazyflow']:.3g}" if cf["ok"] else cf["reason"],
    )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
