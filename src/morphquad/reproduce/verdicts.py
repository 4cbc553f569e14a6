"""Verdicts of ``morphquad reproduce``: tables per figure and option, a verdict per claim.

The claims are :data:`CLAIMS`; each option on the asymmetric case gets one sentence.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .analysis import (
    _ASYM_METRICS,
    OSC_LIMIT,
    OSC_RATIO,
    T_FROM,
    THIN_MARGIN,
    _active_channels,
    _asym_metrics,
    _fmt,
    _key_metric,
    _variant_metrics,
    estimation_metrics,
    internal_lag_metrics,
    linear_yaw_growth,
    position_metrics,
    sine_estimation,
    step_metrics,
    yaw_growth_fit,
)
from .runs import ASYM_IDS, CASES, KICK_LABEL, NOISE_STD, VARIANT_BASE, YAW_KICK_DEG, _variants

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
"""The paper's claims checked by :func:`~morphquad.reproduce.reproduce` (id -> statement)."""
CHANGE_TOL = 0.01
"""Relative difference from the default below which an asymmetric-case metric counts as unchanged."""


# --------------------------------------------------------------------------------------------
# Tables


SINE_RUN = "paper-case2 GPI"
"""The run whose estimation errors under a sine alone are reported (8 sin(2t) on pitch, hover)."""


