"""Metrics of single runs of ``morphquad reproduce``, and its number formatting.

The metrics: estimation, disturbance steps, position, attitude, the asymmetric case. The number
formatting is shared by the verdicts and the report.
"""

from __future__ import annotations

import math
from typing import Any, cast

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
LAG_MAX = 0.3
"""Largest lag (s) tried by the estimation-lag fits."""
LAG_NUM = 301
"""Number of lags tried between 0 and :data:`LAG_MAX`: a 1 ms grid."""
OSC_RATIO = 10.0
"""PD "oscillates" when its amplitude after 3 s exceeds this multiple of PD+GPI's."""
THIN_MARGIN = 0.25
"""A criterion passed by less than this fraction (PD's ratio below 1.25 x :data:`OSC_RATIO`) is
reported as a thin margin."""
GROWTH_FROM = 1.0
"""Start (s) of the yaw-growth fit: by then the decaying modes excited by the initial yaw error
(slowest about -9 1/s in the linear sampled loop, C9 and default alike) are below 1e-3 of it."""
GROWTH_FLOOR = 1.0e-6
"""Yaw-error envelope (rad) below which the growth fit ignores samples (the numerical floor of a
decaying run is about 1e-8 rad; the initial error 1 deg = 1.7e-2 rad)."""
GROWTH_ENVELOPE = 0.1
"""Length (s) of the running-maximum window that turns |yaw error| into its envelope (longer than
half a period of the C9 yaw oscillation, 6 Hz)."""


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


def external_at_samples(result: Any) -> np.ndarray:
    """The external disturbance at the sample instants ``t_k`` (rad/s^2, shape ``(T, 3)``).

    The simulation evaluates ``d_ext`` at mid-sample, ``t_k + dt/2``, and holds it over the sample
    (:mod:`morphquad.sim`), while ``f_true`` and the estimates belong to ``t_k``; the value at
    ``t_k`` is interpolated between the neighbouring mid-sample values, ``(d[k-1] + d[k]) / 2``
    (error ``d'' dt^2 / 8``: 4e-6 rad/s^2 for 8 sin(2t) at 1 kHz), and ``d[0]`` at the first sample.
    """
    d = np.asarray(result["d_ext"])
    if len(d) < 2:
        return d
    return np.concatenate([d[:1], 0.5 * (d[1:] + d[:-1])])


def true_disturbance(result: Any, timing: str = "sample") -> np.ndarray:
    """The true lumped disturbance ``f_true + d_ext`` of each channel (rad/s^2, ``(T, 3)``).

    ``timing="sample"`` (used by every metric): at the sample instants ``t_k``, the time of the
    estimate it is compared with (:func:`external_at_samples`); ``"mid"``: ``d_ext`` as logged,
    half a sample ahead of the estimate.
    """
    if timing not in ("sample", "mid"):
        raise ValueError(f"timing: got {timing!r}, expected 'sample' or 'mid'")
    ext = external_at_samples(result) if timing == "sample" else np.asarray(result["d_ext"])
    return cast("np.ndarray", np.asarray(result["f_true"]) + ext)


def estimation_metrics(
    result: Any, channels: list[int], t_from: float = T_FROM, timing: str = "sample"
) -> dict[str, Any]:
    """GPI (controller) and ESO (monitor) estimates vs the true lumped disturbance f_true + d_ext.

    The truth is taken at the estimate's own sample instant (``timing``, see
    :func:`true_disturbance`). Per channel and observer: RMS error, peak error, lag (s) after
    ``t_from``.
    """
    from .. import metrics as mt

    t = result.t
    true = true_disturbance(result, timing)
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
                mt.estimation_lag(t[sel], true[sel, ch], est[sel, ch], LAG_MAX, num_lags=LAG_NUM)
                if sel.sum() > 400
                else np.nan
            )
            row[obs] = {"rms_error": _num(rms), "peak_error": _num(peak), "lag_s": _num(lag)}
        row["true_rms"] = _num(mt.rmse(t, true[:, ch], t_from))
        out[names[ch]] = row
    return out


def morph_window(result: Any) -> tuple[float, float] | None:
    """First and last sample time (s) at which any logged arm angle moves; None if none moves."""
    arm = np.asarray(result["arm_angle"])
    if len(arm) < 2:
        return None
    moving = np.nonzero(np.any(np.abs(np.diff(arm, axis=0)) > 1e-9, axis=1))[0]
    if moving.size == 0:
        return None
    t = result.t
    return float(t[moving[0]]), float(t[moving[-1] + 1])


