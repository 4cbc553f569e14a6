"""``morphquad reproduce``: every simulation of He et al. 2023, its figures, and a verdict per claim.

:func:`reproduce` runs the paper's scenarios (``paper-morph``, ``paper-internal``,
``paper-external``, ``paper-case1..3``, loaded with :func:`morphquad.scenario.load_scenario`), a
sensor-noise run, the PD baselines, one run per paper-literal option of NOTES.md section 2, the
options that the symmetric paper morph cannot show (:data:`ASYM_IDS`) again on an asymmetric case
(:func:`asym_scenario`: one arm folds, rotors saturate), and writes into the output folder:

- ``fig2-shapes``, ``fig3-arm-angles``, ``fig4-internal``, ``fig5-external``, ``fig6-case1``,
  ``fig7-case2``, ``fig8-case3`` (PNG and SVG), laid out like the paper's figures;
- ``report.md`` and ``report.json``: measured metrics side by side and a verdict per claim.

Every run of one mode is given the same duration, the same ESO monitor and the same pytree layout
(disturbance signals, morph schedule and set points are padded into one canonical form that
evaluates to exactly the same values), so that runs differing only in numbers share one
compilation of :func:`morphquad.sim.simulate`; the results are cut back to each scenario's own
duration before any metric is computed.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["CLAIMS", "Report", "main", "reproduce"]

CLAIMS: dict[str, str] = {
    "gpi_faster_more_accurate": (
        "The GPI observer's response and estimation are faster and more accurate than the ESO's "
        "(Fig. 4, 5)."
    ),
    "internal_delay_le_0.2s": (
        "For internal disturbances the GPI's estimation delay does not exceed 0.2 s (Fig. 4)."
    ),
    "pd_gpi_no_oscillation_3s": (
        "PD+GPI achieves precise position control without oscillation within 3 s, while PD alone "
        "oscillates, in Cases 1-3 (Fig. 6-8)."
    ),
}
"""The paper's claims checked by :func:`reproduce` (id -> statement)."""

T_FROM = 1.0
"""Start of the estimation-metric window (s): skips the start-up transient of the observers."""
SETTLE_AFTER = 3.0
"""The paper's 3 s: oscillation and peak error are measured from 3 s after each set-point change."""
SETTLE_BAND = 0.05
"""Absolute band (m) of the position settling time."""
OSC_LIMIT = 0.005
"""Largest oscillation amplitude (m) after 3 s that still counts as "without oscillation"; PD
"oscillates" when its amplitude exceeds this and 10x the PD+GPI amplitude."""
NOISE_STD = 1.0e-3
"""Angle-measurement noise (rad, standard deviation) of the noise run."""
QUICK_DURATION = 8.5
"""Duration (s) of every run in quick mode (covers the morph at 7-8 s)."""
FLAT_AFTER = 0.1
"""The "flat part" of a square wave starts this long (s) after each edge."""
YAW_KICK_DEG = 1.0
"""Initial yaw error (deg) of the C9 runs, so that an unstable yaw loop shows within the run."""
ASYM_IDS = ("C6", "C5", "C11", "C12", "C8", "C14")
"""The paper-literal options rerun on the asymmetric case (:func:`asym_scenario`)."""
ASYM_YAW_STEP_DEG = 90.0
"""Yaw set-point step (deg) of the asymmetric case at the start of the fold: saturates rotors."""
CHANGE_TOL = 0.01
"""Relative difference from the default below which an asymmetric-case metric counts as unchanged."""


# --------------------------------------------------------------------------------------------
# Scenarios


def _arr(*xs: float) -> list[Any]:
    import jax.numpy as jnp

    return [jnp.asarray(x) for x in xs]


def _fallback_scenario(name: str) -> Any:
    """Equivalent in-code scenario, used only where the built-in file does not exist."""
    from .disturbances import ChannelDisturbance, Sine, Square
    from .morphing import paper_schedule
    from .references import Setpoints
    from .sim import ControllerConfig, InitialConditions, ObserverConfig, Scenario

    mon = (ObserverConfig(kind="eso", extended_states=1, bandwidth=50.0),)
    ctrl = ControllerConfig(monitors=mon)
    hover = Setpoints([0.0], [[0.0, 0.0, -1.0]])
    start = InitialConditions(pos_w=(0.0, 0.0, -1.0))
    base = Scenario(name=name, duration=10.0, initial=start, reference=hover, controller=ctrl)
    morph = paper_schedule()
    sine = Sine(*_arr(8.0, 2.0))
    square = Square(*_arr(2.0, 4.0))
    if name == "paper-morph":
        return base.replace(morph=morph, description="paper morph X -> H, 7-8 s (Fig. 2, 3)")
    if name == "paper-internal":
        return base.replace(
            morph=morph,
            disturbance=ChannelDisturbance(roll=sine, pitch=sine),
            controller=dataclasses.replace(ctrl, b_mode="nominal"),
            description="morph under 8 sin(2t) on roll and pitch, nominal b0 (Fig. 4, C15)",
        )
    if name == "paper-external":
        return base.replace(
            disturbance=ChannelDisturbance(roll=square),
            description="square wave 2 rad/s^2, period 4 s, on roll (Fig. 5)",
        )
    origin = InitialConditions(pos_w=(0.0, 0.0, 0.0))
    if name == "paper-case1":
        return base.replace(
            initial=origin,
            morph=morph,
            disturbance=ChannelDisturbance(roll=square),
            description="square wave on roll, morph 7-8 s (Fig. 6)",
        )
    if name == "paper-case2":
        return base.replace(
            initial=origin,
            reference=Setpoints([0.0], [[1.0, 0.0, -1.5]]),
            morph=morph,
            disturbance=ChannelDisturbance(pitch=sine),
            description="8 sin(2t) on pitch, other operating point, morph 7-8 s (Fig. 7)",
        )
    if name == "paper-case3":
        return base.replace(
            initial=origin,
            reference=Setpoints([0.0, 5.0], [[0.5, -0.5, -1.0], [1.0, 0.5, -1.5]]),
            morph=morph,
            disturbance=ChannelDisturbance(roll=sine, pitch=sine),
            description="8 sin(2t) on roll and pitch, set point changes at 5 s (Fig. 8)",
        )
    raise KeyError(name)


def paper_scenario(name: str) -> tuple[Any, str]:
    """The built-in scenario ``name`` and where it came from (``"file"`` or ``"in-code"``)."""
    from .errors import MorphquadError

    try:
        from .scenario import list_scenarios, load_scenario

        if name in list_scenarios():
            return load_scenario(name), "file"
    except (ImportError, MorphquadError, FileNotFoundError):
        pass
    return _fallback_scenario(name), "in-code"


