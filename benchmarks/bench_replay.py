"""Replay benchmark (not a test): writes benchmarks/results_replay.json, prints a line.

Run:  python benchmarks/bench_replay.py

Case (issue targets: a 10 s run at 30 frames/s in under 150 kB, written in under 0.5 s): the
``hover`` scenario (X -> H morph at 3-5 s) run for 10 s at 1 kHz (10 000 logged samples), written
as one self-contained HTML page at 30 frames/s (300 frames): the size of the file and the best
and median of five writes (payload and page, from the SimResult to the file; the first one
also reported on its own). For comparison,
a GIF of the same 300 frames through matplotlib's Pillow writer (``SimResult.animate("x.gif")``,
480 x 320 px), written once; its time is reported as a ratio to the HTML writer's.
"""

from __future__ import annotations

import json
import platform
import statistics
import tempfile
import time
import warnings
from pathlib import Path

import jax


def main() -> None:
    """Time the HTML and GIF writers and write ``benchmarks/results_replay.json``."""
    jax.config.update("jax_enable_x64", True)
    import morphquad as mq

    warnings.simplefilter("ignore")  # the default preset's propeller-overlap warning
    sc = mq.load_scenario("hover").replace(duration=10.0)
    result = mq.simulate(sc)
    out = Path(tempfile.mkdtemp())
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        rep = result.animate(out / "hover.html", scenario=sc, fps=30)
        times.append(time.perf_counter() - t0)
    size = (out / "hover.html").stat().st_size
    t0 = time.perf_counter()
    result.animate(out / "hover.gif", scenario=sc, fps=30)
    gif_s = time.perf_counter() - t0
    frames = rep.payload["runs"][0]["n"]
    res = {
        "case": "hover, 10 s at 1 kHz (10000 samples), 30 frames/s",
        "frames": frames,
        "html_bytes": size,
        "html_kB": round(size / 1000, 1),
        "html_target_kB": 150,
        "html_write_first_s": round(times[0], 4),
        "html_write_best_s": round(min(times), 4),
        "html_write_median_s": round(statistics.median(times), 4),
        "html_target_s": 0.5,
        "gif_bytes": (out / "hover.gif").stat().st_size,
        "gif_write_s": round(gif_s, 2),
        "gif_over_html_time": round(gif_s / min(times), 1),
        "machine": f"{platform.machine()}, {platform.python_version()}",
    }
    path = Path(__file__).with_name("results_replay.json")
    path.write_text(json.dumps(res, indent=2) + "\n")
    print(
        f"replay: {frames} frames, HTML {res['html_kB']} kB in {res['html_write_best_s']} s "
        f"(median {res['html_write_median_s']} s); GIF {gif_s:.1f} s "
        f"({res['gif_over_html_time']}x the HTML writer); wrote {path}"
    )


if __name__ == "__main__":
    main()
