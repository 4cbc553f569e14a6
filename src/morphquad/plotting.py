"""Figures of simulation results (matplotlib, Agg backend; PNG and SVG).

matplotlib is imported inside the functions only, so ``import morphquad`` never needs it.

- :func:`plot_run`: the generic figure of one run (position vs reference, attitude, arm angles,
  rotor speeds), used by ``morphquad run --plot``.
- The paper figures (Fig. 2-8 of He et al. 2023) used by :mod:`morphquad.reproduce`:
  :func:`plot_shapes`, :func:`plot_arm_angles`, :func:`plot_estimation`, :func:`plot_position`.
- :func:`plot_study`: the figures of a Monte-Carlo study (metric histograms, worst runs), written
  by :func:`morphquad.montecarlo.write_report`.

Line styles follow the paper: true value black solid, GPI (or PD+GPI) red solid, ESO (or PD)
blue dashed, desired position black dashed.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "STYLE",
    "plot_arm_angles",
    "plot_estimation",
    "plot_position",
    "plot_run",
    "plot_shapes",
    "plot_study",
    "save_figure",
]

STYLE: dict[str, dict[str, Any]] = {
    "true": {"color": "black", "linestyle": "-", "linewidth": 1.6},
    "desired": {"color": "black", "linestyle": "--", "linewidth": 1.3},
    "gpi": {"color": "red", "linestyle": "-", "linewidth": 1.2},
    "eso": {"color": "blue", "linestyle": "--", "linewidth": 1.2},
}
"""Paper line styles: ``true``, ``desired``, ``gpi`` (also PD+GPI), ``eso`` (also PD)."""

_RPY = ("roll", "pitch", "yaw")
_XYZ = ("x", "y", "z")


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, out_dir: str | Path, stem: str) -> list[Path]:
    """Write ``fig`` as ``out_dir/stem.png`` and ``.svg``, close it, return both paths."""
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{stem}.png", out / f"{stem}.svg"]
    fig.savefig(paths[0], dpi=130, bbox_inches="tight")
    fig.savefig(paths[1], bbox_inches="tight")
    plt.close(fig)
    return paths


def _min_span(ax: Any, span: float) -> None:
    """Widen the y range to at least ``span`` so that round-off does not look like motion."""
    lo, hi = ax.get_ylim()
    if hi - lo < span:
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - 0.5 * span, mid + 0.5 * span)


def _status_note(ax: Any, result: Any) -> None:
    if not getattr(result, "ok", True):
        ax.text(
            0.5,
            0.5,
            f"run ended: {result.status.name}",
            transform=ax.transAxes,
            ha="center",
            color="darkred",
        )


def plot_run(result: Any, out_dir: str | Path, stem: str | None = None) -> list[Path]:
    """Generic figure of one run: position vs reference, attitude, arm angles, rotor speeds.

    Args:
        result: a :class:`~morphquad.results.SimResult`.
        out_dir: output folder (created if needed).
        stem: file name without extension (default ``"<scenario>-run"``).

    Returns:
        The written paths (PNG and SVG).
    """
    plt = _plt()
    t = np.asarray(result.t)
    fig, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    # position
    ax = axes[0]
    pos = np.asarray(result["pos_w"])
    ref = np.asarray(result["pos_ref"]) if "pos_ref" in result.data else None
    colors = ("tab:red", "tab:green", "tab:blue")
    for i, lab in enumerate(_XYZ):
        ax.plot(t, pos[:, i], color=colors[i], label=lab)
        if ref is not None:
            ax.plot(t, ref[:, i], color=colors[i], linestyle="--", linewidth=0.9)
    ax.set_ylabel("position (m), NED")
    _min_span(ax, 0.02)  # round-off of a perfect hold must not look like motion
    ax.set_title(f"{result.scenario}: position (solid) vs reference (dashed)")
    ax.legend(loc="best", ncol=3)
    _status_note(ax, result)
    # attitude
    ax = axes[1]
    eul = np.rad2deg(np.asarray(result["euler"]))
    for i, lab in enumerate(_RPY):
        ax.plot(t, eul[:, i], color=colors[i], label=lab)
    if "attitude_sp" in result.data:
        sp = np.rad2deg(np.asarray(result["attitude_sp"]))
        for i in range(3):
            ax.plot(t, sp[:, i], color=colors[i], linestyle="--", linewidth=0.9)
    ax.set_ylabel("attitude (deg)")
    _min_span(ax, 0.2)
    ax.set_title("ZYX Euler angles (solid) and set points (dashed)")
    ax.legend(loc="best", ncol=3)
    # arms
    ax = axes[2]
    arms = np.rad2deg(np.asarray(result["arm_angle"]))
    for i in range(arms.shape[1]):
        ax.plot(t, arms[:, i], label=f"arm {i + 1}")
    ax.set_ylabel("arm angle (deg)")
    ax.legend(loc="best", ncol=4)
    # rotors
    ax = axes[3]
    rs = np.asarray(result["rotor_speed"])
    for i in range(rs.shape[1]):
        ax.plot(t, rs[:, i], label=f"rotor {i + 1}")
    ax.set_ylabel("rotor speed (rad/s)")
    _min_span(ax, 20.0)
    ax.ticklabel_format(axis="y", useOffset=False)
    ax.set_xlabel("time (s)")
    ax.legend(loc="best", ncol=4)
    for a in axes:
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, out_dir, stem or f"{result.scenario}-run")


# --------------------------------------------------------------------------------------------
# Paper figures


def plot_shapes(
    airframe: Any,
    shapes: dict[str, Sequence[float]],
    out_dir: str | Path,
    stem: str = "fig2-shapes",
) -> list[Path]:
    """Top view of the vehicle in several shapes (Fig. 2): body, hinges, arms, rotor discs.

    Args:
        airframe: the :class:`~morphquad.airframe.Airframe`.
        shapes: label -> four arm angles (deg).
        out_dir: output folder.
        stem: file name without suffix (``.png`` and ``.svg`` are written).
    """
    import jax.numpy as jnp

    from .airframe import mass_properties, rotor_positions

    plt = _plt()
    fig, axes = plt.subplots(1, len(shapes), figsize=(4.2 * len(shapes), 4.4))
    axes = np.atleast_1d(axes)
    hinge = np.asarray(airframe.hinge_b) if hasattr(airframe, "hinge_b") else None
    for ax, (label, deg) in zip(axes, shapes.items(), strict=True):
        theta = jnp.deg2rad(jnp.asarray(deg, dtype=float))
        r = np.asarray(rotor_positions(airframe, theta))
        cog = np.asarray(mass_properties(airframe, theta).cog)
        # top view of FRD: x forward drawn up, y right drawn right
        for i in range(4):
            if hinge is not None and hinge.shape == (4, 3):
                hx, hy = hinge[i, 0], hinge[i, 1]
                ax.plot([hy, r[i, 1]], [hx, r[i, 0]], color="0.3", linewidth=3)
                ax.plot(hy, hx, "o", color="0.2", markersize=4)
            else:
                ax.plot([0, r[i, 1]], [0, r[i, 0]], color="0.3", linewidth=3)
            disc = plt.Circle((r[i, 1], r[i, 0]), 0.05, fill=False, color="tab:blue")
            ax.add_patch(disc)
            ax.text(r[i, 1], r[i, 0], str(i + 1), ha="center", va="center", fontsize=11)
        if hinge is not None and hinge.shape == (4, 3):
            hx = np.append(hinge[:, 0], hinge[0, 0])
            hy = np.append(hinge[:, 1], hinge[0, 1])
            ax.fill(hy, hx, color="0.85", edgecolor="0.3")
        ax.plot(cog[1], cog[0], "k+", markersize=10, label="CoG")
        ax.annotate("", xy=(0, 0.1), xytext=(0, 0), arrowprops={"arrowstyle": "->"})
        ax.text(0.005, 0.1, "x (forward)", fontsize=8)
        ax.set_title(f"{label}: arms {', '.join(f'{a:g}' for a in deg)} deg")
        ax.set_xlabel("body y (m)")
        ax.set_ylabel("body x (m)")
        ax.set_aspect("equal")
        lim = 0.25
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.grid(True, alpha=0.3)
    fig.suptitle("Fig. 2: morphing quadrotor, top view (FRD body frame)")
    fig.tight_layout()
    return save_figure(fig, out_dir, stem)


def plot_arm_angles(result: Any, out_dir: str | Path, stem: str = "fig3-arm-angles") -> list[Path]:
    """Fig. 3: the four arm angles over time (deg)."""
    plt = _plt()
    t = np.asarray(result.t)
    arms = np.rad2deg(np.asarray(result["arm_angle"]))
    fig, axes = plt.subplots(2, 2, figsize=(9, 5.5), sharex=True)
    for i, ax in enumerate(axes.ravel()):
        ax.plot(t, arms[:, i], **STYLE["true"], label=f"theta_{i + 1}")
        ax.set_title(f"arm {i + 1}")
        ax.set_ylabel("arm angle (deg)")
        ax.set_ylim(-5, 95)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle("Fig. 3: rotation of the morphing quadrotor arms")
    fig.tight_layout()
    return save_figure(fig, out_dir, stem)


def plot_estimation(
    t: np.ndarray,
    true: np.ndarray,
    gpi: np.ndarray,
    eso: np.ndarray,
    channels: Sequence[int],
    out_dir: str | Path,
    stem: str,
    title: str,
    true_label: str = "actual",
    zoom: tuple[float, float] | None = None,
) -> list[Path]:
    """Fig. 4/5 layout: per channel, true (black), GPI estimate (red), ESO estimate (blue dashed).

    Args:
        t: times (s), ``(T,)``.
        true: the true lumped disturbance (rad/s^2), ``(T, 3)`` (roll, pitch, yaw).
        gpi: the GPI observer's estimate (rad/s^2), ``(T, 3)``.
        eso: the ESO's estimate (rad/s^2), ``(T, 3)``.
        channels: which of roll, pitch, yaw (0, 1, 2) to show, one row each.
        out_dir: output folder.
        stem: file name without suffix (``.png`` and ``.svg`` are written).
        title: the figure title.
        true_label: the legend label of ``true``.
        zoom: optional time window (s) shown in a second column.
    """
    plt = _plt()
    ncol = 2 if zoom is not None else 1
    fig, axes = plt.subplots(
        len(channels), ncol, figsize=(7 * ncol, 3.0 * len(channels)), squeeze=False
    )
    for row, ch in enumerate(channels):
        for col in range(ncol):
            ax = axes[row, col]
            sel: Any = slice(None)
            if col == 1 and zoom is not None:
                sel = (t >= zoom[0]) & (t <= zoom[1])
            ax.plot(t[sel], true[sel, ch], **STYLE["true"], label=true_label)
            ax.plot(t[sel], gpi[sel, ch], **STYLE["gpi"], label="GPI observer")
            ax.plot(t[sel], eso[sel, ch], **STYLE["eso"], label="ESO")
            name = _RPY[ch]
            sym = {"roll": "phi", "pitch": "theta", "yaw": "psi"}[name]
            ax.set_ylabel(f"{name} ({sym}) channel\n(rad/s^2)")
            ax.set_title(f"{name} channel" + (" (zoom)" if col == 1 else ""))
            ax.grid(True, alpha=0.3)
            _min_span(ax, 0.2)
            if row == len(channels) - 1:
                ax.set_xlabel("time (s)")
            if row == 0 and col == 0:
                ax.legend(loc="best")
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, out_dir, stem)


def plot_position(
    t_gpi: np.ndarray,
    pos_gpi: np.ndarray,
    t_pd: np.ndarray,
    pos_pd: np.ndarray,
    pos_ref: np.ndarray,
    out_dir: str | Path,
    stem: str,
    title: str,
    pd_status: str | None = None,
) -> list[Path]:
    """Fig. 6-8 layout: x, y, z vs time; desired black dashed, PD+GPI red, PD blue dashed.

    Args:
        t_gpi: times (s) of the PD+GPI run, ``(T,)``.
        pos_gpi: its NED positions (m), ``(T, 3)``.
        t_pd: times (s) of the PD run, ``(T_pd,)`` (shorter if it diverged).
        pos_pd: its NED positions (m), ``(T_pd, 3)``.
        pos_ref: desired position (m), ``(T, 3)`` on ``t_gpi``.
        out_dir: output folder.
        stem: file name without suffix (``.png`` and ``.svg`` are written).
        title: the figure title.
        pd_status: shown on the figure when the PD run did not complete.
    """
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for i, ax in enumerate(axes):
        ax.plot(t_gpi, pos_ref[:, i], **STYLE["desired"], label="desired")
        ax.plot(t_gpi, pos_gpi[:, i], **STYLE["gpi"], label="PD+GPI observer")
        ax.plot(t_pd, pos_pd[:, i], **STYLE["eso"], label="PD")
        ax.set_ylabel(f"{_XYZ[i]} (m)" + (", NED (down)" if i == 2 else ""))
        ax.grid(True, alpha=0.3)
        _min_span(ax, 0.02)
        if i == 0:
            ax.legend(loc="best", ncol=3)
    if pd_status:
        axes[0].text(0.02, 0.9, f"PD run: {pd_status}", transform=axes[0].transAxes)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, out_dir, stem)


STUDY_UNITS = {
    "pos_rmse": "m",
    "pos_peak": "m",
    "att_rmse": "rad",
    "est_rms": "rad/s^2",
    "sat_time": "s",
}
"""Units of the Monte-Carlo summary metrics (:data:`morphquad.montecarlo.METRICS`)."""


def plot_study(result: Any, out_dir: str | Path) -> list[Path]:
    """The figures of a Monte-Carlo study: ``hist_metrics.png`` and ``worst_runs.png``.

    Args:
        result: a :class:`~morphquad.montecarlo.BatchResult` (summary metrics per run).
        out_dir: output folder.

    Returns:
        The two paths: a histogram per metric over the successful runs, and the ten worst
        runs by position RMSE (runs that did not succeed first, in red).
    """
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = list(result.metrics)
    ok = np.asarray(result.ok)
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 2.8), squeeze=False)
    for ax, m in zip(axes[0], names, strict=True):
        v = np.asarray(result.metrics[m])
        v = v[ok & np.isfinite(v)]
        ax.hist(v, bins=min(40, max(5, v.size // 5 + 1)))
        ax.set_xlabel(f"{m} ({STUDY_UNITS.get(m, '-')})")
    axes[0][0].set_ylabel("runs")
    fig.suptitle(f"{result.scenario.name}: {result.n_runs} runs, {np.sum(~ok)} failed")
    fig.tight_layout()
    paths = [out / "hist_metrics.png", out / "worst_runs.png"]
    fig.savefig(paths[0], dpi=110)
    plt.close(fig)
    # worst runs by position RMSE (failed runs first)
    score = np.where(ok, np.nan_to_num(np.asarray(result.metrics["pos_rmse"]), nan=np.inf), np.inf)
    worst = np.argsort(-score, kind="stable")[: min(10, result.n_runs)]
    fig, ax = plt.subplots(figsize=(6, 3))
    vals = np.where(np.isfinite(score[worst]), score[worst], 0.0)
    colors = ["tab:red" if not ok[i] else "tab:blue" for i in worst]
    ax.bar([str(int(i)) for i in worst], vals, color=colors)
    ax.set_xlabel("run (red: did not succeed)")
    ax.set_ylabel("pos_rmse (m)")
    ax.set_title("worst runs (rerun one with simulate(scenario_for_run(...)))", fontsize=9)
    fig.tight_layout()
    fig.savefig(paths[1], dpi=110)
    plt.close(fig)
    return paths
