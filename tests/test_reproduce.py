"""Tests of the figures (plotting.py) and of ``morphquad reproduce`` (the reproduce package)."""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

import morphquad.reproduce as reproduce_mod
from morphquad.cli.reproduce import main
from morphquad.errors import ConfigError, ExitStatus
from morphquad.plotting import plot_run
from morphquad.reproduce import (
    ASYM_IDS,
    CLAIMS,
    OSC_LIMIT,
    OSC_RATIO,
    THIN_MARGIN,
    Report,
    analysis,
    reproduce,
    runs,
)
from morphquad.results import SimResult


def _fake_result(n: int = 50) -> SimResult:
    t = np.arange(n) * 0.01
    z3 = np.zeros((n, 3))
    data = {
        "pos_w": np.c_[np.sin(t), np.cos(t), -t],
        "pos_ref": z3,
        "euler": z3 + 0.01,
        "attitude_sp": z3,
        "arm_angle": np.full((n, 4), np.deg2rad(45.0)),
        "rotor_speed": np.full((n, 4), 1200.0),
    }
    return SimResult(t=t, data=data, status=ExitStatus.SUCCESS, scenario="fake")


def test_plot_run_writes_png_and_svg(tmp_path: Path) -> None:
    paths = plot_run(_fake_result(), tmp_path)
    assert {p.suffix for p in paths} == {".png", ".svg"}
    for p in paths:
        assert p.is_file() and p.stat().st_size > 1000


# --------------------------------------------------------------------------------------------
# morphquad reproduce, quick mode: every scenario and variant, shortened runs (one call shared)

FIGURES = (
    "fig2-shapes",
    "fig3-arm-angles",
    "fig4-internal",
    "fig5-external",
    "fig6-case1",
    "fig7-case2",
    "fig8-case3",
)


@pytest.fixture(scope="module")
def rep(tmp_path_factory: pytest.TempPathFactory) -> Report:
    return reproduce(tmp_path_factory.mktemp("reproduce"), progress=False, quick=True)


@pytest.mark.slow  # shares the quick reproduction (~75 s on 2 cores)
def test_every_figure_and_report_written(rep: Report) -> None:
    for stem in FIGURES:
        for ext in (".png", ".svg"):
            p = rep.out_dir / f"{stem}{ext}"
            assert p.is_file() and p.stat().st_size > 2000, p
    assert (rep.out_dir / "report.md").is_file()
    data = json.loads((rep.out_dir / "report.json").read_text())
    assert {c["id"] for c in data["claims"]} == set(CLAIMS)
    for c in data["claims"]:
        assert c["verdict"] in ("holds", "holds with conditions", "fails")
        assert c["measured"] and any(ch.isdigit() for ch in c["measured"])
    md = (rep.out_dir / "report.md").read_text()
    for c in data["claims"]:
        assert c["verdict"] in md


@pytest.mark.slow  # shares the quick reproduction (~75 s on 2 cores)
def test_every_run_and_variant_ran(rep: Report) -> None:
    labels = [r["label"] for r in rep.runs]
    for name in ("morph", "internal", "external", "case1", "case2", "case3"):
        assert any(lab.startswith(f"paper-{name} GPI") for lab in labels)
    for case in (1, 2, 3):
        assert f"paper-case{case} PD" in labels
    ids = {v["id"] for v in rep.variants}
    assert {"C1", "C9", "Euler", "C13", "C6", "C5", "C11", "C12", "C8", "C14"} <= ids
    for v in rep.variants:
        assert v["key"] and v["status"] in {s.name for s in ExitStatus}
    assert "asym-fold GPI" in labels
    assert all(f"asym-fold {vid}" in labels for vid in ASYM_IDS)


