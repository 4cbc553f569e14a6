"""The ``list``, ``check`` and ``run`` commands (``morphquad.cli`` dispatches here).

Each command is also a function: :func:`list_text`, :func:`check_text`, :func:`run_scenario`,
:func:`metrics_table`. :func:`main` maps an ``argparse`` namespace to them and returns the exit code:
0 success, 3 a run that diverged or produced NaN (its data is still saved); errors in the scenario
raise :class:`~morphquad.errors.MorphquadError`, which the CLI turns into exit code 2.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError, ExitStatus

EXIT_OK = 0
EXIT_DIVERGED = 3

RPY = ("roll", "pitch", "yaw")
XYZ = ("x", "y", "z")


# --------------------------------------------------------------------------------------------
# list / check


def _description(text: str, source: str) -> str:
    import tomllib

    try:
        return str(tomllib.loads(text).get("description", ""))
    except tomllib.TOMLDecodeError:
        return f"(unreadable: {source})"


def list_text() -> str:
    """Built-in airframes and scenarios with their descriptions, as printed by ``morphquad list``."""
    from importlib import resources

    from .airframe import list_airframes
    from .scenario import list_scenarios

    lines = ["airframes:"]
    root = resources.files("morphquad")
    for name in list_airframes():
        desc = _description((root / "presets" / f"{name}.toml").read_text(), name)
        lines.append(f"  {name:<16} {desc}")
    lines.append("scenarios:")
    for name in list_scenarios():
        desc = _description((root / "scenarios" / f"{name}.toml").read_text(), name)
        lines.append(f"  {name:<16} {desc}")
    return "\n".join(lines)


def check_text(name_or_path: str | Path) -> str:
    """Validate a scenario (no simulation) and return the one-line summary ``ok: ...``.

    Raises:
        ConfigError: the scenario is invalid (the message names the field).
    """
    from .scenario import check_scenario, scenario_summary

    return "ok: " + scenario_summary(check_scenario(name_or_path))


# --------------------------------------------------------------------------------------------
# metrics


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def compute_metrics(result: Any) -> dict[str, dict[str, float]]:
    """Summary metrics of a run, with :mod:`morphquad.metrics` (units in the row names).

    Rows (each a dict of column -> value):

    - ``position RMSE (m)``, ``position peak error (m)``: ``pos_w - pos_ref`` per axis x, y, z;
    - ``attitude RMSE (deg)``: ZYX Euler angles minus the attitude set points of the position
      loop (yaw wrapped to [-pi, pi)), per channel;
    - ``<observer> est. RMS error (rad/s^2)``: ``f_hat - (f_true + d_ext)`` per channel, for the
      controller's observer (ADRC only) and each monitor;
    - ``time in saturation (s)``: any rotor at a speed limit (column ``any``) and per rotor.

    Returns NaN entries when fewer than two samples exist (a run that failed at once).
    """
    from . import metrics as mt

    t = np.asarray(result.t)
    d = result.data
    out: dict[str, dict[str, float]] = {}

    def row(values: Any, labels: tuple[str, ...], scale: float = 1.0) -> dict[str, float]:
        v = np.asarray(values, dtype=float) * scale
        return {lab: float(x) for lab, x in zip(labels, v, strict=True)}

    if len(t) < 2:
        nan3 = [np.nan] * 3
        out["position RMSE (m)"] = row(nan3, XYZ)
        out["position peak error (m)"] = row(nan3, XYZ)
        return out
    e_pos = (np.asarray(d["pos_w"]) - np.asarray(d["pos_ref"])).T
    out["position RMSE (m)"] = row(mt.rmse(t, e_pos), XYZ)
    out["position peak error (m)"] = row(mt.peak_error(t, e_pos), XYZ)
    e_att = _wrap(np.asarray(d["euler"]) - np.asarray(d["attitude_sp"])).T
    out["attitude RMSE (deg)"] = row(mt.rmse(t, e_att), RPY, float(np.degrees(1.0)))
    f_total = (np.asarray(d["f_true"]) + np.asarray(d["d_ext"])).T
    meta = getattr(result, "meta", {}) or {}
    if meta.get("attitude_controller", "adrc") == "adrc":
        obs = meta.get("observer", {})
        label = str(obs.get("kind", "observer")).upper() if isinstance(obs, dict) else "observer"
        if label == "GPI" and isinstance(obs, dict):
            label = f"GPI{obs.get('extended_states', '')}"
        out[f"controller {label} est. RMS error (rad/s^2)"] = row(
            mt.estimation_error(t, f_total, np.asarray(d["est_f"]).T), RPY
        )
    monitors = list(meta.get("monitors", []))
    i = 0
    while f"mon{i}_f" in d:
        label = str(monitors[i]).upper() if i < len(monitors) else f"monitor {i}"
        out[f"monitor {i} {label} est. RMS error (rad/s^2)"] = row(
            mt.estimation_error(t, f_total, np.asarray(d[f"mon{i}_f"]).T), RPY
        )
        i += 1
    sat = np.asarray(d["saturated"]).astype(bool)
    per_rotor = np.asarray(mt.time_in_saturation(t, sat.T))
    any_sat = float(mt.time_in_saturation(t, sat.any(axis=1)))
    out["time in saturation (s)"] = {"any": any_sat} | row(per_rotor, ("1", "2", "3", "4"))
    return out


def metrics_table(metrics: dict[str, dict[str, float]]) -> str:
    """Format :func:`compute_metrics` output as an aligned text table."""
    width = max(len(k) for k in metrics) + 2
    lines = []
    for name, cols in metrics.items():
        cells = "  ".join(f"{c}={v:.4g}" for c, v in cols.items())
        lines.append(f"{name:<{width}}{cells}")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# run


def run_scenario(
    name_or_path: str | Path, out: str | Path | None = None, plot: bool = False
) -> tuple[Any, list[Path], str]:
    """Check, simulate and save a scenario.

    Args:
        name_or_path: built-in scenario name or TOML file.
        out: output folder for ``<name>.nc``, ``<name>.csv`` and figures (None: save nothing).
        plot: also write figures.

    Returns:
        ``(result, written_paths, report_text)``.
    """
    from .scenario import check_scenario
    from .sim import simulate

    sc = check_scenario(name_or_path)
    print(f"compiling and running {sc.name}: {sc.duration:g} s, {sc.n_steps} steps ...", flush=True)
    t0 = time.perf_counter()
    result = simulate(sc)
    elapsed = time.perf_counter() - t0
    status = result.status
    t_end = float(result.t[-1]) + sc.dt if len(result.t) else 0.0
    lines = [f"status: {status.name} ({status.value}) at t = {t_end:.3f} s; {elapsed:.1f} s wall"]
    lines.append(metrics_table(compute_metrics(result)))
    written: list[Path] = []
    if out is not None:
        out_dir = Path(out)
        out_dir.mkdir(parents=True, exist_ok=True)
        written.append(result.save(out_dir / f"{sc.name}.nc"))
        written.append(result.to_csv(out_dir / f"{sc.name}.csv"))
        if plot:
            from .plotting import plot_run

            written += [Path(p) for p in plot_run(result, out_dir)]
        lines.append("wrote " + ", ".join(str(p) for p in written))
    elif plot:
        raise ConfigError("--plot", True, "an output folder for the figures", "add --out DIR")
    return result, written, "\n".join(lines)


def main(args: Any) -> int:
    """Run the ``list``, ``check`` or ``run`` command from an ``argparse`` namespace."""
    if args.command == "list":
        print(list_text())
        return EXIT_OK
    if args.command == "check":
        print(check_text(args.scenario))
        return EXIT_OK
    if args.command == "run":
        out = args.out if args.out is not None else "morphquad-out"
        result, _, report = run_scenario(args.scenario, out, bool(args.plot))
        print(report)
        return EXIT_OK if result.status is ExitStatus.SUCCESS else EXIT_DIVERGED
    raise ConfigError("command", args.command, "one of list, check, run")
