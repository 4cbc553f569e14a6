"""``morphquad gap SCENARIO``: plan, fly and judge a gap traversal (a scenario with ``[plan]``).

The command loads the scenario (its ``[plan]`` is planned through its ``[[world.walls]]``; a
refusal is an error, exit 2, with the planner's numbers), simulates it, prints the plan and the
gap metrics (:func:`morphquad.planning.metrics.gap_metrics`) and writes into ``--out``:
``NAME.nc``, ``NAME.csv`` (as ``morphquad run``), ``NAME-gap.json`` (plan and metrics) and, with
``--plot``, ``NAME-gap.png``/``.svg`` (:func:`morphquad.plotting_gap.plot_gap`); ``--animate
FILE`` writes the run's replay (docs/replay.md). Exit 0 when the
vehicle passed, 3 when it did not (a collision, a divergence, or the wall not crossed).
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..results import json_safe

__all__ = ["gap_report", "main", "plan_dict", "run_gap"]


def plan_dict(plan: Any) -> dict[str, Any]:
    """The plan's numbers (SI units, angles in deg) as a JSON-ready dict.

    Args:
        plan: a :class:`~morphquad.planning.Plan`.
    """
    times = (
        "t_depart", "t_morph_start", "t_morph_end", "t_pass_in", "t_front", "t_exit",
        "t_pass_out", "t_morph_back_start", "t_morph_back_end", "t_goal", "duration",
    )  # fmt: skip
    out: dict[str, Any] = {
        "shape_deg": [round(float(a), 3) for a in plan.shape.arm_angles_deg],
        "predicted_clearance_m": float(plan.min_clearance),
        "margin_m": float(plan.margin),
        "tilt_deg": math.degrees(float(plan.tilt)),
        "footprint_width_m": float(plan.shape.width),
        "footprint_height_m": float(plan.shape.height),
        "speed_m_s": float(plan.speed),
        "peak_tilt_deg": math.degrees(float(plan.peak_tilt)),
        "peak_thrust_n": float(plan.peak_thrust),
        "thrust_max_n": float(plan.thrust_max),
    }
    out.update({f"{k}_s": float(getattr(plan, k)) for k in times})
    return json_safe(out)  # type: ignore[no-any-return]


def _targets(out: Path | None, name: str, plot: bool, overwrite: bool) -> list[Path]:
    """The files the command will write, refused up front when they exist (no --overwrite)."""
    if out is None:
        return []
    targets = [out / f"{name}.nc", out / f"{name}.csv", out / f"{name}-gap.json"]
    if plot:
        targets += [out / f"{name}-gap.{ext}" for ext in ("png", "svg")]
    earlier = [p for p in targets if p.exists()]
    if earlier and not overwrite:
        raise ConfigError(
            "--out",
            str(out),
            "a folder without results of this name",
            f"{', '.join(p.name for p in earlier)} of an earlier run would be overwritten; add "
            "--overwrite to replace them, or choose another --out",
        )
    return targets


def _load(name_or_path: str) -> tuple[Any, Any]:
    """The planned scenario and its plan; a scenario without ``[plan]`` is refused."""
    from ..scenario import check_scenario, load_planned_scenario

    sc, plan = load_planned_scenario(name_or_path)
    if plan is None:
        raise ConfigError(
            "scenario",
            str(name_or_path),
            "a scenario with a [plan] table (a gap traversal through [[world.walls]])",
            "see the built-in gap-slot and gap-window, or use morphquad run for other scenarios",
        )
    return check_scenario(sc), plan


def run_gap(
    name_or_path: str,
    out: str | Path | None = None,
    plot: bool = False,
    overwrite: bool = False,
    animate: str | Path | None = None,
) -> dict[str, Any]:
    """Plan, simulate and judge a gap scenario; save its results (the ``gap`` command).

    Args:
        name_or_path: a built-in scenario name (``gap-slot``, ``gap-window``) or a TOML file with
            a ``[plan]`` table.
        out: output folder (None: write nothing).
        plot: also write the figure ``NAME-gap.png``/``.svg``.
        overwrite: replace the files of an earlier run in ``out``.
        animate: also write the replay of the run to this file (``.html``, ``.gif`` or
            ``.mp4``; docs/replay.md): the vehicle, the wall and its opening, the planned and
            flown paths.

    Returns:
        ``{"scenario", "plan", "metrics", "status_detail", "files", "result", "plan_object",
        "metrics_object"}``: the JSON-ready plan and metrics dicts, the written paths, the
        :class:`~morphquad.results.SimResult`, the :class:`~morphquad.planning.Plan` and the
        :class:`~morphquad.planning.metrics.GapMetrics`.

    Raises:
        ConfigError: an invalid scenario, a refused plan (a ``PlanningError``), an unusable
            ``out`` or earlier results there without ``overwrite``; all before simulating.
    """
    from ..planning.metrics import gap_metrics
    from ..results import check_output_dir
    from ..runner import output_name
    from ..sim import check_log_memory, simulate

    if plot and out is None:
        raise ConfigError("--plot", True, "an output folder for the figure", "add --out DIR")
    out_dir = check_output_dir(out) if out is not None else None
    if animate is not None:
        from ..replay import check_target

        check_target(animate)
    sc, plan = _load(name_or_path)
    name = output_name(name_or_path, sc)
    targets = _targets(out_dir, name, plot, overwrite)
    check_log_memory(sc, 1, what="run")
    print(f"compiling and running {name}: {sc.duration:g} s, {sc.n_steps} steps ...",
          file=sys.stderr, flush=True)  # fmt: skip
    t0 = time.perf_counter()
    result = simulate(sc)
    wall_s = time.perf_counter() - t0
    metrics = gap_metrics(result, plan)
    report = {
        "scenario": name,
        "plan": plan_dict(plan),
        "metrics": json_safe(metrics.as_dict()),
        "status_detail": result.status_detail,
        "wall_s": wall_s,
    }
    files: list[Path] = []
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        files += [result.save(targets[0]), result.to_csv(targets[1])]
        targets[2].write_text(json.dumps(report, indent=2) + "\n")
        files.append(targets[2])
        if plot:
            from ..plotting_gap import plot_gap

            files += plot_gap(result, plan, sc.world, out_dir, stem=f"{name}-gap")
    if animate is not None:
        files.append(result.animate(animate, scenario=sc, option="--animate").path)
    report["files"] = [str(p) for p in files]
    return {**report, "result": result, "plan_object": plan, "metrics_object": metrics}


def gap_report(report: dict[str, Any]) -> str:
    """The text ``morphquad gap`` prints for a :func:`run_gap` report."""
    lines = [f"plan: {line}" for line in report["plan_object"].summary().splitlines()]
    result = report["result"]
    t_end = float(result.t[-1]) + float(result.meta.get("dt", 0.0)) if len(result.t) else 0.0
    lines.append(
        f"status: {result.status.name} at t = {t_end:.3f} s; {report['wall_s']:.1f} s wall"
    )
    if report["status_detail"]:
        lines.append(f"ended by: {report['status_detail']}")
    lines += report["metrics_object"].summary().splitlines()
    if report["files"]:
        lines.append("wrote " + ", ".join(report["files"]))
    return "\n".join(lines)


def main(args: Any) -> int:
    """Run the ``gap`` command from an ``argparse`` namespace.

    Returns 0 when the vehicle passed, 3 when it did not (its data is still saved).
    """
    from ..runner import EXIT_DIVERGED, EXIT_OK
    from . import enable_compilation_cache

    enable_compilation_cache()
    report = run_gap(
        args.scenario,
        args.out,
        bool(args.plot),
        bool(args.overwrite),
        getattr(args, "animate", None),
    )
    if args.json:
        public = {k: v for k, v in report.items() if not k.endswith("_object") and k != "result"}
        print(json.dumps(public, indent=2))
    else:
        print(gap_report(report))
    return EXIT_OK if report["metrics_object"].passed else EXIT_DIVERGED