@pytest.mark.slow  # shares the quick reproduction (~75 s on 2 cores)
def test_verdicts_agree_with_the_numbers(rep: Report) -> None:
    est = rep.estimation
    # (1) GPI vs ESO: verdict follows RMS error, lag and the step rise time
    c = rep.claim("gpi_faster_more_accurate")
    rows = [m for fig in ("internal", "external") for m in est[fig].values()]
    better = all(m["gpi"]["rms_error"] < m["eso"]["rms_error"] for m in rows)
    faster = all(m["gpi"]["lag_s"] <= m["eso"]["lag_s"] for m in rows)
    rise = est["steps"]["gpi"]["rise_time_s"] < est["steps"]["eso"]["rise_time_s"]
    assert (c["verdict"] != "fails") == (better and faster and rise)
    # the conditions are stated with numbers: step overshoot about 3/4 (docs/paper-notes.md, section 5), noise gain
    assert 0.5 < est["steps"]["gpi"]["overshoot"] < 1.0
    assert est["steps"]["eso"]["overshoot"] < est["steps"]["gpi"]["overshoot"]
    assert est["noise"]["noise_gain_ratio"] > 3.0
    assert c["verdict"] == "holds with conditions"
    assert any("overshoot" in s for s in c["conditions"])
    assert any("noise" in s for s in c["conditions"])
    # (2) internal lag
    c = rep.claim("internal_delay_le_0.2s")
    lags = [m["gpi"]["lag_s"] for m in est["internal"].values()]
    assert (c["verdict"] == "holds") == (max(lags) <= 0.2)
    # (3) PD+GPI without oscillation after 3 s, PD oscillating (> 10x), every case
    c = rep.claim("pd_gpi_no_oscillation_3s")
    steady, ratio = [], []
    for m in rep.position.values():
        g, p = m["pd_gpi"]["oscillation_after_3s"], m["pd"]["oscillation_after_3s"]
        steady.append(g < OSC_LIMIT)
        ratio.append(p > 10 * g and p >= OSC_LIMIT)
    assert (c["verdict"] == "holds") == (all(steady) and all(ratio))
    assert (c["verdict"] != "fails") == all(ratio)
    # measured: PD oscillates > 10x PD+GPI in every case (Cases 1 and 2 also under 5 mm)
    assert all(ratio) and steady[0] and steady[1]


@pytest.mark.slow  # shares the quick reproduction (~75 s on 2 cores)
def test_paper_variants_measured(rep: Report) -> None:
    v = {row["id"]: row for row in rep.variants}
    # C1: refused by default, with the unstable root reported
    assert v["C1"]["design"]["refused"]
    assert v["C1"]["design"]["max_real_part"] > 0
    # C9: b = 1/Jyy on yaw makes the yaw error grow (X shape) while the default decays
    assert v["C9"]["yaw_growth_rate_1_s"] > 0 > v["C9"]["default_yaw_growth_rate_1_s"]


