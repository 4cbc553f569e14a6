"""Batch throughput before and after a code change, interleaved (not a test).

Issue 10 asks that writing the step as named stages costs at most 5 % of the batch
throughput. Timings on a shared 2-core machine drift by tens of percent between minutes, so
this script measures both versions alternately from one parent process: round ``r`` runs the
base commit, then the working tree, each in a fresh interpreter (same case, same layout), and
keeps the best of the rounds per side. The base commit is checked out with ``git worktree``
into a temporary folder.

Run:  python benchmarks/bench_stages.py [--base COMMIT] [--rounds 3] [--runs 1000]

Writes ``benchmarks/results_stages.json``: drone-steps/s per round and side, the best of each,
and the ratio after/before per layout.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

CHILD = r"""
import json, sys, time
import jax
jax.config.update("jax_enable_x64", True)
from morphquad.disturbances import ChannelDisturbance, Sine
from morphquad.montecarlo import simulate_batch
from morphquad.morphing import paper_schedule
from morphquad.sim import Scenario

runs, duration, layout = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
d = ChannelDisturbance(roll=Sine(8.0, 2.0), pitch=Sine(8.0, 2.0), yaw=Sine(2.0, 2.0))
sc = Scenario(name="case2", duration=duration, morph=paper_schedule(), disturbance=d)
vary = {"airframe.body_mass": "normal:0.3,0.01"}
kw = dict(vary=vary, summary_only=True, chunk_size=runs, layout=layout)
simulate_batch(sc, runs, **kw)  # compile
best = float("inf")
for _ in range(3):
    t0 = time.perf_counter()
    simulate_batch(sc, runs, **kw)
    best = min(best, time.perf_counter() - t0)
print(json.dumps({"drone_steps_per_s": runs * sc.n_steps / best, "seconds": best}))
"""


def measure(src: Path, runs: int, duration: float, layout: str) -> float:
    """Drone-steps/s of one fresh interpreter importing morphquad from ``src``."""
    env = dict(os.environ, PYTHONPATH=str(src), MORPHQUAD_CACHE_DIR="off")
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(runs), str(duration), layout],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return float(json.loads(out.stdout.strip().splitlines()[-1])["drone_steps_per_s"])


def main() -> None:
    """Interleave the base commit and the working tree; write the JSON."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--base", default="9933455", help="commit before the change (default: %(default)s)"
    )
    p.add_argument("--rounds", type=int, default=3, help="alternations (default: %(default)s)")
    p.add_argument("--runs", type=int, default=1000, help="runs per batch (default: %(default)s)")
    p.add_argument("--duration", type=float, default=0.5, help="s per run (default: %(default)s)")
    a = p.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="morphquad-base-"))
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "-q", str(tmp), a.base], check=True)
    try:
        sides = {"before": tmp / "src", "after": ROOT / "src"}
        rows: dict[str, dict[str, list[float]]] = {}
        for layout in ("array", "scalar"):
            rows[layout] = {"before": [], "after": []}
            for r in range(a.rounds):
                for side, src in sides.items():
                    v = measure(src, a.runs, a.duration, layout)
                    rows[layout][side].append(v)
                    print(f"{layout:6s} round {r + 1} {side:6s} {v / 1e3:8.1f} k drone-steps/s")
        result = {
            "base": a.base,
            "runs": a.runs,
            "duration_s": a.duration,
            "machine": f"{platform.machine()}, {os.cpu_count()} cores",
            "load_average_at_end": os.getloadavg(),
            "layouts": {
                lay: {
                    **v,
                    "best_before": max(v["before"]),
                    "best_after": max(v["after"]),
                    "ratio_after_over_before": max(v["after"]) / max(v["before"]),
                }
                for lay, v in rows.items()
            },
        }
        (HERE / "results_stages.json").write_text(json.dumps(result, indent=2))
        for lay, v in result["layouts"].items():
            print(f"{lay}: after/before = {v['ratio_after_over_before']:.3f}")
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tmp)])


if __name__ == "__main__":
    main()