def estimation_results(results: dict[str, Any]) -> dict[str, Any]:
    """Fig. 4/5 metrics (GPI vs ESO) and the estimation metrics beside them.

    Besides the figures: the internal part during the morph, the square-wave steps, the noise run
    and the errors under a sine (:data:`SINE_RUN`) at consistent times.
    """
    internal = results["paper-internal GPI"]
    external = results["paper-external GPI"]
    sine = results[SINE_RUN]
    est = {
        "internal": estimation_metrics(internal, [0, 1]),
        "external": estimation_metrics(external, _active_channels(external)),
        "internal_part": internal_lag_metrics(internal, [0, 1]),
        "sine": {"run": SINE_RUN, **sine_estimation(sine, _active_channels(sine))},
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
    return {**est, "steps": steps, "noise": noise}


def position_results(results: dict[str, Any]) -> dict[str, Any]:
    """Fig. 6-8 metrics (PD+GPI vs PD) per case."""
    position = {}
    for n_ in CASES:
        g_res = results[f"{n_} GPI"]
        ref = g_res["pos_ref"]
        jumps = np.linalg.norm(np.diff(np.vstack([g_res["pos_w"][:1], ref]), axis=0), axis=1)
        position[n_] = {
            "pd_gpi": position_metrics(g_res),
            "pd": position_metrics(results[f"{n_} PD"]),
            "largest_step_m": float(jumps.max()),
        }
    return position


def _c9_linear(res: Any, controller: Any) -> float | None:
    """Growth rate of the linear sampled yaw loop of the C9 run at its first sample (X shape).

    Plant gain ``[J^-1]_zz`` from the logged inertia, model gain the logged yaw ``b``.
    """
    if len(res.t) == 0:
        return None
    b_plant = float(np.linalg.inv(np.asarray(res["inertia"][0]))[2, 2])
    b_model = float(np.asarray(res["b"])[0, 2])
    kw: dict[str, Any] = {"dt": float(np.median(np.diff(res.t)))}
    if controller is not None:
        obs = controller.observer
        kw |= {
            "kp": controller.kp,
            "kd": controller.kd,
            "extended_states": obs.extended_states,
            "bandwidth": obs.bandwidth,
        }
    return linear_yaw_growth(b_plant, b_model, **kw)


def variant_rows(results: dict[str, Any], controller: Any = None) -> list[dict[str, Any]]:
    """One row per paper-literal option (first the default, then the C9 reference).

    ``controller``: the base scenario's :class:`~morphquad.sim.ControllerConfig` (gains of the
    linear yaw loop of C9; default kp = 100, kd = 20, GPI m = 4, w0 = 50).
    """
    variants = _variants()
    base_res = results[f"{VARIANT_BASE} GPI"]
    base_row = _variant_metrics(base_res, _active_channels(base_res))
    vrows = [
        {
            "id": "default",
            "change": f"none: the library defaults ({VARIANT_BASE})",
            **base_row,
            "key": _key_metric("position", base_row),
        }
    ]
    c1 = _c1_design()
    for vid, what, _, key in variants:
        res = results[f"{VARIANT_BASE} {vid}"]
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
            kres = results[KICK_LABEL]
            krow = _variant_metrics(kres, _active_channels(base_res))
            entry["change"] += f", {YAW_KICK_DEG:g} deg initial yaw error"
            fit = yaw_growth_fit(res)
            # the default run decays over the same window (it never saturates)
            kfit = yaw_growth_fit(kres, fit["fit_to_s"] if fit["saturation_s"] else None)
            lin = _c9_linear(res, controller)
            entry["yaw_growth"] = fit
            entry["yaw_growth_rate_1_s"] = fit["rate_1_s"]
            entry["default_yaw_growth_rate_1_s"] = kfit["rate_1_s"]
            entry["linear_yaw_growth_rate_1_s"] = lin
            sat = fit["saturation_s"]
            entry["key"] += (
                f"; yaw error grows at {_fmt(fit['rate_1_s'], '1/s')} (exponential fit of its "
                f"envelope over {_fmt(fit['fit_from_s'], 's')} to {_fmt(fit['fit_to_s'], 's')}, "
                + (
                    f"before the first rotor saturation at {_fmt(sat, 's')}"
                    if sat is not None
                    else "no rotor saturates"
                )
                + f"; linear sampled yaw loop {_fmt(lin, '1/s')}); default with the same initial "
                f"yaw: peak {_fmt(krow['yaw_peak_error_deg'], 'deg')}, rate "
                f"{_fmt(kfit['rate_1_s'], '1/s')}"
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
    return vrows


def asym_rows(results: dict[str, Any]) -> list[dict[str, Any]]:
    """The options of :data:`ASYM_IDS` on the asymmetric case, first row the default."""
    change_of = {vid: w for vid, w, _, _ in _variants()}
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
    return asym_rows


# --------------------------------------------------------------------------------------------
# Verdicts


def _c1_design() -> dict[str, Any]:
    """Try to build the printed-gain GPI (refused) and report its unstable roots."""
    from ..errors import ObserverDesignError
    from ..observers import paper_gains
    from ..sim import ObserverConfig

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


def claim_verdicts(
    est: dict[str, Any], pos: dict[str, Any], steps: dict[str, Any], noise: dict[str, Any]
) -> list[dict[str, Any]]:
    """One verdict per claim of :data:`CLAIMS`, in that order.

    Args:
        est: the estimation metrics (:func:`estimation_results`): per figure and channel, the
            GPI's and ESO's RMS error (rad/s^2) and lag (s), and ``internal_part``.
        pos: the position metrics per case (:func:`position_results`), PD+GPI and PD (m, s).
        steps: the square-wave step metrics per observer (``"gpi"``, ``"eso"``).
        noise: the noise run's metrics (``noise_gain_ratio`` and the RMS noise, rad/s^2).

    Returns:
        Each claim as ``id``, ``claim``, ``verdict``, ``measured``, ``conditions`` and ``checks``.
    """
    return [
        _claim_gpi_faster(est, steps, noise),
        _claim_internal_delay(est),
        _claim_no_oscillation(pos),
    ]


def _claim_gpi_faster(
    est: dict[str, Any], steps: dict[str, Any], noise: dict[str, Any]
) -> dict[str, Any]:
    """Claim (1): the GPI estimates faster and more accurately than the ESO."""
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
    conditions = _gpi_conditions(sg, se, noise)
    holds = acc and fast and rise_fast
    verdict = ("holds with conditions" if conditions else "holds") if holds else "fails"
    return {
        "id": "gpi_faster_more_accurate",
        "claim": CLAIMS["gpi_faster_more_accurate"],
        "verdict": verdict,
        "measured": measured,
        "conditions": conditions,
        "checks": {"more_accurate": acc, "smaller_lag": fast, "faster_step_rise": rise_fast},
    }


def _gpi_conditions(sg: dict[str, Any], se: dict[str, Any], noise: dict[str, Any]) -> list[str]:
    """The conditions on claim (1): step overshoot, accuracy on the flat parts, noise gain."""
    conditions: list[str] = []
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
    return conditions


def _claim_internal_delay(est: dict[str, Any]) -> dict[str, Any]:
    """Claim (2): the GPI's internal estimation delay is at most 0.2 s."""
    # (2) internal estimation delay <= 0.2 s: on the total (Fig. 4 as plotted) and on the
    # internal part alone during the morph (the total is dominated by the external square waves)
    lags = {ch: m["gpi"]["lag_s"] for ch, m in est["internal"].items()}
    part = {
        ch: m
        for ch, m in est.get("internal_part", {}).items()
        if ch not in ("window_s", "scored_from_s")
    }
    int_lags = {ch: m["gpi"]["lag_s"] for ch, m in part.items()}
    all_lags = [*lags.values(), *int_lags.values()]
    ok = all(v is not None and v <= 0.2 for v in all_lags)
    measured = "; ".join(
        f"{ch}: GPI lag {_fmt(v, 's')} (ESO {_fmt(est['internal'][ch]['eso']['lag_s'], 's')})"
        for ch, v in lags.items()
    )
    if part:
        win = est["internal_part"]["window_s"]
        measured += (
            f"; internal part only (f_true, during the morph {win[0]:.3g}-{win[1]:.3g} s): "
            + "; ".join(
                f"{ch}: GPI lag {_fmt(m['gpi']['lag_s'], 's')} (ESO {_fmt(m['eso']['lag_s'], 's')})"
                for ch, m in part.items()
            )
        )
    return {
        "id": "internal_delay_le_0.2s",
        "claim": CLAIMS["internal_delay_le_0.2s"],
        "verdict": "holds" if ok else "fails",
        "measured": measured,
        "conditions": [],
        "checks": {
            "max_gpi_lag_s": max((v for v in lags.values() if v is not None), default=None),
            "max_gpi_internal_part_lag_s": max(
                (v for v in int_lags.values() if v is not None), default=None
            ),
        },
    }


def _claim_no_oscillation(pos: dict[str, Any]) -> dict[str, Any]:
    """Claim (3): PD+GPI does not oscillate 3 s after a set-point change, PD does (all cases)."""
    per_case: dict[str, dict[str, Any]] = {}
    conds: list[str] = []
    margins: list[str] = []
    for case, m in pos.items():
        per_case[case], margin_text, cond = _oscillation_case(case, m)
        margins += [margin_text] if margin_text else []
        conds += [cond] if cond else []
    conds += margins
    all_ratio = all(v["pd_oscillates"] for v in per_case.values())
    all_steady = all(v["pd_gpi_steady"] for v in per_case.values())
    verdict = (
        "holds" if all_ratio and all_steady else ("holds with conditions" if all_ratio else "fails")
    )
    return {
        "id": "pd_gpi_no_oscillation_3s",
        "claim": CLAIMS["pd_gpi_no_oscillation_3s"],
        "verdict": verdict,
        "measured": "; ".join(
            f"{case}: oscillation amplitude after 3 s PD+GPI "
            f"{_fmt(m['pd_gpi'].get('oscillation_after_3s'), 'm')} vs PD "
            f"{_fmt(m['pd'].get('oscillation_after_3s'), 'm')}"
            + (f" ({per_case[case]['ratio']:.1f}x)" if per_case[case]["ratio"] is not None else "")
            for case, m in pos.items()
        ),
        "conditions": [
            f"'without oscillation' read as a half peak-to-peak error below {OSC_LIMIT} m from "
            "3 s after each set-point change; 'PD oscillates' as one above that and more than "
            f"{OSC_RATIO:g}x PD+GPI's",
            *conds,
        ],
        "checks": per_case,
    }


def _oscillation_case(
    case: str, m: dict[str, Any]
) -> tuple[dict[str, Any], str | None, str | None]:
    """Claim (3) on one case: its checks, a thin-margin note (or None) and a condition (or None)."""
    margin_text: str | None = None
    cond: str | None = None
    g, p = m["pd_gpi"], m["pd"]
    g_osc, p_osc = g.get("oscillation_after_3s"), p.get("oscillation_after_3s")
    g_ok = g["status"] == "SUCCESS" and g_osc is not None and g_osc < OSC_LIMIT
    ratio = p_osc / g_osc if p_osc is not None and g_osc else None
    ratio_ok = p["status"] != "SUCCESS" or (
        ratio is not None and ratio > OSC_RATIO and p_osc >= OSC_LIMIT
    )
    margin = ratio / OSC_RATIO - 1.0 if ratio is not None else None
    entry = {
        "pd_gpi_steady": g_ok,
        "pd_oscillates": ratio_ok,
        "ratio": ratio,
        "ratio_margin": margin,
        "thin_margin": margin is not None and 0.0 < margin < THIN_MARGIN,
    }
    if p["status"] == "SUCCESS" and margin is not None and margin < THIN_MARGIN:
        verb = "passes" if margin > 0 else "fails"
        margin_text = (
            f"{case}: PD's amplitude is {ratio:.1f}x PD+GPI's against the {OSC_RATIO:g}x "
            f"criterion: {verb} by {100 * abs(margin):.0f} %, a thin margin (a PD+GPI amplitude "
            f"{100 * abs(margin):.0f} % {'larger' if margin > 0 else 'smaller'} would "
            f"{'fail' if margin > 0 else 'pass'} it)"
        )
    if ratio_ok and not g_ok and g_osc is not None:
        cond = (
            f"{case}: PD+GPI still moves by {_fmt(g_osc, 'm')} (half peak-to-peak, peak error "
            f"{_fmt(g.get('peak_after_3s'), 'm')}) 3 s after a set-point step of "
            f"{_fmt(m.get('largest_step_m'), 'm')}, above the {OSC_LIMIT} m limit: the tail of "
            "the outer PD position loop (gains 4 and 4 leave (1 + 2t) e^(-2t) = 1.7 % of a step "
            f"at 3 s), not a disturbance oscillation; PD's is {_fmt(p_osc, 'm')}, "
            f"{p_osc / g_osc:.1f}x larger"
        )
    return entry, margin_text, cond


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