def asym_scenario(base: Any) -> Any:
    """The asymmetric case of the paper-literal options, built from ``base`` (``paper-case3``).

    Only arm 1 folds, from 45 to 0 deg, linearly between 7 and 8 s (45 deg/s, the default servo's
    limit; arms 2-4 stay at 45 deg), so the CoG leaves the centre and Jxy becomes nonzero
    (NOTES.md section 4). The disturbances (8 sin(2t) on roll and pitch) stay; the set points are
    the origin, (1, 1, -1) m NED at 3 s, and at 7 s, with the fold, a yaw step of
    :data:`ASYM_YAW_STEP_DEG` that drives rotors into their limits.
    """
    from .morphing import LinearRamp
    from .references import Setpoints

    yaw = math.radians(ASYM_YAW_STEP_DEG)
    return base.replace(
        name="asym-fold",
        description=(
            "paper-case3 with only arm 1 folding 45 -> 0 deg between 7 and 8 s (arms 2-4 at "
            "45 deg), 8 sin(2t) on roll and pitch, set points origin, (1, 1, -1) m NED at 3 s, "
            f"and a yaw step of {ASYM_YAW_STEP_DEG:g} deg at 7 s (in code, reproduce.asym_scenario)"
        ),
        morph=LinearRamp.from_deg([45.0] * 4, [0.0, 45.0, 45.0, 45.0], 7.0, 8.0),
        reference=Setpoints(
            [0.0, 3.0, 7.0], [[0.0, 0.0, 0.0], [1.0, 1.0, -1.0], [1.0, 1.0, -1.0]], [0.0, 0.0, yaw]
        ),
    )


def _canon_signal(sig: Any) -> Any:
    """A :class:`Sum` of (Square, Sine) equal to ``sig`` (same values), or ``sig`` unchanged."""
    from .disturbances import Sine, Square, Sum, Zero

    zsq, zsin = Square(*_arr(0.0, 1.0)), Sine(*_arr(0.0, 1.0))
    if type(sig) is Zero:
        return Sum((zsq, zsin))
    if type(sig) is Square:
        return Sum((sig, zsin))
    if type(sig) is Sine:
        return Sum((zsq, sig))
    return sig


def canonical(sc: Any, duration: float) -> Any:
    """``sc`` run for ``duration`` s in the shared layout (see the module docstring).

    The disturbance signals, the morph schedule and the set points are rewritten into forms that
    give exactly the same values; the ESO monitor (m = 1, the controller's w0) is the only monitor.
    """
    from .disturbances import ChannelDisturbance
    from .morphing import Hold, LinearRamp
    from .references import Setpoints
    from .sim import ObserverConfig

    d = sc.disturbance
    dist = ChannelDisturbance(
        roll=_canon_signal(d.roll), pitch=_canon_signal(d.pitch), yaw=_canon_signal(d.yaw)
    )
    morph = sc.morph
    if morph is None or type(morph) is Hold:
        a = morph.angles if morph is not None else np.deg2rad(np.full(4, 45.0))
        morph = LinearRamp(a, a, *_arr(0.0, 1.0))
    ref = sc.reference
    if ref is None:
        ref = Setpoints([0.0], [list(sc.initial.pos_w)])
    if type(ref) is Setpoints and len(ref.times) < 4:
        times = list(np.asarray(ref.times))
        pos = [list(p) for p in np.asarray(ref.positions)]
        yaw = list(np.asarray(ref.yaw))
        while len(times) < 4:
            times.append(max(times[-1], duration) + 1.0e3)
            pos.append(pos[-1])
            yaw.append(yaw[-1])
        ref = Setpoints(times, pos, yaw)
    eso = ObserverConfig(kind="eso", extended_states=1, bandwidth=sc.controller.observer.bandwidth)
    ctrl = dataclasses.replace(sc.controller, monitors=(eso,))
    return sc.replace(
        duration=duration, disturbance=dist, morph=morph, reference=ref, controller=ctrl
    )


def _truncate(result: Any, duration: float) -> Any:
    n = min(len(result.t), int(round(duration / result.meta.get("dt", 1e-3))))
    return dataclasses.replace(
        result, t=result.t[:n], data={k: v[:n] for k, v in result.data.items()}
    )


# --------------------------------------------------------------------------------------------
# Metrics


def _num(x: Any) -> float | None:
    v = float(np.asarray(x))
    return None if not math.isfinite(v) else v