@pytest.mark.slow  # shares the quick reproduction (~75 s on 2 cores)
def test_asymmetric_case_shows_the_options(rep: Report) -> None:
    data = json.loads((rep.out_dir / "report.json").read_text())
    rows = {row["id"]: row for row in data["asym_variants"]}
    assert ["default", *ASYM_IDS] == [row["id"] for row in data["asym_variants"]]
    metrics = (
        "cog_max_m",
        "jxy_max_kgm2",
        "position_rmse_m",
        "position_peak_after_3s_m",
        "attitude_peak_error_deg",
        "saturated_s",
    )
    for row in rows.values():
        assert all(isinstance(row[k], float) for k in metrics), row
        assert row["status"] in {s.name for s in ExitStatus}
    for vid in ASYM_IDS:
        assert rows[vid]["verdict"].startswith(f"{vid} ")
    md = (rep.out_dir / "report.md").read_text()
    assert "## Paper-literal options on an asymmetric case" in md
    assert all(rows[vid]["verdict"] in md for vid in ASYM_IDS)
    base = rows["default"]
    # folding one arm alone moves the CoG off the centre and makes Jxy nonzero in the full tensor
    # (docs/paper-notes.md, section 4); measured: CoG 9.2 mm, |Jxy| 4.7e-4 kg m^2 once the arm is folded
    assert base["cog_max_m"] > 1e-3 and base["jxy_max_kgm2"] > 1e-4
    # ... and (almost) zero in the diagonal-only variant C6 (measured 1.4e-5 kg m^2, -97 %)
    assert rows["C6"]["jxy_max_kgm2"] < 0.1 * base["jxy_max_kgm2"] and rows["C6"]["model_changed"]
    # the 90 deg yaw step at 7 s saturates rotors (measured about 0.7 s in saturation), so the
    # unbounded inverse C12 (docs/paper-notes.md C12: limits ignored) changes the closed loop (measured in the
    # full run: DIVERGED at 7.7 s, peak roll/pitch error 115 deg vs 16 deg)
    assert base["status"] == "SUCCESS" and base["saturated_s"] > 0.05
    assert rows["C12"]["outcome_changed"]
    assert rows["C12"]["attitude_peak_error_deg"] > 2 * base["attitude_peak_error_deg"]


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_main_prints_summary(
    rep: Report, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # main() only forwards the CLI arguments and prints the verdicts: reuse the quick report
    seen = {}

    def fake(out_dir, progress=True, quick=False):
        seen.update(out_dir=out_dir, progress=progress, quick=quick)
        return rep

    monkeypatch.setattr(reproduce_mod, "reproduce", fake)
    args = argparse.Namespace(out="somewhere", no_progress=True)
    assert main(args) == 0
    assert seen == {"out_dir": "somewhere", "progress": False, "quick": False}
    out = capsys.readouterr().out
    for cid in CLAIMS:
        assert cid in out


# --------------------------------------------------------------------------------------------
# The scenario files are the one source of truth


def _copy_paper_files(dst: Path) -> None:
    for name in runs.PAPER_SCENARIOS:
        shutil.copy(runs.scenario_file(name), dst / f"{name}.toml")


def test_paper_scenarios_load_from_the_shipped_files() -> None:
    scen, records = runs.load_paper_scenarios()
    for name in runs.PAPER_SCENARIOS:
        rec = records[name]
        raw = runs.scenario_file(name).read_bytes()
        assert rec["source"] == "file" and rec["file"] == f"{name}.toml"
        assert rec["sha256"] == hashlib.sha256(raw).hexdigest()
        assert scen[name].name == name
        assert (rec["duration_s"], rec["dt_s"], rec["seed"]) == (
            scen[name].duration,
            scen[name].dt,
            scen[name].seed,
        )


def test_broken_scenario_file_raises_naming_it(tmp_path: Path) -> None:
    _copy_paper_files(tmp_path)
    bad = tmp_path / "paper-case2.toml"
    bad.write_text(bad.read_text() + "\nthis is = = not toml\n")
    with pytest.raises(ConfigError, match=r"paper-case2\.toml.*valid UTF-8 TOML"):
        runs.load_paper_scenarios(tmp_path)


def test_invalid_scenario_key_raises_naming_the_file(tmp_path: Path) -> None:
    _copy_paper_files(tmp_path)
    bad = tmp_path / "paper-case3.toml"
    bad.write_text(bad.read_text().replace("duration = 15.0", "durration = 15.0"))
    with pytest.raises(ConfigError, match=r"paper-case3\.toml"):
        runs.load_paper_scenarios(tmp_path)


def test_missing_scenario_file_raises_naming_it(tmp_path: Path) -> None:
    _copy_paper_files(tmp_path)
    (tmp_path / "paper-morph.toml").unlink()
    with pytest.raises(ConfigError, match=r"paper-morph\.toml"):
        runs.load_paper_scenarios(tmp_path)


# --------------------------------------------------------------------------------------------
# New metrics on synthetic records (exact references)


def _record(t: np.ndarray, **data: np.ndarray) -> SimResult:
    return SimResult(t=t, data=data, status=ExitStatus.SUCCESS, scenario="synthetic")


def test_truth_at_the_sample_instants() -> None:
    # d_ext is logged at mid-sample, t_k + dt/2; interpolated back it equals d(t_k) up to
    # d'' dt^2 / 8 (Taylor), 8 * 4 * 1e-6 / 8 = 4e-6 for 8 sin(2t) at dt = 1 ms
    dt = 1e-3
    t = np.arange(2000) * dt
    d = np.zeros((len(t), 3))
    d[:, 1] = 8 * np.sin(2 * (t + dt / 2))
    rec = _record(t, d_ext=d, f_true=np.zeros_like(d))
    at_k = analysis.true_disturbance(rec)[1:, 1]
    assert np.max(np.abs(at_k - 8 * np.sin(2 * t[1:]))) < 4.1e-6
    assert np.array_equal(analysis.true_disturbance(rec, "mid"), d)


def test_yaw_growth_fit_recovers_an_exact_exponential() -> None:
    # yaw error 1e-3 e^(a t) sin(w t) (w = 37.7 rad/s, the C9 mode): the envelope fit returns a;
    # the window ends at the first saturation flag (1.8 s here)
    dt, a, w = 1e-3, 1.2, 37.7
    t = np.arange(3000) * dt
    euler = np.zeros((len(t), 3))
    euler[:, 2] = 1e-3 * np.exp(a * t) * np.sin(w * t)
    sat = np.zeros((len(t), 4), bool)
    sat[1800:, 2] = True
    rec = _record(t, euler=euler, yaw_ref=np.zeros(len(t)), saturated=sat)
    fit = analysis.yaw_growth_fit(rec)
    assert fit["saturation_s"] == pytest.approx(1.8)
    assert fit["fit_from_s"] == analysis.GROWTH_FROM
    assert fit["fit_to_s"] < 1.8
    # tolerance 2 %: the running-maximum envelope samples the peaks of a 6 Hz sine on a 1 ms grid
    assert fit["rate_1_s"] == pytest.approx(a, rel=0.02)


# --------------------------------------------------------------------------------------------
# The reported figures (quick run)


@pytest.mark.slow  # shares the quick reproduction (~75 s on 2 cores)
def test_report_states_version_and_configuration(rep: Report) -> None:
    import importlib.metadata

    import jax

    import morphquad

    data = json.loads((rep.out_dir / "report.json").read_text())
    cfg = data["configuration"]
    version = getattr(morphquad, "__version__", None) or importlib.metadata.version("morphquad")
    assert cfg["morphquad_version"] == version
    assert cfg["jax_version"] == jax.__version__
    assert cfg["float_precision"] == "float64"  # conftest imports morphquad: x64 on
    assert cfg["mode"] == "quick" and cfg["simulated_duration_s"] == reproduce_mod.QUICK_DURATION
    for name in runs.PAPER_SCENARIOS:
        f = cfg["scenario_files"][name]
        raw = runs.scenario_file(name).read_bytes()
        assert f["file"] == f"src/morphquad/scenarios/{name}.toml"
        assert f["sha256"] == hashlib.sha256(raw).hexdigest()
        assert cfg["dt_s"][name] == 1e-3 and cfg["seeds"][name] == 0
        assert cfg["durations_s"][name] <= reproduce_mod.QUICK_DURATION
    md = (rep.out_dir / "report.md").read_text()
    assert "## Configuration" in md and f"morphquad {version}" in md
    assert "**quick**" in md and f"JAX {jax.__version__}" in md
    assert all(f["sha256"] in md for f in cfg["scenario_files"].values())


@pytest.mark.slow  # shares the quick reproduction (~75 s on 2 cores)
def test_internal_part_lag(rep: Report) -> None:
    # Fig. 4's internal part (f_true) ramps with the arms during the morph. For a ramp the ESO's
    # error transfer function E(s) = s (s + 3 w0) / (s + w0)^3 leaves slope * 3/w0: a lag of
    # 3/50 = 60 ms; the GPI (m = 4) has a zero of order 4 at s = 0 and tracks a ramp with none,
    # to within a sample (f_true[k] contains the input u_k, computed from the estimate at k).
    part = rep.estimation["internal_part"]
    assert part["window_s"] == pytest.approx([7.0, 8.0], abs=2e-3)
    for ch in ("roll", "pitch"):
        m = part[ch]
        # tolerance 8 ms: the internal part is a ramp only approximately (u varies during the
        # morph) and the lag grid is 1 ms
        assert m["eso"]["lag_s"] == pytest.approx(3 / 50, abs=8e-3)
        assert m["gpi"]["lag_s"] <= 2e-3  # one sample + the 1 ms grid
    c = rep.claim("internal_delay_le_0.2s")
    assert "internal part" in c["measured"]
    assert c["checks"]["max_gpi_internal_part_lag_s"] <= 2e-3


@pytest.mark.slow  # shares the quick reproduction (~75 s on 2 cores)
def test_sine_estimation_at_consistent_times(rep: Report) -> None:
    sine = rep.estimation["sine"]
    assert sine["run"] == "paper-case2 GPI"
    m = sine["pitch"]
    dt, amp, w = 1e-3, 8.0, 2.0
    # the half-sample offset of 8 sin(2t): d' dt / 2 = amp w dt / 2 cos(2t), whose mean square over
    # [a, b] is (amp w dt / 2)^2 (1/2 + (sin(4b) - sin(4a)) / (8 (b - a))) (exact integral; about
    # 5.66e-3 as an RMS over whole periods); a = 1 s (T_FROM), b = the quick duration
    a, b = analysis.T_FROM, reproduce_mod.QUICK_DURATION
    mean_cos2 = 0.5 + (math.sin(4 * b) - math.sin(4 * a)) / (8 * (b - a))
    offset_rms = amp * w * dt / 2 * math.sqrt(mean_cos2)
    # tolerance 0.5 %: the record ends one sample before b, and d' is a finite difference
    assert m["half_sample_rms"] == pytest.approx(offset_rms, rel=5e-3)
    # compared half a sample ahead, the GPI's error is that offset (to 5 %: the true residual and
    # the morph's internal part add in quadrature)
    g = m["gpi"]
    assert g["rms_error_mid"] == pytest.approx(m["half_sample_rms"], rel=0.05)
    # at consistent times: the steady residual of the error transfer function
    # s^4 (s^2 + 6 w0 s + 15 w0^2) / (s + w0)^6 at s = 2j, times 8, as an RMS (analytic), the morph
    # at 7-8 s adding some internal part (measured about +20 %): within [0.8, 1.5] of it
    w0 = 50.0
    s_ = 2j
    e = s_**4 * (s_**2 + 6 * w0 * s_ + 15 * w0**2) / (s_ + w0) ** 6
    analytic = amp * abs(e) / math.sqrt(2)
    assert 0.8 * analytic < g["rms_error"] < 1.5 * analytic
    assert g["inflation"] == pytest.approx(g["rms_error_mid"] / g["rms_error"])
    assert g["inflation"] > 10
    md = (rep.out_dir / "report.md").read_text()
    assert "consistent times" in md and "half a sample ahead" in md


@pytest.mark.slow  # shares the quick reproduction (~75 s on 2 cores)
def test_case3_margin_is_stated(rep: Report) -> None:
    c = rep.claim("pd_gpi_no_oscillation_3s")
    for case, m in rep.position.items():
        chk = c["checks"][case]
        ratio = m["pd"]["oscillation_after_3s"] / m["pd_gpi"]["oscillation_after_3s"]
        assert chk["ratio"] == pytest.approx(ratio)
        assert chk["ratio_margin"] == pytest.approx(ratio / OSC_RATIO - 1.0)
        assert chk["thin_margin"] == (0 < ratio / OSC_RATIO - 1 < THIN_MARGIN)
        assert f"({ratio:.1f}x)" in c["measured"]
    # measured: Case 3's PD oscillates 11-12x PD+GPI's (quick; 10.9x in the full run) against the
    # 10x criterion, a thin margin that the report says in words; Cases 1 and 2 pass by far
    chk = c["checks"]["paper-case3"]
    assert chk["thin_margin"]
    r3 = chk["ratio"]
    text = next(s for s in c["conditions"] if s.startswith("paper-case3: PD's amplitude"))
    assert f"{r3:.1f}x" in text and f"{100 * (r3 / OSC_RATIO - 1):.0f} %" in text
    assert "thin margin" in text
    assert not c["checks"]["paper-case1"]["thin_margin"]


def _linear_yaw_growth_independent(j_yy: float, j_zz: float) -> float:
    """Growth rate of the sampled yaw loop with b = 1/Jyy on a plant with 1/Jzz, built here.

    Plant ZOH by the augmented matrix exponential (scipy), observer matrices of the ZOH GPI,
    state ordered (X_{k-1}, u_{k-1}, x1, x2) unlike the library's.
    """
    from scipy.linalg import expm

    from morphquad.observers import GPIObserver, discrete_matrices

    dt, kp, kd = 1e-3, 100.0, 20.0
    b_p, b_m = 1.0 / j_zz, 1.0 / j_yy
    aug = np.zeros((3, 3))
    aug[0, 1], aug[1, 2] = 1.0, b_p
    ez = expm(aug * dt)
    ad, bd = ez[:2, :2], ez[:2, 2]
    phi, gam, gain = discrete_matrices(GPIObserver(4, 50.0, dt))
    n = len(gain)
    c = np.eye(n)[0]
    # X_k = (I - L C)(Phi X_{k-1} + Gamma b_m u_{k-1}) + L x1_k
    m_x = (np.eye(n) - np.outer(gain, c)) @ phi
    m_u = (np.eye(n) - np.outer(gain, c)) @ gam * b_m
    rows_x = np.hstack([m_x, m_u[:, None], gain[:, None], np.zeros((n, 1))])
    # u_k = -(kp x1_k + kd x2_k + X_k[2]) / b_m
    row_u = -(rows_x[2] + np.r_[np.zeros(n + 1), kp, kd]) / b_m
    big = np.zeros((n + 3, n + 3))
    big[:n] = rows_x
    big[n] = row_u
    big[n + 1 :, n + 1 :] = ad
    big[n + 1 :] += np.outer(bd, row_u)
    return float(np.log(np.max(np.abs(np.linalg.eigvals(big)))) / dt)


@pytest.mark.slow  # shares the quick reproduction (~75 s on 2 cores)
def test_c9_growth_before_saturation_matches_the_linear_loop(rep: Report, af) -> None:
    import morphquad as mq

    j = np.asarray(mq.mass_properties(af, np.deg2rad(np.full(4, 45.0))).inertia)
    lin = _linear_yaw_growth_independent(j[1, 1], j[2, 2])
    assert 1.1 < lin < 1.35  # unstable: Jyy/Jzz = 0.51 (docs/paper-notes.md C9)
    row = next(v for v in rep.variants if v["id"] == "C9")
    fit = row["yaw_growth"]
    # the rotors saturate a few seconds in (measured 2.03 s), and the fit stops before that
    assert fit["saturation_s"] is not None and 1.0 < fit["saturation_s"] < 4.0
    assert fit["fit_to_s"] < fit["saturation_s"]
    assert row["linear_yaw_growth_rate_1_s"] == pytest.approx(lin, rel=1e-6)
    # the simulated growth agrees with the linear sampled loop within 5 % (measured 0.3 %): the run is the full
    # nonlinear vehicle under 8 sin(2t) on roll and pitch, with yaw coupled through the tilt
    assert fit["rate_1_s"] == pytest.approx(lin, rel=0.05)
    assert row["default_yaw_growth_rate_1_s"] < 0
    assert f"{fit['saturation_s']:.3g} s" in row["key"]