def internal_lag_metrics(result: Any, channels: list[int]) -> dict[str, Any]:
    """Lag (s) of both estimates on the internal part of the disturbance, during the morph.

    Internal part: the true lumped disturbance minus the known external one, which is ``f_true``
    (``x2' - b u - d_ext``, logged at ``t_k``); of an estimate, the estimate minus the external
    disturbance at the same instant (:func:`external_at_samples`). The lag
    (:func:`morphquad.metrics.estimation_lag`, as for the total) is fitted on the morph
    (:func:`morph_window`), where the internal part ramps with the arms: the record is cut to the
    morph, so the lags are scored from :data:`LAG_MAX` after its start, which leaves out the
    observers' transient to the start of the ramp (and, in ``paper-internal``, a square-wave edge
    of the pitch disturbance at the same instant). For a ramp the ESO (m = 1) lags by 3/w0 and a
    GPI with m >= 2 by none (its error transfer function has a zero of order m at s = 0). Per
    channel and observer the lag and, over the same scored samples, the RMS error. ``{}`` without a
    morph in the record.
    """
    from .. import metrics as mt

    win = morph_window(result)
    if win is None:
        return {}
    t = result.t
    sel = (t >= win[0]) & (t <= win[1])
    ext = external_at_samples(result)
    f_int = np.asarray(result["f_true"])
    names = ("roll", "pitch", "yaw")
    out: dict[str, Any] = {"window_s": [win[0], win[1]], "scored_from_s": win[0] + LAG_MAX}
    for ch in channels:
        row: dict[str, Any] = {}
        for obs, key in (("gpi", "est_f"), ("eso", "mon0_f")):
            est_int = np.asarray(result[key])[:, ch] - ext[:, ch]
            lag = mt.estimation_lag(t[sel], f_int[sel, ch], est_int[sel], LAG_MAX, num_lags=LAG_NUM)
            err = mt.rmse(t[sel], est_int[sel] - f_int[sel, ch], win[0] + LAG_MAX)
            row[obs] = {"lag_s": _num(lag), "rms_error": _num(err)}
        row["true_rms"] = _num(mt.rmse(t[sel], f_int[sel, ch], win[0] + LAG_MAX))
        out[names[ch]] = row
    return out


def sine_estimation(result: Any, channels: list[int], t_from: float = T_FROM) -> dict[str, Any]:
    """RMS estimation errors under a sine disturbance, at consistent times and half a sample off.

    ``rms_error``: against the truth at the estimate's sample instant; ``rms_error_mid``: against
    ``d_ext`` as logged, half a sample ahead (what earlier reports compared); ``inflation``: their
    ratio. The half-sample offset alone gives an RMS of ``|d'| dt / 2 / sqrt(2)``
    (``half_sample_rms``, from the logged ``d_ext``).
    """
    from .. import metrics as mt

    t = result.t
    d = np.asarray(result["d_ext"])
    dt = float(np.median(np.diff(t))) if len(t) > 1 else float("nan")
    names = ("roll", "pitch", "yaw")
    out: dict[str, Any] = {}
    for ch in channels:
        row: dict[str, Any] = {}
        for obs, key in (("gpi", "est_f"), ("eso", "mon0_f")):
            est = np.asarray(result[key])[:, ch]
            cons = _num(mt.estimation_error(t, true_disturbance(result)[:, ch], est, t_from))
            mid = _num(mt.estimation_error(t, true_disturbance(result, "mid")[:, ch], est, t_from))
            row[obs] = {
                "rms_error": cons,
                "rms_error_mid": mid,
                "inflation": None if not cons or mid is None else mid / cons,
            }
        slope = np.gradient(d[:, ch], t) if len(t) > 2 else np.zeros(len(t))
        row["half_sample_rms"] = _num(mt.rmse(t, 0.5 * dt * slope, t_from))
        out[names[ch]] = row
    return out


def step_metrics(result: Any, ch: int, t_from: float = 0.5) -> dict[str, Any]:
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


def position_metrics(result: Any) -> dict[str, Any]:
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


def _attitude_summary(result: Any) -> dict[str, Any]:
    t = result.t
    eul = result["euler"]
    yaw_err = np.rad2deg(np.abs(np.angle(np.exp(1j * (eul[:, 2] - result["yaw_ref"])))))
    return {
        "yaw_peak_error_deg": float(yaw_err.max()) if len(t) else None,
        "max_tilt_deg": float(np.rad2deg(np.max(np.abs(eul[:, :2])))) if len(t) else None,
        "max_rate_rad_s": float(np.max(np.abs(result["omega_b"]))) if len(t) else None,
    }


def first_saturation_time(result: Any) -> float | None:
    """Time (s) of the first sample with any rotor at a speed limit (logged ``saturated``)."""
    sat = np.asarray(result["saturated"])
    hit = np.nonzero(np.any(sat, axis=1) if sat.ndim > 1 else sat)[0]
    return float(result.t[hit[0]]) if hit.size else None


