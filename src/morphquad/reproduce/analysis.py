"""Metrics of single runs of ``morphquad reproduce`` (estimation, disturbance steps, position,
attitude, the asymmetric case) and the number formatting shared by the verdicts and the report."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

T_FROM = 1.0
"""Start of the estimation-metric window (s): skips the start-up transient of the observers."""
SETTLE_AFTER = 3.0
"""The paper's 3 s: oscillation and peak error are measured from 3 s after each set-point change."""
SETTLE_BAND = 0.05
"""Absolute band (m) of the position settling time."""
OSC_LIMIT = 0.005
"""Largest oscillation amplitude (m) after 3 s that still counts as "without oscillation"; PD
"oscillates" when its amplitude exceeds this and 10x the PD+GPI amplitude."""
FLAT_AFTER = 0.1
"""The "flat part" of a square wave starts this long (s) after each edge."""


def _num(x: Any) -> float | None:
    v = float(np.asarray(x))
    return None if not math.isfinite(v) else v


def _window(t: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return (t >= lo) & (t < hi)


def _fmt(v: Any, unit: str = "", digits: int = 3) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, str):
        return v
    return f"{v:.{digits}g}{(' ' + unit) if unit else ''}"


def estimation_metrics(result: Any, channels: list[int], t_from: float = T_FROM) -> dict:
    """GPI (controller) and ESO (monitor) estimates vs the true lumped disturbance f_true + d_ext.

    Per channel and observer: RMS error, peak error, lag (s) after ``t_from``.
    """
    from .. import metrics as mt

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
    from .. import metrics as mt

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
    from .. import metrics as mt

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
