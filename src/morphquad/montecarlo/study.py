"""Resumable studies on disk, reports and figures, and the ``morphquad montecarlo`` command.

:func:`run_study` writes a manifest and one file per finished chunk under its output folder, so
an interrupted study resumes where it stopped; chunks can run on any executor (serial by
default, Dask with :mod:`morphquad.distributed`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..sim import Scenario
from .batch import (
    METRICS,
    BatchResult,
    Layout,
    _chunk_layout,
    _merge,
    _scalarized,
    compute_chunk,
)
from .vary import _vary_dict, parse_vary

__all__ = ["Executor", "main", "run_study", "write_report"]

_FORMAT = "morphquad-montecarlo/1"

# --------------------------------------------------------------------------------------------
# Resumable studies on disk


def _fingerprint(scenario: Scenario) -> str:
    return hashlib.sha256(repr(scenario).encode()).hexdigest()[:16]


def _chunk_path(out: Path, c: int) -> Path:
    return out / "chunks" / f"chunk_{c:05d}.npz"


def _save_chunk(path: Path, res: Mapping[str, Any]) -> None:
    arrays = {k: np.asarray(res[k]) for k in ("index", "seed", "status", "step_end")}
    arrays.update({f"m:{k}": v for k, v in res["metrics"].items()})
    arrays.update({f"p:{k}": v for k, v in res["params"].items()})
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays)  # type: ignore[arg-type]
    os.replace(tmp, path)  # atomic: a chunk file on disk is always complete


def _load_chunk(path: Path, expect: int) -> dict[str, Any] | None:
    try:
        with np.load(path) as z:
            res: dict[str, Any] = {k: z[k] for k in ("index", "seed", "status", "step_end")}
            res["metrics"] = {k[2:]: z[k] for k in z.files if k.startswith("m:")}
            res["params"] = {k[2:]: z[k] for k in z.files if k.startswith("p:")}
    except (OSError, ValueError, KeyError, EOFError):
        return None
    if res["index"].size != expect or set(res["metrics"]) != set(METRICS):
        return None
    res["logs"] = None
    return res


class _Progress:
    def __init__(self, total: int, done: int, enabled: bool) -> None:
        self.total, self.done, self.bar = total, done, None
        self.enabled, self.t0 = enabled, time.perf_counter()
        if enabled:
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=total, initial=done, unit="run", desc="montecarlo")
            except ImportError:
                pass

    def update(self, n: int) -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
        elif self.enabled:
            rate = self.done / max(time.perf_counter() - self.t0, 1e-9)
            print(f"montecarlo: {self.done}/{self.total} runs ({rate:.1f} runs/s)", file=sys.stderr)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


Executor = Callable[
    [Callable[[int], dict[str, Any]], Sequence[int]], Iterable[tuple[int, dict[str, Any]]]
]


def _serial(
    task: Callable[[int], dict[str, Any]], todo: Sequence[int]
) -> Iterator[tuple[int, dict[str, Any]]]:
    for c in todo:
        yield c, task(c)


def run_study(
    scenario: Scenario,
    n_runs: int,
    out: str | Path,
    *,
    seed: int = 0,
    vary: Mapping[str, str] | Sequence[str] | None = None,
    chunk_size: int | None = None,
    progress: bool = True,
    max_chunks: int | None = None,
    scenario_source: str | None = None,
    executor: Executor | None = None,
    figures: bool = True,
    layout: Layout = "auto",
) -> BatchResult:
    """A resumable summary-only study written chunk by chunk under ``out``.

    ``out/manifest.json`` records the scenario, seed, vary specification and chunking;
    ``out/chunks/chunk_NNNNN.npz`` holds each finished chunk (written atomically). Calling
    again with the same arguments skips the chunks on disk, so an interrupted study resumes
    where it stopped. When every chunk is done, ``summary.json``, ``metrics.csv`` and the
    figures ``hist_metrics.png`` and ``worst_runs.png`` are written.

    Args:
        scenario, n_runs, seed, vary, chunk_size: as :func:`simulate_batch` (summary only).
        out: output folder.
        progress: show a progress bar (tqdm if installed, else lines on stderr).
        max_chunks: compute at most this many new chunks, then return what is done (a partial
            result; for tests and time-boxed sessions).
        scenario_source: how the scenario was named (for the manifest).
        executor: ``executor(task, chunk_indices)`` yielding ``(index, result)`` in any order;
            default serial (see :mod:`morphquad.distributed`).
        figures: write the figures (matplotlib, Agg backend).
        layout: how the chunks are compiled (:data:`~morphquad.montecarlo.batch.Layout`).

    Raises:
        ConfigError: ``out`` holds a different study.
    """
    specs = parse_vary(vary)
    size, n_chunks = _chunk_layout(n_runs, chunk_size, True)
    _scalarized(scenario, int(n_runs), size, layout)  # checks ``layout``
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    manifest = {
        "format": _FORMAT,
        "scenario": scenario_source or scenario.name,
        "scenario_fingerprint": _fingerprint(scenario),
        "runs": int(n_runs),
        "seed": int(seed),
        "vary": _vary_dict(specs),
        "chunk_size": size,
        "n_chunks": n_chunks,
        "metrics": list(METRICS),
        "duration": scenario.duration,
        "dt": scenario.dt,
        "layout": layout,
    }
    mpath = out / "manifest.json"
    if mpath.exists():
        old = json.loads(mpath.read_text())
        diff = [k for k in manifest if k != "scenario" and old.get(k) != manifest[k]]
        if diff:
            raise ConfigError(
                "out",
                str(out),
                "a new folder or the folder of this same study",
                f"it holds another study (differs in {', '.join(diff)}); use another --out",
            )
    else:
        mpath.write_text(json.dumps(manifest, indent=2))
    done: dict[int, dict[str, Any]] = {}
    for c in range(n_chunks):
        expect = min(size, n_runs - c * size)
        p = _chunk_path(out, c)
        if p.exists() and (res := _load_chunk(p, expect)) is not None:
            done[c] = res
    todo = [c for c in range(n_chunks) if c not in done]
    if max_chunks is not None:
        todo = todo[: max(int(max_chunks), 0)]
    bar = _Progress(int(n_runs), sum(r["index"].size for r in done.values()), progress)
    task = _ChunkTask(scenario, int(n_runs), size, int(seed), tuple(s.text for s in specs), layout)
    try:
        for c, res in (executor or _serial)(task, todo):
            _save_chunk(_chunk_path(out, c), res)
            done[c] = res
            bar.update(int(res["index"].size))
    finally:
        bar.close()
    result = _merge(scenario, seed, specs, list(done.values()))
    if len(done) == n_chunks:
        write_report(result, out, figures=figures)
    return result


@dataclasses.dataclass(frozen=True)
class _ChunkTask:
    """A picklable ``chunk index -> chunk result`` function (a Dask task)."""

    scenario: Scenario
    n_runs: int
    chunk_size: int
    seed: int
    vary: tuple[str, ...]
    layout: Layout = "auto"

    def __call__(self, chunk_index: int) -> dict[str, Any]:
        return compute_chunk(
            self.scenario,
            self.n_runs,
            chunk_index,
            self.chunk_size,
            seed=self.seed,
            vary=list(self.vary),
            summary_only=True,
            layout=self.layout,
        )


def write_report(result: BatchResult, out: str | Path, figures: bool = True) -> dict[str, Any]:
    """Write ``summary.json``, ``metrics.csv`` and (optionally) figures; return the summary."""
    out = Path(out)
    summ = result.summary()
    (out / "summary.json").write_text(json.dumps(summ, indent=2, allow_nan=True))
    result.to_dataframe().to_csv(out / "metrics.csv")
    if figures:
        _figures(result, out)
    return summ


def _figures(result: BatchResult, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    units = {
        "pos_rmse": "m",
        "pos_peak": "m",
        "att_rmse": "rad",
        "est_rms": "rad/s^2",
        "sat_time": "s",
    }
    ok = result.ok
    fig, axes = plt.subplots(1, len(METRICS), figsize=(3.2 * len(METRICS), 2.8))
    for ax, m in zip(axes, METRICS, strict=True):
        v = result.metrics[m][ok & np.isfinite(result.metrics[m])]
        ax.hist(v, bins=min(40, max(5, v.size // 5 + 1)))
        ax.set_xlabel(f"{m} ({units[m]})")
    axes[0].set_ylabel("runs")
    fig.suptitle(f"{result.scenario.name}: {result.n_runs} runs, {np.sum(~ok)} failed")
    fig.tight_layout()
    fig.savefig(out / "hist_metrics.png", dpi=110)
    plt.close(fig)
    # worst runs by position RMSE (failed runs first)
    score = np.where(ok, np.nan_to_num(result.metrics["pos_rmse"], nan=np.inf), np.inf)
    worst = np.argsort(-score, kind="stable")[: min(10, result.n_runs)]
    fig, ax = plt.subplots(figsize=(6, 3))
    vals = np.where(np.isfinite(score[worst]), score[worst], 0.0)
    colors = ["tab:red" if not ok[i] else "tab:blue" for i in worst]
    ax.bar([str(int(i)) for i in worst], vals, color=colors)
    ax.set_xlabel("run (red: did not succeed)")
    ax.set_ylabel("pos_rmse (m)")
    ax.set_title("worst runs (rerun one with simulate(scenario_for_run(...)))", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "worst_runs.png", dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------------------------
# Command line


def _print_summary(summ: Mapping[str, Mapping[str, float]]) -> None:
    a = summ["_all"]
    print(f"runs {int(a['runs'])}, failed {int(a['failed'])} ({100 * a['failure_rate']:.1f} %)")
    print(f"{'metric':<10}{'mean':>12}{'p5':>12}{'p50':>12}{'p95':>12}{'max':>12}{'fail %':>8}")
    for m in METRICS:
        s = summ[m]
        print(
            f"{m:<10}{s['mean']:>12.4g}{s['p5']:>12.4g}{s['p50']:>12.4g}{s['p95']:>12.4g}"
            f"{s['max']:>12.4g}{100 * s['failure_rate']:>8.1f}"
        )


def main(args: Any) -> int:
    """``morphquad montecarlo`` (arguments defined in :mod:`morphquad.cli`)."""
    from ..scenario import load_scenario

    scenario = load_scenario(args.scenario)
    specs = parse_vary(list(args.vary))
    common = dict(
        seed=args.seed,
        vary=[s.text for s in specs],
        chunk_size=args.chunk,
        progress=not args.no_progress,
        scenario_source=str(args.scenario),
        layout=args.layout,
    )
    if args.workers is not None or args.scheduler is not None:
        from ..distributed import run_study_distributed

        result = run_study_distributed(
            scenario, args.runs, args.out, workers=args.workers, scheduler=args.scheduler, **common
        )
    else:
        result = run_study(scenario, args.runs, args.out, **common)
    _print_summary(result.summary())
    print(f"results in {args.out} (summary.json, metrics.csv, hist_metrics.png, worst_runs.png)")
    return 0
