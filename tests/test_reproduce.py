"""Tests of the figures (plotting.py) and of ``morphquad reproduce`` (the reproduce package)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

import morphquad.reproduce as reproduce_mod
from morphquad.errors import ExitStatus
from morphquad.plotting import plot_run
from morphquad.reproduce import ASYM_IDS, CLAIMS, OSC_LIMIT, Report, main, reproduce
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


def test_verdicts_agree_with_the_numbers(rep: Report) -> None:
    est = rep.estimation
    # (1) GPI vs ESO: verdict follows RMS error, lag and the step rise time
    c = rep.claim("gpi_faster_more_accurate")
    rows = [m for fig in ("internal", "external") for m in est[fig].values()]
    better = all(m["gpi"]["rms_error"] < m["eso"]["rms_error"] for m in rows)
    faster = all(m["gpi"]["lag_s"] <= m["eso"]["lag_s"] for m in rows)
    rise = est["steps"]["gpi"]["rise_time_s"] < est["steps"]["eso"]["rise_time_s"]
    assert (c["verdict"] != "fails") == (better and faster and rise)
    # the conditions are stated with numbers: step overshoot about 3/4 (NOTES.md sec. 5), noise gain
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


def test_paper_variants_measured(rep: Report) -> None:
    v = {row["id"]: row for row in rep.variants}
    # C1: refused by default, with the unstable root reported
    assert v["C1"]["design"]["refused"]
    assert v["C1"]["design"]["max_real_part"] > 0
    # C9: b = 1/Jyy on yaw makes the yaw error grow (X shape) while the default decays
    assert v["C9"]["yaw_growth_rate_1_s"] > 0 > v["C9"]["default_yaw_growth_rate_1_s"]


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
    # (NOTES.md section 4); measured: CoG 9.2 mm, |Jxy| 4.7e-4 kg m^2 once the arm is folded
    assert base["cog_max_m"] > 1e-3 and base["jxy_max_kgm2"] > 1e-4
    # ... and (almost) zero in the diagonal-only variant C6 (measured 1.4e-5 kg m^2, -97 %)
    assert rows["C6"]["jxy_max_kgm2"] < 0.1 * base["jxy_max_kgm2"] and rows["C6"]["model_changed"]
    # the 90 deg yaw step at 7 s saturates rotors (measured about 0.7 s in saturation), so the
    # unbounded inverse C12 (NOTES.md C12: limits ignored) changes the closed loop (measured in the
    # full run: DIVERGED at 7.7 s, peak roll/pitch error 115 deg vs 16 deg)
    assert base["status"] == "SUCCESS" and base["saturated_s"] > 0.05
    assert rows["C12"]["outcome_changed"]
    assert rows["C12"]["attitude_peak_error_deg"] > 2 * base["attitude_peak_error_deg"]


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