def _yaw_error(res: Any) -> np.ndarray:
    return cast(
        "np.ndarray",
        np.abs(np.angle(np.exp(1j * (np.asarray(res["euler"])[:, 2] - res["yaw_ref"])))),
    )


def yaw_growth_fit(res: Any, t_to: float | None = None) -> dict[str, Any]:
    """Exponential growth rate (1/s) of the yaw error before the rotors saturate.

    The envelope of |yaw error| (running maximum over the next :data:`GROWTH_ENVELOPE` s) is fitted
    as ``log(envelope) = a + rate t`` by least squares over ``[GROWTH_FROM, t_to)``, ``t_to``
    defaulting to the first rotor saturation (:func:`first_saturation_time`) or, without one, to
    the morph start (7 s; the X shape holds until then) or the end of the run; samples whose
    envelope is below :data:`GROWTH_FLOOR` and the last :data:`GROWTH_ENVELOPE` s (incomplete
    windows) are left out.

    Returns:
        ``rate_1_s`` (None with fewer than 50 samples to fit), the window ``fit_from_s`` /
        ``fit_to_s`` and ``saturation_s`` (None: no rotor saturates in the run).
    """
    t = res.t
    t_sat = first_saturation_time(res) if len(t) else None
    out: dict[str, Any] = {"rate_1_s": None, "saturation_s": t_sat, "fit_from_s": GROWTH_FROM}
    if len(t) < 2:
        return out | {"fit_to_s": None}
    if t_to is None:
        t_to = t_sat if t_sat is not None else min(7.0, float(t[-1]))
    out["fit_to_s"] = t_to
    y = _yaw_error(res)
    dt = float(np.median(np.diff(t)))
    w = max(1, int(round(GROWTH_ENVELOPE / dt)))
    if len(y) <= w:
        return out
    from numpy.lib.stride_tricks import sliding_window_view

    env = sliding_window_view(y, w).max(axis=1)  # env[k] = max(y[k : k + w])
    te = t[: len(env)]
    sel = (te >= GROWTH_FROM) & (te < t_to - GROWTH_ENVELOPE) & (env > GROWTH_FLOOR)
    if sel.sum() < 50:
        return out
    rate, _ = np.polyfit(te[sel], np.log(env[sel]), 1)
    out["rate_1_s"] = float(rate)
    out["fit_to_s"] = float(te[sel][-1])
    return out


def linear_yaw_growth(
    b_plant: float,
    b_model: float,
    dt: float = 1e-3,
    kp: float = 100.0,
    kd: float = 20.0,
    extended_states: int = 4,
    bandwidth: float = 50.0,
) -> float:
    """Growth rate (1/s) of the linear sampled yaw loop: the largest log|eigenvalue| / dt.

    The loop of one sample ``dt`` (s): the double integrator ``x'' = b_plant u`` with ``u`` held
    (exact ZOH), the current-form ZOH GPI (``extended_states``, ``bandwidth`` in rad/s;
    :func:`morphquad.observers.discrete_matrices`) fed ``y_k`` and ``b_model u_{k-1}``, and the law
    ``u_k = (-kp y_k - kd y'_k - f_hat_k) / b_model`` (``kp`` 1/s^2, ``kd`` 1/s, measured rate).
    ``b_plant``, ``b_model`` in 1/(kg m^2). Positive: unstable.
    """
    from ..observers import GPIObserver, discrete_matrices

    phi, gam, gain = discrete_matrices(GPIObserver(extended_states, bandwidth, dt))
    n = len(gain)
    ilc = np.eye(n) - np.outer(gain, np.eye(n)[0])
    # state z = (x1, x2, X_{k-1} (n), u_{k-1})
    nz = n + 3
    xk = np.zeros((n, nz))
    xk[:, 2 : 2 + n] = ilc @ phi
    xk[:, -1] = ilc @ gam * b_model
    xk[:, 0] += gain
    uk = -(kp * np.eye(nz)[0] + kd * np.eye(nz)[1] + xk[2]) / b_model
    a = np.zeros((nz, nz))
    a[0, 0] = a[1, 1] = 1.0
    a[0, 1] = dt
    a[0] += 0.5 * dt**2 * b_plant * uk
    a[1] += dt * b_plant * uk
    a[2 : 2 + n] = xk
    a[-1] = uk
    return float(np.log(np.max(np.abs(np.linalg.eigvals(a)))) / dt)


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
    """Metrics of one asymmetric-case run.

    CoG offset (m) and |Jxy| (kg m^2) from the logged ``cog`` and ``inertia``, position RMSE and
    peak error after 3 s (m), roll/pitch peak error against the attitude set point (deg), time
    with any rotor at a limit (s, logged ``saturated``), status.
    """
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
