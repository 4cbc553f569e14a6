"""The ``list``, ``check`` and ``run`` commands as library functions.

:func:`list_text`, :func:`check_text`, :func:`run_scenario`, :func:`compute_metrics` and
:func:`metrics_table`; :mod:`morphquad.cli.run` maps an ``argparse`` namespace to them and
returns the exit code: :data:`EXIT_OK` success, :data:`EXIT_DIVERGED` a run that diverged or
produced NaN (its data is still saved); errors in the scenario raise
:class:`~morphquad.errors.MorphquadError`, which the CLI turns into exit code 2.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError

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


def _scenario_file(name_or_path: str | Path) -> Path | None:
    """The scenario file a name or path refers to (None for a built-in scenario)."""
    path = Path(name_or_path)
    return path if path.is_file() else None


def _airframe_file(name_or_path: str | Path) -> str | None:
    """The airframe file a scenario file points to (``airframe = "x.toml"``), resolved."""
    import tomllib

    path = _scenario_file(name_or_path)
    if path is None:
        return None
    try:
        value = tomllib.loads(path.read_text()).get("airframe")
    except (OSError, tomllib.TOMLDecodeError):
        return None
    if isinstance(value, str) and (value.endswith(".toml") or "/" in value or "\\" in value):
        af = Path(value)
        return str((af if af.is_absolute() else path.parent / af).resolve())
    return None


def output_name(name_or_path: str | Path, scenario: Any) -> str:
    """The base name of a run's result files.

    The scenario file's name (``my_hover.toml`` -> ``my_hover``), else the built-in scenario's
    name. A copied and edited file keeps the ``name`` of its original, so the file name is what
    keeps two runs apart.
    """
    path = _scenario_file(name_or_path)
    return path.stem if path is not None else str(scenario.name)


def morph_warnings(scenario: Any) -> list[str]:
    """What a scenario's morph will actually do, where that is not what it asks for.

    Warns when the morph starts or ends after the run, commands angles outside the airframe's
    arm limits (the servo stops at the limit), or asks for a rate above the servo's
    ``servo_rate_max`` (the arms lag; the message gives when they reach the end shape).
    """
    import jax
    import jax.numpy as jnp

    from .airframe import load_airframe

    morph = scenario.morph
    if morph is None:
        return []
    af = scenario.airframe if scenario.airframe is not None else load_airframe("default")
    out: list[str] = []
    dur = float(scenario.duration)
    t0 = getattr(morph, "t0", None)
    t1 = getattr(morph, "t1", None)
    t_end = float(t1) if t1 is not None else (float(t0) if t0 is not None else 0.0)
    n = int(min(max(scenario.n_steps, 1), 20000))
    ts = np.linspace(0.0, max(dur, t_end), n + 1)
    cmd = np.degrees(np.asarray(jax.vmap(morph)(jnp.asarray(ts, dtype=float)), float))
    in_run = ts <= dur + 1e-12
    fmt = lambda a: "[" + ", ".join(f"{x:.1f}" for x in a) + "]"  # noqa: E731
    if t0 is not None and float(t0) >= dur:
        out.append(
            f"morph starts at t0 = {float(t0):g} s, at or after the end of the run "
            f"(duration {dur:g} s): the arms hold {fmt(cmd[0])} deg for the whole run"
        )
    elif t_end > dur:
        at_end = cmd[in_run][-1]
        out.append(
            f"morph ends at t1 = {t_end:g} s, after the end of the run (duration {dur:g} s): "
            f"the run stops with the arms commanded to {fmt(at_end)} deg, not the end shape "
            f"{fmt(cmd[-1])} deg"
        )
    lo = np.broadcast_to(np.degrees(np.asarray(af.arm_min, float)), (4,))
    hi = np.broadcast_to(np.degrees(np.asarray(af.arm_max, float)), (4,))
    c_run = cmd[in_run]
    if np.any(c_run < lo - 1e-9) or np.any(c_run > hi + 1e-9):
        out.append(
            f"morph commands angles from {c_run.min():.1f} to {c_run.max():.1f} deg, outside "
            f"the airframe's arm limits [{lo.min():g}, {hi.max():g}] deg: the arms stop at the "
            "limits"
        )
    # the servo as sim.run_model drives it (rate limit, lag, arm limits) on a grid of <= 20000
    # samples: for a pure rate limit the time it reaches a shape does not depend on the grid
    vmax = float(np.degrees(np.asarray(af.servo_rate_max, float)).max())
    tau = float(np.asarray(af.servo_time_constant, float).max())
    h = float(ts[1] - ts[0]) if len(ts) > 1 else float(scenario.dt)
    # only what the run commands counts: a morph after the end never reaches the servo
    asked = float(np.max(np.abs(np.diff(c_run, axis=0))) / h) if len(c_run) > 1 else 0.0
    if asked > vmax * (1 + 1e-6) and vmax > 0:
        clipped = np.clip(cmd, lo, hi)
        theta = clipped[0].copy()
        follow = np.empty_like(clipped)
        gain = 1.0 - np.exp(-h / tau) if tau > 0 else 1.0
        for k in range(len(ts)):
            follow[k] = theta
            step = np.clip((clipped[min(k + 1, len(ts) - 1)] - theta) * gain, -vmax * h, vmax * h)
            theta = theta + step
        goal = clipped[in_run][-1]
        t_cmd = ts[in_run][np.argmax(np.all(np.abs(clipped[in_run] - goal) < 1e-6, axis=1))]
        close = np.all(np.abs(follow - goal) < 0.5, axis=1) & in_run
        when = (
            f"reach the commanded {fmt(goal)} deg at about t = {ts[np.argmax(close)]:.2f} s "
            f"instead of {t_cmd:.2f} s"
            if close.any()
            else f"are still at {fmt(follow[in_run][-1])} deg when the run ends at {dur:g} s "
            f"(commanded {fmt(goal)} deg)"
        )
        lag = f" and a lag of {tau:g} s" if tau > 0 else ""
        out.append(
            f"morph asks for up to {asked:.1f} deg/s, faster than the servo follows "
            f"(servo_rate_max = {vmax:.1f} deg/s{lag}): the arms lag the command and {when}"
        )
    return out


def check_text(name_or_path: str | Path) -> str:
    """Validate a scenario (no simulation) and return the one-line summary ``ok: ...``.

    The summary names the file used (and the airframe file it points to), and is preceded by
    one ``warning: ...`` line per :func:`morph_warnings` entry.

    Raises:
        ConfigError: the scenario is invalid (the message names the field).
    """
    from .scenario import check_scenario, scenario_summary

    sc = check_scenario(name_or_path)
    text = "ok: " + scenario_summary(sc)
    path = _scenario_file(name_or_path)
    if path is not None:
        text += f"; file {path.resolve()}"
    af_file = _airframe_file(name_or_path)
    if af_file is not None:
        text += f"; airframe file {af_file}"
    return "\n".join([*(f"warning: {w}" for w in morph_warnings(sc)), text])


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
    name_or_path: str | Path,
    out: str | Path | None = None,
    plot: bool = False,
    overwrite: bool = False,
) -> tuple[Any, list[Path], str]:
    """Check, simulate and save a scenario.

    Args:
        name_or_path: built-in scenario name or TOML file.
        out: output folder for ``NAME.nc``, ``NAME.csv`` and figures ``NAME-run.*`` (None:
            save nothing), ``NAME`` from :func:`output_name` (the file's name for a file).
        plot: also write figures.
        overwrite: replace result files of an earlier run; without it they are refused
            before simulating.

    Returns:
        ``(result, written_paths, report_text)``.

    Raises:
        ConfigError: an invalid scenario, an unusable ``out``, earlier results in ``out``
            without ``overwrite``, or logs that would not fit in memory; all before simulating.
    """
    from .results import check_output_dir
    from .scenario import check_scenario
    from .sim import check_log_memory, simulate

    if plot and out is None:
        raise ConfigError("--plot", True, "an output folder for the figures", "add --out DIR")
    if out is not None:
        check_output_dir(out)
    sc = check_scenario(name_or_path)
    name = output_name(name_or_path, sc)
    targets: list[Path] = []
    if out is not None:
        out_dir = Path(out)
        targets = [out_dir / f"{name}.nc", out_dir / f"{name}.csv"]
        if plot:
            targets += [out_dir / f"{name}-run.{ext}" for ext in ("png", "svg")]
        earlier = [p for p in targets if p.exists()]
        if earlier and not overwrite:
            raise ConfigError(
                "--out",
                str(out_dir),
                "a folder without results of this name",
                f"{', '.join(p.name for p in earlier)} of an earlier run would be overwritten; "
                "add --overwrite to replace them, or choose another --out",
            )
    check_log_memory(sc, 1, what="run")
    for w in morph_warnings(sc):
        print(f"warning: {w}", file=sys.stderr)
    print(f"compiling and running {name}: {sc.duration:g} s, {sc.n_steps} steps ...", flush=True)
    t0 = time.perf_counter()
    result = simulate(sc)
    elapsed = time.perf_counter() - t0
    status = result.status
    t_end = float(result.t[-1]) + sc.dt if len(result.t) else 0.0
    lines = [f"status: {status.name} ({status.value}) at t = {t_end:.3f} s; {elapsed:.1f} s wall"]
    if getattr(result, "status_detail", ""):
        lines.append(f"ended by: {result.status_detail}")
    lines.append(metrics_table(compute_metrics(result)))
    written: list[Path] = []
    if out is not None:
        out_dir = Path(out)
        out_dir.mkdir(parents=True, exist_ok=True)
        written.append(result.save(targets[0]))
        written.append(result.to_csv(targets[1]))
        if plot:
            from .plotting import plot_run

            written += [Path(p) for p in plot_run(result, out_dir, stem=f"{name}-run")]
        lines.append("wrote " + ", ".join(str(p) for p in written))
    return result, written, "\n".join(lines)