def _window(t: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return (t >= lo) & (t < hi)


def estimation_metrics(result: Any, channels: list[int], t_from: float = T_FROM) -> dict:
    """GPI (controller) and ESO (monitor) estimates vs the true lumped disturbance f_true + d_ext.

    Per channel and observer: RMS error, peak error, lag (s) after ``t_from``.
    """
    from . import metrics as mt

    t = result.t
    true = result["f_true"] + result["d_ext"]
    ests = {"gpi": result["est_f"], "eso": result["mon0_f"]}
    out: dict[str, Any] = {}
    names = ("roll", "pitch", "yaw")
    for ch in channels:
        row: dict[str, Any] = {}
        for obs, est in ests.items():
            rms = mt.estimation_error(t, true[:, ch], est[:, ch], t_from)
            peak = mt.peak_error(t, est[:, ch] - true[:, ch], t_from)
            sel = t >= t_from
            lag = (
                mt.estimation_lag(t[sel], true[sel, ch], est[sel, ch], 0.3, num_lags=301)
                if sel.sum() > 400
                else np.nan
            )
            row[obs] = {"rms_error": _num(rms), "peak_error": _num(peak), "lag_s": _num(lag)}
        row["true_rms"] = _num(mt.rmse(t, true[:, ch], t_from))
        out[names[ch]] = row
    return out


def step_metrics(result: Any, ch: int, t_from: float = 0.5) -> dict:
    """Response of both estimates to the steps of a square-wave disturbance on channel ``ch``.

    For every edge of ``d_ext`` after ``t_from``: the 90 % rise time, the overshoot as a fraction
    of the step (:func:`morphquad.metrics.overshoot`) and, on the flat part from 0.5 s after the
    edge to the next edge, the RMS error. Means over the edges (overshoot also its maximum).
    """
    from . import metrics as mt

    t = result.t
    d = result["d_ext"][:, ch]
    true = result["f_true"][:, ch] + d
    edges = np.nonzero(np.abs(np.diff(d)) > 1e-9)[0] + 1
    jumps = [int(k) for k in edges if t[k] >= t_from]
    ends = [*jumps[1:], len(t)]
    out: dict[str, Any] = {"edges": len(jumps)}
    for obs, key in (("gpi", "est_f"), ("eso", "mon0_f")):
        est = result[key][:, ch]
        rises, overs, flats = [], [], []
        for k, k_end in zip(jumps, ends, strict=True):
            if k_end - k < 20:
                continue
            initial = true[k - 1]
            settle = t[k:k_end] >= t[k] + FLAT_AFTER
            final = (
                float(np.median(true[k:k_end][settle])) if settle.any() else float(true[k_end - 1])
            )
            step = final - initial
            y = est[k:k_end]
            reached = np.nonzero(np.sign(step) * (y - initial) >= 0.9 * abs(step))[0]
            rises.append(t[k + reached[0]] - t[k] if reached.size else np.nan)
            overs.append(float(mt.overshoot(t[k:k_end], y, initial, final)))
            if settle.sum() > 2:
                flats.append(float(mt.rmse(t[k:k_end][settle], (y - true[k:k_end])[settle])))
        out[obs] = {
            "rise_time_s": _num(np.nanmean(rises)) if rises else None,
            "overshoot": _num(np.mean(overs)) if overs else None,
            "overshoot_max": _num(np.max(overs)) if overs else None,
            "flat_rms_error": _num(np.mean(flats)) if flats else None,
        }
    return out


def _segments(result: Any) -> list[tuple[float, float]]:
    """Intervals between set-point changes, each shifted by :data:`SETTLE_AFTER`."""
    t, ref = result.t, result["pos_ref"]
    change = np.nonzero(np.any(np.abs(np.diff(ref, axis=0)) > 1e-9, axis=1))[0] + 1
    starts = [float(t[0]), *(float(t[k]) for k in change)]
    ends = [*starts[1:], float(t[-1]) + 1e-9]
    return [(s + SETTLE_AFTER, e) for s, e in zip(starts, ends, strict=True)]


def position_metrics(result: Any) -> dict:
    """Position error metrics of one run (m, s).

    ``rmse``: RMS of |p - p_ref| over the run; ``peak_after_3s`` and ``oscillation_after_3s`` (max
    over axes of half the peak-to-peak error) over the samples at least 3 s after each set-point
    change; ``settling_time_s``: when |p - p_ref| enters the 5 cm band for good after the last
    set-point change (None: never).
    """
    from . import metrics as mt

    t = result.t
    err = result["pos_w"] - result["pos_ref"]
    norm = np.linalg.norm(err, axis=1)
    out: dict[str, Any] = {"status": result.status.name, "t_end": float(t[-1]) if len(t) else 0.0}
    if len(t) < 2:
        return out | {"rmse": None, "peak_after_3s": None, "oscillation_after_3s": None}
    peak, osc, osc_axes = 0.0, 0.0, np.zeros(3)
    any_window = False
    for lo, hi in _segments(result):
        sel = _window(t, lo, hi)
        if sel.sum() < 2:
            continue
        any_window = True
        peak = max(peak, float(norm[sel].max()))
        amp = np.asarray(mt.oscillation_amplitude(t[sel], err[sel].T))
        osc_axes = np.maximum(osc_axes, amp)
        osc = max(osc, float(amp.max()))
    last_change = _segments(result)[-1][0] - SETTLE_AFTER
    sel = t >= last_change
    settle = mt.settling_time(t[sel], norm[sel], final=0.0, abs_band=SETTLE_BAND)
    settle_v = _num(settle)
    return out | {
        "rmse": _num(mt.rmse(t, norm)),
        "rmse_axes": [_num(v) for v in np.asarray(mt.rmse(t, err.T))],
        "peak_after_3s": peak if any_window else None,
        "oscillation_after_3s": osc if any_window else None,
        "oscillation_axes": [float(v) for v in osc_axes] if any_window else None,
        "settling_time_s": None if settle_v is None else settle_v - last_change,
        "max_tilt_deg": float(np.rad2deg(np.max(np.abs(result["euler"][:, :2])))),
    }


def _attitude_summary(result: Any) -> dict:
    t = result.t
    eul = result["euler"]
    yaw_err = np.rad2deg(np.abs(np.angle(np.exp(1j * (eul[:, 2] - result["yaw_ref"])))))
    return {
        "yaw_peak_error_deg": float(yaw_err.max()) if len(t) else None,
        "max_tilt_deg": float(np.rad2deg(np.max(np.abs(eul[:, :2])))) if len(t) else None,
        "max_rate_rad_s": float(np.max(np.abs(result["omega_b"]))) if len(t) else None,
    }


# --------------------------------------------------------------------------------------------
# Report


@dataclasses.dataclass
class Report:
    """What :func:`reproduce` measured and wrote.

    Attributes:
        out_dir: the output folder.
        quick: whether durations were shortened.
        scenarios: scenario name -> ``"file"`` or ``"in-code"`` (where it was loaded from).
        estimation: Fig. 4/5 metrics (GPI vs ESO) and the noise run.
        position: Fig. 6-8 metrics (PD+GPI vs PD) per case.
        variants: one row per paper-literal option.
        claims: one verdict per claim (:data:`CLAIMS`).
        asym_variants: the options of :data:`ASYM_IDS` rerun on the asymmetric case
            (:func:`asym_scenario`), first row the default, each with its metrics, the differences
            from the default and a one-sentence ``verdict``.
        runs: label, status and wall time of every run.
        figures: written figure files.
        total_seconds: wall time of :func:`reproduce`.
    """

    out_dir: Path
    quick: bool
    scenarios: dict[str, str]
    estimation: dict[str, Any]
    position: dict[str, Any]
    variants: list[dict[str, Any]]
    claims: list[dict[str, Any]]
    runs: list[dict[str, Any]]
    figures: list[Path]
    total_seconds: float = 0.0
    asym_variants: list[dict[str, Any]] = dataclasses.field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (paths as strings relative to ``out_dir``)."""
        d = dataclasses.asdict(self)
        d["out_dir"] = str(self.out_dir)
        d["figures"] = [p.name for p in self.figures]
        return d

    def claim(self, cid: str) -> dict[str, Any]:
        """The verdict entry of claim ``cid``."""
        return next(c for c in self.claims if c["id"] == cid)


class _Progress:
    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.enabled, self.i = total, enabled, 0
        self.bar: Any = None
        if enabled:
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=total, file=sys.stderr, leave=False)
            except ImportError:
                self.bar = None

    def start(self, label: str) -> None:
        self.i += 1
        if self.bar is not None:
            self.bar.set_description(label)

    def done(self, label: str, seconds: float, status: str) -> None:
        if not self.enabled:
            return
        tail = "" if status == "SUCCESS" else f" ({status})"
        line = f"[{self.i}/{self.total}] {label} ... {seconds:.1f} s{tail}"
        if self.bar is not None:
            self.bar.write(line, file=sys.stderr)
            self.bar.update(1)
        else:
            print(line, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _fmt(v: Any, unit: str = "", digits: int = 3) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, str):
        return v
    return f"{v:.{digits}g}{(' ' + unit) if unit else ''}"


# --------------------------------------------------------------------------------------------
# The variants (NOTES.md section 2)


def _variants() -> list[tuple[str, str, Callable[[Any], Any], str]]:
    """(id, what changed, scenario transform, key metric) for each paper-literal option."""
    from .plant import PlantOptions

    def ctrl(**kw: Any) -> Callable[[Any], Any]:
        return lambda sc: sc.replace(controller=dataclasses.replace(sc.controller, **kw))

    def obs(**kw: Any) -> Callable[[Any], Any]:
        return lambda sc: sc.replace(
            controller=dataclasses.replace(
                sc.controller, observer=dataclasses.replace(sc.controller.observer, **kw)
            )
        )

    def af(**kw: Any) -> Callable[[Any], Any]:
        def f(sc: Any) -> Any:
            from .airframe import load_airframe

            a = sc.airframe if sc.airframe is not None else load_airframe("default")
            return sc.replace(airframe=a.with_options(**kw))

        return f

    def plant(**kw: Any) -> Callable[[Any], Any]:
        return lambda sc: sc.replace(plant=dataclasses.replace(sc.plant, **kw))

    _ = PlantOptions
    return [
        (
            "C1",
            "printed GPI gains 6w0, 15w0^2, 13w0^3, 15w0, 6w0, w0 (allow_unstable)",
            obs(gains="paper", allow_unstable=True),
            "status",
        ),
        ("C9", "b = 1/Jyy on every channel (b_mode='paper')", ctrl(b_mode="paper"), "yaw"),
        (
            "Euler",
            "forward-Euler observer discretisation instead of ZOH",
            obs(discretization="euler"),
            "estimation",
        ),
        (
            "C13",
            "small-angle attitude mapping of the position loop",
            ctrl(mapping="small_angle"),
            "position",
        ),
        (
            "C6",
            "diagonal-only inertia (inertia_model='diagonal')",
            af(inertia_model="diagonal"),
            "position",
        ),
        (
            "C5",
            "arm inertia rotated by Rz(theta_i) (arm_rotation='paper')",
            af(arm_rotation="paper"),
            "position",
        ),
        (
            "C11",
            "Eq. 12 allocation rows (allocation_rows='paper')",
            ctrl(allocation_rows="paper"),
            "position",
        ),
        (
            "C12",
            "unbounded inverse Omega = M^-1 F (allocation='unbounded')",
            ctrl(allocation="unbounded"),
            "position",
        ),
        (
            "C8",
            "no J' omega term in the plant (PlantOptions(inertia_rate=False))",
            plant(inertia_rate=False),
            "estimation",
        ),
        (
            "C14",
            "e' from the observer x2_hat (rate_source='observer')",
            ctrl(rate_source="observer"),
            "position",
        ),
    ]


def _c1_design() -> dict[str, Any]:
    """Try to build the printed-gain GPI (refused) and report its unstable roots."""
    from .errors import ObserverDesignError
    from .observers import paper_gains
    from .sim import ObserverConfig

    out: dict[str, Any] = {}
    try:
        ObserverConfig(gains="paper").build(1e-3)
        out["refused"] = False
    except ObserverDesignError as exc:
        out["refused"] = True
        out["error"] = str(exc)
    roots = np.roots(np.r_[1.0, paper_gains(50.0)])
    worst = roots[np.argmax(roots.real)]
    out["unstable_roots"] = [f"{r.real:.4g}{r.imag:+.4g}j" for r in roots if r.real > 0]
    out["max_real_part"] = float(worst.real)
    return out


# --------------------------------------------------------------------------------------------
# Verdicts


def _claims(est: dict, pos: dict, steps: dict, noise: dict) -> list[dict[str, Any]]:
    claims = []
    # (1) GPI faster and more accurate than ESO
    rows = []
    for fig in ("internal", "external"):
        for ch, m in est[fig].items():
            rows.append((fig, ch, m["gpi"], m["eso"]))
    acc = all(
        g["rms_error"] is not None
        and e["rms_error"] is not None
        and g["rms_error"] < e["rms_error"]
        for _, _, g, e in rows
    )
    fast = all(
        g["lag_s"] is not None and e["lag_s"] is not None and g["lag_s"] <= e["lag_s"]
        for _, _, g, e in rows
    )
    sg, se = steps.get("gpi", {}), steps.get("eso", {})
    rise_fast = (
        sg.get("rise_time_s") is not None
        and se.get("rise_time_s") is not None
        and sg["rise_time_s"] < se["rise_time_s"]
    )
    measured = "; ".join(
        f"Fig. {'4' if fig == 'internal' else '5'} {ch}: RMS error GPI {_fmt(g['rms_error'])} vs "
        f"ESO {_fmt(e['rms_error'])} rad/s^2, lag {_fmt(g['lag_s'], 's')} vs {_fmt(e['lag_s'], 's')}"
        for fig, ch, g, e in rows
    )
    measured += (
        f"; step rise time GPI {_fmt(sg.get('rise_time_s'), 's')} vs ESO "
        f"{_fmt(se.get('rise_time_s'), 's')}"
    )
    conditions = []
    if sg.get("overshoot") is not None:
        conditions.append(
            f"on a disturbance step the GPI estimate overshoots by {100 * sg['overshoot']:.0f} % of "
            f"the step (ESO {100 * (se.get('overshoot') or 0):.0f} %)"
        )
    if sg.get("flat_rms_error") is not None and se.get("flat_rms_error") is not None:
        better = "ESO" if se["flat_rms_error"] < sg["flat_rms_error"] else "GPI"
        conditions.append(
            f"on the flat parts of the square wave the {better} is more accurate (RMS error GPI "
            f"{_fmt(sg['flat_rms_error'])} vs ESO {_fmt(se['flat_rms_error'])} rad/s^2)"
        )
    if noise.get("noise_gain_ratio") is not None:
        conditions.append(
            f"with {NOISE_STD:g} rad angle noise the GPI estimate's noise is "
            f"{noise['noise_gain_ratio']:.1f}x the ESO's (RMS {_fmt(noise['gpi_noise_rms'])} vs "
            f"{_fmt(noise['eso_noise_rms'])} rad/s^2)"
        )
    holds = acc and fast and rise_fast
    verdict = ("holds with conditions" if conditions else "holds") if holds else "fails"
    claims.append(
        {
            "id": "gpi_faster_more_accurate",
            "claim": CLAIMS["gpi_faster_more_accurate"],
            "verdict": verdict,
            "measured": measured,
            "conditions": conditions,
            "checks": {"more_accurate": acc, "smaller_lag": fast, "faster_step_rise": rise_fast},
        }
    )
    # (2) internal estimation delay <= 0.2 s
    lags = {ch: m["gpi"]["lag_s"] for ch, m in est["internal"].items()}
    ok = all(v is not None and v <= 0.2 for v in lags.values())
    claims.append(
        {
            "id": "internal_delay_le_0.2s",
            "claim": CLAIMS["internal_delay_le_0.2s"],
            "verdict": "holds" if ok else "fails",
            "measured": "; ".join(
                f"{ch}: GPI lag {_fmt(v, 's')} (ESO {_fmt(est['internal'][ch]['eso']['lag_s'], 's')})"
                for ch, v in lags.items()
            ),
            "conditions": [],
            "checks": {
                "max_gpi_lag_s": max((v for v in lags.values() if v is not None), default=None)
            },
        }
    )
    # (3) PD+GPI without oscillation after 3 s, PD oscillates, all cases
    per_case, conds = {}, []
    for case, m in pos.items():
        g, p = m["pd_gpi"], m["pd"]
        g_osc, p_osc = g.get("oscillation_after_3s"), p.get("oscillation_after_3s")
        g_ok = g["status"] == "SUCCESS" and g_osc is not None and g_osc < OSC_LIMIT
        ratio_ok = p["status"] != "SUCCESS" or (
            p_osc is not None and g_osc is not None and p_osc > 10 * g_osc and p_osc >= OSC_LIMIT
        )
        per_case[case] = {"pd_gpi_steady": g_ok, "pd_oscillates": ratio_ok}
        if ratio_ok and not g_ok and g_osc is not None:
            conds.append(
                f"{case}: PD+GPI still moves by {_fmt(g_osc, 'm')} (half peak-to-peak, peak error "
                f"{_fmt(g.get('peak_after_3s'), 'm')}) 3 s after a set-point step of "
                f"{_fmt(m.get('largest_step_m'), 'm')}, above the {OSC_LIMIT} m limit: the tail of "
                "the outer PD position loop (gains 4 and 4 leave (1 + 2t) e^(-2t) = 1.7 % of a step "
                f"at 3 s), not a disturbance oscillation; PD's is {_fmt(p_osc, 'm')}, "
                f"{p_osc / g_osc:.0f}x larger"
            )
    all_ratio = all(v["pd_oscillates"] for v in per_case.values())
    all_steady = all(v["pd_gpi_steady"] for v in per_case.values())
    verdict = (
        "holds" if all_ratio and all_steady else ("holds with conditions" if all_ratio else "fails")
    )
    claims.append(
        {
            "id": "pd_gpi_no_oscillation_3s",
            "claim": CLAIMS["pd_gpi_no_oscillation_3s"],
            "verdict": verdict,
            "measured": "; ".join(
                f"{case}: oscillation amplitude after 3 s PD+GPI "
                f"{_fmt(m['pd_gpi'].get('oscillation_after_3s'), 'm')} vs PD "
                f"{_fmt(m['pd'].get('oscillation_after_3s'), 'm')}"
                for case, m in pos.items()
            ),
            "conditions": [
                f"'without oscillation' read as a half peak-to-peak error below {OSC_LIMIT} m from "
                "3 s after each set-point change; 'PD oscillates' as one above that and more than "
                "10x PD+GPI's",
                *conds,
            ],
            "checks": per_case,
        }
    )
    return claims


# --------------------------------------------------------------------------------------------
# Main


def reproduce(out_dir: str | Path, progress: bool = True, quick: bool = False) -> Report:
    """Run every simulation of the paper, write the figures and the report into ``out_dir``.

    Args:
        out_dir: output folder (created).
        progress: print a line per run (a tqdm bar when tqdm is installed).
        quick: every run lasts :data:`QUICK_DURATION` s instead of its scenario's duration
            (same scenarios and variants; for tests).

    Returns:
        The :class:`Report` (also written as ``report.json`` and ``report.md``).
    """
    from . import plotting
    from .airframe import load_airframe
    from .sim import SensorNoise, simulate

    t_start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = [
        "paper-morph", "paper-internal", "paper-external",
        "paper-case1", "paper-case2", "paper-case3",
    ]  # fmt: skip
    loaded = {n: paper_scenario(n) for n in names}
    scen = {n: s for n, (s, _) in loaded.items()}
    source = {n: src for n, (_, src) in loaded.items()}
    common = QUICK_DURATION if quick else max(s.duration for s in scen.values())
    own = {n: min(s.duration, common) for n, s in scen.items()}

    def pd(sc: Any) -> Any:
        return sc.replace(controller=dataclasses.replace(sc.controller, attitude="pd"))

    variant_base = "paper-case3"
    jobs: list[tuple[str, Any, float]] = []
    for n in names:
        jobs.append((f"{n} GPI", scen[n], own[n]))
    noisy = scen["paper-external"].replace(noise=SensorNoise(angle=NOISE_STD))
    jobs.append(("paper-external GPI + angle noise", noisy, own["paper-external"]))
    for n in ("paper-case1", "paper-case2", "paper-case3"):
        jobs.append((f"{n} PD", pd(scen[n]), own[n]))
    variants = _variants()
    kicked = _kick_yaw(scen[variant_base])
    jobs.append(
        (f"{variant_base} GPI, {YAW_KICK_DEG:g} deg initial yaw", kicked, own[variant_base])
    )
    for vid, _, fn, _ in variants:
        base = kicked if vid == "C9" else scen[variant_base]
        jobs.append((f"{variant_base} {vid}", fn(base), own[variant_base]))

    asym = asym_scenario(scen[variant_base])
    vfn = {vid: fn for vid, _, fn, _ in variants}
    jobs.append(("asym-fold GPI", asym, own[variant_base]))
    for vid in ASYM_IDS:
        jobs.append((f"asym-fold {vid}", vfn[vid](asym), own[variant_base]))

    prog = _Progress(len(jobs), progress)
    results: dict[str, Any] = {}
    runs: list[dict[str, Any]] = []
    try:
        for label, sc, dur in jobs:
            prog.start(label)
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                # the C1 variant builds the printed, unstable observer on purpose
                warnings.filterwarnings("ignore", message=".*unstable observer.*")
                res = simulate(canonical(sc, common))
            res = _truncate(res, dur)
            dt_run = time.perf_counter() - t0
            results[label] = res
            runs.append(
                {
                    "label": label,
                    "status": res.status.name,
                    "t_end_s": float(res.t[-1]) if len(res.t) else 0.0,
                    "seconds": round(dt_run, 2),
                }
            )
            prog.done(label, dt_run, res.status.name)
    finally:
        prog.close()

    # ---- estimation (Fig. 4, 5) ----
    internal = results["paper-internal GPI"]
    external = results["paper-external GPI"]
    est = {
        "internal": estimation_metrics(internal, [0, 1]),
        "external": estimation_metrics(external, _active_channels(external)),
    }
    sq_ch = _active_channels(external)[0]
    steps = step_metrics(external, sq_ch)
    nres = results["paper-external GPI + angle noise"]
    nn = min(len(nres.t), len(external.t))
    sel = nres.t[:nn] >= T_FROM
    g_noise = float(
        np.sqrt(np.mean((nres["est_f"][:nn, sq_ch] - external["est_f"][:nn, sq_ch])[sel] ** 2))
    )
    e_noise = float(
        np.sqrt(np.mean((nres["mon0_f"][:nn, sq_ch] - external["mon0_f"][:nn, sq_ch])[sel] ** 2))
    )
    noise = {
        "angle_noise_std_rad": NOISE_STD,
        "channel": ("roll", "pitch", "yaw")[sq_ch],
        "gpi_noise_rms": g_noise,
        "eso_noise_rms": e_noise,
        "noise_gain_ratio": g_noise / e_noise if e_noise > 0 else None,
        "noisy_run": estimation_metrics(nres, [sq_ch])[("roll", "pitch", "yaw")[sq_ch]],
    }
    estimation = {**est, "steps": steps, "noise": noise}

    # ---- position (Fig. 6-8) ----
    position = {}
    for n_ in ("paper-case1", "paper-case2", "paper-case3"):
        g_res = results[f"{n_} GPI"]
        ref = g_res["pos_ref"]
        jumps = np.linalg.norm(np.diff(np.vstack([g_res["pos_w"][:1], ref]), axis=0), axis=1)
        position[n_] = {
            "pd_gpi": position_metrics(g_res),
            "pd": position_metrics(results[f"{n_} PD"]),
            "largest_step_m": float(jumps.max()),
        }

    # ---- variants ----
    base_res = results[f"{variant_base} GPI"]
    base_row = _variant_metrics(base_res, _active_channels(base_res))
    vrows = [
        {
            "id": "default",
            "change": f"none: the library defaults ({variant_base})",
            **base_row,
            "key": _key_metric("position", base_row),
        }
    ]
    c1 = _c1_design()
    for vid, what, _, key in variants:
        res = results[f"{variant_base} {vid}"]
        row = _variant_metrics(res, _active_channels(base_res))
        entry = {"id": vid, "change": what, **row, "key": _key_metric(key, row)}
        if vid == "C1":
            entry["design"] = c1
            entry["key"] = (
                f"refused by default ({'ObserverDesignError' if c1['refused'] else 'NOT refused'}); "
                f"unstable root Re = {c1['max_real_part']:.3g} 1/s "
                f"({', '.join(c1['unstable_roots'])}), doubling time "
                f"{math.log(2) / c1['max_real_part']:.0f} s; with allow_unstable the run ends "
                f"{row['status']} at t = {row['t_end']:.3g} s, GPI estimation RMS error "
                f"{_fmt(row['gpi_estimation_rms_error'], 'rad/s^2')} (default "
                f"{_fmt(base_row['gpi_estimation_rms_error'], 'rad/s^2')})"
            )
        vrows.append(entry)
        if vid == "C9":
            kres = results[f"{variant_base} GPI, {YAW_KICK_DEG:g} deg initial yaw"]
            krow = _variant_metrics(kres, _active_channels(base_res))
            entry["change"] += f", {YAW_KICK_DEG:g} deg initial yaw error"
            entry["yaw_growth_rate_1_s"] = _yaw_growth(res)
            entry["default_yaw_growth_rate_1_s"] = _yaw_growth(kres)
            entry["key"] += (
                f"; yaw error growth rate {_fmt(entry['yaw_growth_rate_1_s'], '1/s')} (default "
                f"with the same initial yaw: peak {_fmt(krow['yaw_peak_error_deg'], 'deg')}, rate "
                f"{_fmt(_yaw_growth(kres), '1/s')})"
            )
            vrows.insert(
                1,
                {
                    "id": "default (yaw kick)",
                    "change": f"none, {YAW_KICK_DEG:g} deg initial yaw error (reference for C9)",
                    **krow,
                    "key": _key_metric("yaw", krow),
                },
            )

    change_of = {vid: w for vid, w, _, _ in variants}
    asym_base = _asym_metrics(results["asym-fold GPI"])
    asym_rows: list[dict[str, Any]] = [
        {"id": "default", "change": "none: the library defaults", **asym_base}
    ]
    for vid in ASYM_IDS:
        row = _asym_metrics(results[f"asym-fold {vid}"])
        asym_rows.append(
            {"id": vid, "change": change_of[vid], **row, **_asym_compare(vid, row, asym_base)}
        )
    asym_rows[0]["verdict"] = "reference"
    scen["asym-fold"] = asym
    source["asym-fold"] = "in-code"

    claims = _claims(est, position, steps, noise)

    # ---- figures ----
    figs: list[Path] = []
    af = scen["paper-morph"].airframe or load_airframe("default")
    figs += plotting.plot_shapes(
        af, {"before (X)": [45.0] * 4, "after (H)": [0.0, 90.0, 0.0, 90.0]}, out, "fig2-shapes"
    )
    figs += plotting.plot_arm_angles(results["paper-morph GPI"], out, "fig3-arm-angles")
    r = internal
    figs += plotting.plot_estimation(
        r.t, r["f_true"], r["est_f"] - r["d_ext"], r["mon0_f"] - r["d_ext"], [0, 1], out,
        "fig4-internal",
        "Fig. 4: internal dynamic change f_true (estimates minus the known external d)",
        true_label="actual f_true", zoom=_zoom(r),
    )  # fmt: skip
    r = external
    figs += plotting.plot_estimation(
        r.t, r["f_true"] + r["d_ext"], r["est_f"], r["mon0_f"], [0, 1], out, "fig5-external",
        "Fig. 5: external disturbance estimation (actual = d_ext + f_true)",
        true_label="actual d_ext + f_true", zoom=_step_zoom(r, sq_ch),
    )  # fmt: skip
    for fig_no, n_ in ((6, "paper-case1"), (7, "paper-case2"), (8, "paper-case3")):
        g, p = results[f"{n_} GPI"], results[f"{n_} PD"]
        figs += plotting.plot_position(
            g.t, g["pos_w"], p.t, p["pos_w"], g["pos_ref"], out, f"fig{fig_no}-case{fig_no - 5}",
            f"Fig. {fig_no}: position control (Case {fig_no - 5}, {n_})",
            pd_status=None if p.ok else p.status.name,
        )  # fmt: skip

    report = Report(
        out_dir=out,
        quick=quick,
        scenarios=source,
        estimation=estimation,
        position=position,
        variants=vrows,
        asym_variants=asym_rows,
        claims=claims,
        runs=runs,
        figures=figs,
    )
    report.total_seconds = round(time.perf_counter() - t_start, 1)
    (out / "report.json").write_text(json.dumps(report.to_dict(), indent=2) + "\n")
    (out / "report.md").write_text(
        render_markdown(report, {n: s.description for n, s in scen.items()})
    )
    return report


def _kick_yaw(sc: Any) -> Any:
    e = sc.initial.euler
    init = dataclasses.replace(sc.initial, euler=(e[0], e[1], e[2] + math.radians(YAW_KICK_DEG)))
    return sc.replace(initial=init)


def _yaw_growth(res: Any) -> float | None:
    """Exponential growth rate (1/s) of the yaw-error envelope between [0.5, 1.5) s and [t1-1, t1)
    with t1 = min(7 s, end of run): the X shape holds until the morph at 7 s."""
    t = res.t
    if len(t) < 2 or t[-1] < 3.0:
        return None
    y = np.abs(np.angle(np.exp(1j * (res["euler"][:, 2] - res["yaw_ref"]))))
    t1 = min(7.0, float(t[-1]))
    a = y[_window(t, 0.5, 1.5)].max()
    b = y[_window(t, t1 - 1.0, t1)].max()
    if a <= 0 or b <= 0:
        return None
    return float(np.log(b / a) / (t1 - 1.0))


def _active_channels(result: Any) -> list[int]:
    d = result["d_ext"]
    ch = [i for i in range(3) if np.ptp(d[:, i]) > 1e-9] if len(d) else []
    return ch or [0]


def _zoom(result: Any) -> tuple[float, float] | None:
    arm = result["arm_angle"]
    moving = np.nonzero(np.any(np.abs(np.diff(arm, axis=0)) > 1e-9, axis=1))[0]
    if moving.size == 0:
        return None
    t = result.t
    return float(t[moving[0]]) - 0.5, float(t[moving[-1]]) + 0.5


def _step_zoom(result: Any, ch: int) -> tuple[float, float] | None:
    d, t = result["d_ext"][:, ch], result.t
    edges = np.nonzero(np.abs(np.diff(d)) > 1e-9)[0] + 1
    jumps = [int(k) for k in edges if t[k] >= 1.0]
    if not jumps:
        return None
    return float(t[jumps[0]]) - 0.1, float(t[jumps[0]]) + 0.4


def _variant_metrics(res: Any, channels: list[int]) -> dict[str, Any]:
    p = position_metrics(res)
    a = _attitude_summary(res)
    e = estimation_metrics(res, channels) if len(res.t) > 2000 else {}
    est_rms = max(
        (m["gpi"]["rms_error"] for m in e.values() if m["gpi"]["rms_error"] is not None),
        default=None,
    )
    return {
        "status": res.status.name,
        "t_end": p["t_end"],
        "position_rmse_m": p.get("rmse"),
        "oscillation_after_3s_m": p.get("oscillation_after_3s"),
        "gpi_estimation_rms_error": est_rms,
        **a,
    }


_ASYM_METRICS: tuple[tuple[str, str, str], ...] = (
    ("cog_max_m", "peak CoG offset", "m"),
    ("jxy_max_kgm2", "peak |Jxy|", "kg m^2"),
    ("position_rmse_m", "position RMSE", "m"),
    ("position_peak_after_3s_m", "peak position error after 3 s", "m"),
    ("attitude_peak_error_deg", "peak roll/pitch error", "deg"),
    ("saturated_s", "time in saturation", "s"),
)


def _asym_metrics(res: Any) -> dict[str, Any]:
    """Metrics of one asymmetric-case run: CoG offset and |Jxy| (logged ``cog``, ``inertia``),
    position RMSE and peak error after 3 s, roll/pitch peak error against the attitude set point,
    time with any rotor at a limit (logged ``saturated``), status."""
    p = position_metrics(res)
    t = res.t
    if len(t) < 2:
        return {"status": res.status.name, "t_end": p["t_end"]} | {
            k: None for k, _, _ in _ASYM_METRICS
        }
    dt = float(np.median(np.diff(t)))
    att = np.rad2deg(np.abs(res["euler"][:, :2] - res["attitude_sp"][:, :2]))
    return {
        "status": res.status.name,
        "t_end": p["t_end"],
        "cog_max_m": float(np.linalg.norm(res["cog"], axis=1).max()),
        "jxy_max_kgm2": float(np.abs(res["inertia"][:, 0, 1]).max()),
        "position_rmse_m": p.get("rmse"),
        "position_peak_after_3s_m": p.get("peak_after_3s"),
        "attitude_peak_error_deg": float(att.max()),
        "saturated_s": float(np.any(res["saturated"], axis=1).sum() * dt),
    }


def _asym_compare(vid: str, row: dict[str, Any], base: dict[str, Any]) -> dict[str, Any]:
    """Relative differences of ``row`` from the default ``base`` and a one-sentence verdict.

    ``model_changed``: the CoG offset or |Jxy| differs by more than :data:`CHANGE_TOL`;
    ``outcome_changed``: the status, position, attitude or saturation metrics do.
    """
    diffs: dict[str, float | None] = {}
    model: list[str] = []
    outcome: list[str] = []
    for k, name, unit in _ASYM_METRICS:
        v, b = row.get(k), base.get(k)
        if v is None or b is None:
            diffs[k] = None
            continue
        d = (v - b) / abs(b) if abs(b) > 1e-12 else (0.0 if abs(v) <= 1e-12 else math.inf)
        diffs[k] = d if math.isfinite(d) else None
        if abs(d) > CHANGE_TOL:
            rel = f"{100 * d:+.0f} %" if math.isfinite(d) else "from 0"
            text = f"{name} {_fmt(v, unit)} vs {_fmt(b, unit)} ({rel})"
            (model if k in ("cog_max_m", "jxy_max_kgm2") else outcome).append(text)
    early = row["status"] != base["status"]
    if early:
        outcome.insert(
            0,
            f"the run ends {row['status']} at t = {row['t_end']:.3g} s (default {base['status']})",
        )
        model = []  # cut short: its CoG and Jxy only cover part of the fold
    tol = f"{100 * CHANGE_TOL:g} %"
    if outcome:
        verdict = f"{vid} changes the result on the asymmetric case: " + "; ".join(outcome)
        verdict += f"; model: {'; '.join(model)}." if model else "."
    elif model:
        verdict = (
            f"{vid} changes the model ({'; '.join(model)}) but not the closed-loop result: "
            f"position, attitude and saturation time within {tol} of the default."
        )
    else:
        verdict = (
            f"{vid} does not change the result on the asymmetric case: every metric within "
            f"{tol} of the default."
        )
    return {
        "relative_change": diffs,
        "model_changed": bool(model),
        "outcome_changed": bool(outcome),
        "changed": bool(model or outcome),
        "verdict": verdict,
    }


def _key_metric(kind: str, row: dict[str, Any]) -> str:
    status = "" if row["status"] == "SUCCESS" else f"{row['status']} at t = {row['t_end']:.3g} s; "
    if kind == "yaw":
        return status + f"yaw peak error {_fmt(row['yaw_peak_error_deg'], 'deg')}"
    if kind == "estimation":
        return (
            status + f"GPI estimation RMS error {_fmt(row['gpi_estimation_rms_error'], 'rad/s^2')}"
        )
    if kind == "status":
        return status or "completed"
    return status + (
        f"position RMSE {_fmt(row['position_rmse_m'], 'm')}, oscillation after 3 s "
        f"{_fmt(row['oscillation_after_3s_m'], 'm')}"
    )


def render_markdown(report: Report, descriptions: dict[str, str] | None = None) -> str:
    """The ``report.md`` text of a :class:`Report`."""
    L: list[str] = []
    a = L.append
    a("# Reproduction of He et al. 2023 (GPI-observer ADRC for a morphing quadrotor)\n")
    a(
        f"Generated by `morphquad reproduce`{' (quick mode: shortened runs)' if report.quick else ''}"
        f" in {report.total_seconds:.0f} s, {len(report.runs)} runs. Figures: "
        + ", ".join(f"`{p.name}`" for p in report.figures if p.suffix == ".png")
        + ".\n"
    )
    a("## Verdicts\n")
    a("| Claim | Verdict | Measured |")
    a("|---|---|---|")
    for c in report.claims:
        a(f"| {c['claim']} | **{c['verdict']}** | {c['measured']} |")
    a("")
    for c in report.claims:
        if c["conditions"]:
            a(f"Conditions on *{c['id']}*:\n")
            for cond in c["conditions"]:
                a(f"- {cond}")
            a("")
    a("## Disturbance estimation: GPI (m = 4, w0 = 50) vs ESO (m = 1, w0 = 50)\n")
    a(
        f"Metrics from t = {T_FROM} s against the true lumped disturbance f_true + d_ext "
        "(rad/s^2); lag = the shift minimising the RMS difference (metrics.estimation_lag).\n"
    )
    a(
        "| Figure | Channel | RMS error GPI | RMS error ESO | Peak error GPI | Peak error ESO | Lag GPI | Lag ESO |"
    )
    a("|---|---|---|---|---|---|---|---|")
    for fig in ("internal", "external"):
        for ch, m in report.estimation[fig].items():
            g, e = m["gpi"], m["eso"]
            a(
                f"| Fig. {'4' if fig == 'internal' else '5'} ({fig}) | {ch} | {_fmt(g['rms_error'])} | "
                f"{_fmt(e['rms_error'])} | {_fmt(g['peak_error'])} | {_fmt(e['peak_error'])} | "
                f"{_fmt(g['lag_s'], 's')} | {_fmt(e['lag_s'], 's')} |"
            )
    s = report.estimation["steps"]
    a("")
    a(f"Square-wave steps of the external disturbance ({s['edges']} edges):\n")
    a(
        "| Observer | 90 % rise time | Overshoot (mean / max, of the step) | RMS error on the flat parts |"
    )
    a("|---|---|---|---|")
    for obs in ("gpi", "eso"):
        m = s[obs]
        ov = m["overshoot"]
        ovm = m["overshoot_max"]
        a(
            f"| {obs.upper()} | {_fmt(m['rise_time_s'], 's')} | "
            f"{'n/a' if ov is None else f'{100 * ov:.0f} %'} / {'n/a' if ovm is None else f'{100 * ovm:.0f} %'} | "
            f"{_fmt(m['flat_rms_error'], 'rad/s^2')} |"
        )
    nz = report.estimation["noise"]
    a("")
    a(
        f"Noise run (paper-external with {nz['angle_noise_std_rad']:g} rad angle noise, {nz['channel']}): "
        f"RMS deviation of the estimate caused by the noise GPI {_fmt(nz['gpi_noise_rms'], 'rad/s^2')}, "
        f"ESO {_fmt(nz['eso_noise_rms'], 'rad/s^2')}, ratio {_fmt(nz['noise_gain_ratio'])}; RMS "
        f"estimation error in that run GPI {_fmt(nz['noisy_run']['gpi']['rms_error'])} vs ESO "
        f"{_fmt(nz['noisy_run']['eso']['rms_error'])} rad/s^2.\n"
    )
    a("## Position control: PD+GPI vs PD (Fig. 6-8)\n")
    a(
        f"Error |p - p_ref| (m). Peak and oscillation amplitude (half peak-to-peak, largest axis) "
        f"from {SETTLE_AFTER:g} s after each set-point change; settling into a {SETTLE_BAND} m band.\n"
    )
    a(
        "| Case | Controller | Status | RMSE | Peak after 3 s | Oscillation after 3 s | Settling time |"
    )
    a("|---|---|---|---|---|---|---|")
    for case, m in report.position.items():
        for key, lab in (("pd_gpi", "PD+GPI"), ("pd", "PD")):
            r = m[key]
            a(
                f"| {case} | {lab} | {r['status']} | {_fmt(r.get('rmse'), 'm')} | "
                f"{_fmt(r.get('peak_after_3s'), 'm')} | {_fmt(r.get('oscillation_after_3s'), 'm')} | "
                f"{_fmt(r.get('settling_time_s'), 's') if r.get('settling_time_s') is not None else 'never'} |"
            )
    a("")
    a("## Paper-literal options (NOTES.md section 2)\n")
    a(
        "Each row changes one thing in the Case 3 scenario (both sine disturbances, set-point "
        "changes, the morph) and reports the key metric.\n"
    )
    a("| Option | What changed | Status | Key metric | Yaw peak error | Max tilt |")
    a("|---|---|---|---|---|---|")
    for v in report.variants:
        a(
            f"| {v['id']} | {v['change']} | {v['status']} | {v['key']} | "
            f"{_fmt(v['yaw_peak_error_deg'], 'deg')} | {_fmt(v['max_tilt_deg'], 'deg')} |"
        )
    a("")
    if report.asym_variants:
        a("## Paper-literal options on an asymmetric case\n")
        a(
            "On the paper's mirror-symmetric morph the CoG stays at the centre, Jxy = 0, no motor "
            "crosses an axis and no rotor saturates, so C5, C6, C8, C11, C12 and C14 hardly show "
            "above. Here the same options run on `asym-fold`: only arm 1 folds 45 -> 0 deg between "
            "7 and 8 s (45 deg/s, the servo limit), 8 sin(2t) on roll and pitch, a step to "
            f"(1, 1, -1) m at 3 s and a {ASYM_YAW_STEP_DEG:g} deg yaw step at 7 s. Roll/pitch "
            "error against the attitude set point; saturation = any rotor at a speed limit.\n"
        )
        a(
            "| Option | What changed | Status | Peak CoG offset | Peak abs(Jxy) | Position RMSE | "
            "Peak position error after 3 s | Peak roll/pitch error | Time in saturation |"
        )
        a("|---|---|---|---|---|---|---|---|---|")
        for v in report.asym_variants:
            st = v["status"] if v["status"] == "SUCCESS" else f"{v['status']} at {v['t_end']:.3g} s"
            a(
                f"| {v['id']} | {v['change']} | {st} | {_fmt(v['cog_max_m'], 'm')} | "
                f"{_fmt(v['jxy_max_kgm2'], 'kg m^2')} | {_fmt(v['position_rmse_m'], 'm')} | "
                f"{_fmt(v['position_peak_after_3s_m'], 'm')} | "
                f"{_fmt(v['attitude_peak_error_deg'], 'deg')} | {_fmt(v['saturated_s'], 's')} |"
            )
        a("")
        for v in report.asym_variants[1:]:
            a(f"- {v['verdict']}")
        a("")
    a("## Scenarios and runs\n")
    for n, src in report.scenarios.items():
        desc = (descriptions or {}).get(n, "")
        a(f"- `{n}` ({'built-in file' if src == 'file' else 'built in code'}): {desc}")
    a("")
    a("| Run | Status | Simulated (s) | Wall time (s) |")
    a("|---|---|---|---|")
    for r in report.runs:
        a(f"| {r['label']} | {r['status']} | {r['t_end_s']:.3g} | {r['seconds']:.1f} |")
    a("")
    return "\n".join(L)


def main(args: Any) -> int:
    """``morphquad reproduce``: ``args.out`` (folder), ``args.no_progress``, optional ``args.quick``."""
    rep = reproduce(
        args.out,
        progress=not getattr(args, "no_progress", False),
        quick=getattr(args, "quick", False),
    )
    print(f"wrote {len(rep.figures)} figure files, report.md and report.json to {rep.out_dir}")
    for c in rep.claims:
        print(f"- {c['id']}: {c['verdict']} ({c['measured']})")
    print(f"total {rep.total_seconds:.0f} s")
    return 0
