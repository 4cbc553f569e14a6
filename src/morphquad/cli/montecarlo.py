"""``morphquad montecarlo``: the command-line glue over :func:`morphquad.montecarlo.run_study`.

``--workers`` / ``--scheduler`` choose a Dask executor (:func:`morphquad.distributed.dask_executor`);
the study itself is the same call either way. ``--animate FILE`` flies the ``--animate-worst K``
worst runs again alone, with their full logs (:func:`worst_runs`, :func:`animate_worst`), and
writes their replay side by side (docs/replay.md).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from typing import Any

__all__ = ["animate_worst", "main", "print_summary", "worst_runs"]


def print_summary(summ: Mapping[str, Mapping[str, float]]) -> None:
    """Print a study's :meth:`~morphquad.montecarlo.BatchResult.summary` as a table."""
    from ..montecarlo import METRICS

    a = summ["_all"]
    print(
        f"runs {int(a['runs'])}, invalid parameters {int(a.get('invalid', 0))} (not simulated), "
        f"failed {int(a['failed'])} ({100 * a['failure_rate']:.1f} % of the simulated runs)"
    )
    print(f"{'metric':<10}{'mean':>12}{'p5':>12}{'p50':>12}{'p95':>12}{'max':>12}{'fail %':>8}")
    for m in METRICS:
        s = summ[m]
        print(
            f"{m:<10}{s['mean']:>12.4g}{s['p5']:>12.4g}{s['p50']:>12.4g}{s['p95']:>12.4g}"
            f"{s['max']:>12.4g}{100 * s['failure_rate']:>8.1f}"
        )


def worst_runs(result: Any, k: int) -> list[int]:
    """The ``k`` worst simulated runs of a study: failed runs first, then by position RMSE.

    The order of the study's ``worst_runs.png``; runs whose draw failed a validator
    (INVALID_PARAMETERS) were never flown and are left out.

    Args:
        result: the study's :class:`~morphquad.montecarlo.BatchResult`.
        k: how many.
    """
    import numpy as np

    ok = np.asarray(result.ok)
    rmse = np.nan_to_num(np.asarray(result.metrics["pos_rmse"], float), nan=np.inf)
    score = np.where(ok, rmse, np.inf)
    order = np.argsort(-score, kind="stable")
    return [int(i) for i in order if not result.invalid[i]][:k]


def animate_worst(result: Any, k: int, path: str) -> Any:
    """Fly the :func:`worst_runs` again alone (full logs) and write their replay to ``path``.

    Returns:
        The written path, or None when no run was simulated.
    """
    from ..montecarlo import scenario_for_run
    from ..replay import animate
    from ..sim import simulate

    picked = worst_runs(result, k)
    if not picked:
        return None
    scs = [scenario_for_run(result.scenario, i, result.seed, result.vary) for i in picked]
    runs = [simulate(sc) for sc in scs]
    rmse = result.metrics["pos_rmse"]
    labels = [
        f"run {i}: {r.status.name}, pos_rmse {float(rmse[i]):.3g} m"
        for i, r in zip(picked, runs, strict=True)
    ]
    layout = "side" if len(runs) <= 3 else "overlay"
    return animate(runs, path, scenario=scs, labels=labels, layout=layout, option="--animate").path


def main(args: Any) -> int:
    """``morphquad montecarlo`` (arguments defined in :func:`morphquad.cli.build_parser`).

    Returns 0, or 130 when interrupted (the finished chunks are saved; rerunning resumes).
    """
    from contextlib import nullcontext

    from ..montecarlo import StudyInterrupted, list_vary_paths, parse_vary, run_study
    from ..results import check_output_dir
    from ..scenario import load_scenario

    if args.list_paths:
        print("\n".join(list_vary_paths(load_scenario(args.scenario))))
        return 0
    check_output_dir(args.out)
    animate = getattr(args, "animate", None)
    if animate is not None:
        from ..replay import check_target

        check_target(animate)  # before the study
    scenario = load_scenario(args.scenario)
    specs = parse_vary(list(args.vary))
    overwrite = bool(getattr(args, "overwrite", False))
    if args.workers is not None or args.scheduler is not None:
        from ..distributed import dask_executor

        executor: Any = dask_executor(workers=args.workers, scheduler=args.scheduler)
    else:
        executor = nullcontext(None)  # run_study's serial default
    try:
        with executor as ex:
            result = run_study(
                scenario,
                args.runs,
                args.out,
                seed=args.seed,
                vary=[s.text for s in specs],
                chunk_size=args.chunk,
                progress=not args.no_progress,
                scenario_source=str(args.scenario),
                layout=args.layout,
                overwrite=overwrite,
                executor=ex,
            )
    except StudyInterrupted as stop:
        again = " without --overwrite" if overwrite else ""
        print(
            f"morphquad: interrupted: {stop.saved} of {stop.total} runs saved in {stop.out}; "
            f"rerun the same command{again} to resume",
            file=sys.stderr,
        )
        return 130
    print_summary(result.summary())
    print(f"results in {args.out} (summary.json, metrics.csv, hist_metrics.png, worst_runs.png)")
    if animate is not None:
        written = animate_worst(result, int(getattr(args, "animate_worst", 3)), animate)
        print(f"wrote {written}" if written else "no simulated run to animate")
    return 0
