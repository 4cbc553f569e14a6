"""The replay's data (morphquad.replay): what the page embeds against the run's log.

Runs here are hand-made SimResults (known analytic signals, no simulation to compile), so the
file stays fast; tests/test_replay_browser.py opens the pages in a real browser.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from morphquad.airframe import load_airframe
from morphquad.airframe.clearance import footprint
from morphquad.errors import ConfigError, ExitStatus
from morphquad.frames import quat_from_euler
from morphquad.replay import PRECISION, Replay, animate, build_payload, payload_from_html
from morphquad.results import SimResult
from morphquad.world import Wall, World


def _half_unit(name: str) -> float:
    # the payload keeps PRECISION[name] decimals: a value differs from the log by at most half a
    # unit of the last kept place (plus float noise of the rounding itself)
    return 0.5 * 10.0 ** -PRECISION[name] + 1e-12


def make_result(dt: float = 0.002, duration: float = 2.0, h_shape: bool = False) -> SimResult:
    """A run with analytic signals: drifting position, rolling/yawing attitude, a morph."""
    n = int(round(duration / dt)) + 1
    t = np.arange(n) * dt
    pos = np.stack([0.5 * t, 0.2 * np.sin(2 * t), -1.0 - 0.1 * t], -1)
    euler = np.stack([0.2 * np.sin(3 * t), -0.1 * np.cos(2 * t), 0.4 + 0.7 * t], -1)
    if h_shape:
        arm = np.broadcast_to(np.deg2rad([0.0, 90.0, 0.0, 90.0]), (n, 4)).copy()
    else:
        s = np.clip((t - 0.5) / 1.0, 0, 1)[:, None]
        arm = np.deg2rad(45.0 + s * (np.array([0.0, 90.0, 0.0, 90.0]) - 45.0))
    speeds = 600.0 + np.array([0.0, 40.0, 80.0, 120.0]) + 30 * np.sin(t)[:, None]
    data = {
        "pos_w": pos,
        "euler": euler,
        "arm_angle": arm,
        "rotor_speed": speeds,
        "pos_ref": np.stack([0.5 * t, 0 * t, -1.0 + 0 * t], -1),
        "cog": np.stack([0.001 * np.sin(t), 0 * t, 0.002 + 0 * t], -1),
        "d_ext": np.stack([np.sin(t), 0 * t, 0 * t], -1),
        "f_true": np.stack([np.sin(t), 2 * np.cos(t), 0 * t], -1),
        "est_f": np.stack([0.9 * np.sin(t), 2 * np.cos(t - 0.05), 0 * t], -1),
    }
    return SimResult(
        t=t,
        data=data,
        status=ExitStatus.SUCCESS,
        scenario="synthetic",
        meta={"attitude_controller": "adrc", "dt": dt},
    )


@pytest.fixture(scope="module")
def airframe():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the reference vehicle's known propeller overlap warning
        return load_airframe("default")


@pytest.fixture(scope="module")
def result():
    return make_result()


def _rows(run, name, dim):
    return np.array(run[name], float).reshape(run["n"], dim)


def test_frames_are_the_logs_samples_where_fps_divides_the_rate(result, airframe):
    # 25 frames/s on a 500 Hz log: every 20th sample, exactly (the log's own values rounded)
    run = build_payload(result, airframe, fps=25)["runs"][0]
    kept = np.arange(0, len(result.t), 20)
    assert run["n"] == len(kept) == 51  # 2 s at 25 frames/s: frames 0..50
    np.testing.assert_allclose(run["t"], result.t[kept], rtol=0, atol=_half_unit("t"))
    for name, dim in (("pos_w", 3), ("arm_angle", 4), ("pos_ref", 3), ("cog", 3), ("f_true", 3)):
        np.testing.assert_allclose(
            _rows(run, name, dim), result[name][kept], rtol=0, atol=_half_unit(name)
        )
    np.testing.assert_allclose(
        _rows(run, "rotor_speed", 4), result["rotor_speed"][kept], rtol=0, atol=0.5 + 1e-9
    )
    # quaternions: morphquad.frames.quat_from_euler (the JAX function) of the logged angles
    q = np.asarray(quat_from_euler(result["euler"][kept]))
    np.testing.assert_allclose(_rows(run, "quat_wb", 4), q, rtol=0, atol=_half_unit("quat_wb"))
    # the position error signal: |pos - pos_ref| of the log at the kept samples
    err = np.linalg.norm(result["pos_w"] - result["pos_ref"], axis=-1)[kept]
    np.testing.assert_allclose(run["pos_err"], err, rtol=0, atol=_half_unit("pos_err"))


def test_default_fps_keeps_samples_exactly_and_interpolates_between(result, airframe):
    # 30 frames/s on a 500 Hz log: frame k at k/30 s; every third frame (0.1 s) is sample 50 m
    run = build_payload(result, airframe)["runs"][0]
    times = np.arange(61) / 30.0  # 2 s: frames 0..60
    assert run["n"] == 61
    np.testing.assert_allclose(run["t"], times, rtol=0, atol=_half_unit("t"))
    pos = _rows(run, "pos_w", 3)
    quat = _rows(run, "quat_wb", 4)
    on_sample = np.arange(0, 61, 3)
    np.testing.assert_allclose(
        pos[on_sample], result["pos_w"][on_sample * 50 // 3], rtol=0, atol=_half_unit("pos_w")
    )
    # between samples: linear interpolation (np.interp, independent) of each coordinate
    for j in range(3):
        ref = np.interp(times, result.t, result["pos_w"][:, j])
        np.testing.assert_allclose(pos[:, j], ref, rtol=0, atol=_half_unit("pos_w"))
    # and the quaternion by slerp of the neighbouring samples (scipy's Slerp, independent)
    q_log = np.asarray(quat_from_euler(result["euler"]))
    rots = Rotation.from_quat(q_log[:, [1, 2, 3, 0]])  # scipy: scalar last
    ref_q = Slerp(result.t, rots)(times).as_quat()[:, [3, 0, 1, 2]]
    ref_q *= np.sign(np.sum(ref_q * quat, -1, keepdims=True))  # q and -q: the same rotation
    np.testing.assert_allclose(quat, ref_q, rtol=0, atol=_half_unit("quat_wb") + 1e-9)


def test_the_html_is_self_contained_and_embeds_the_payload(result, airframe, tmp_path):
    rep = animate(result, tmp_path / "r.html", airframe=airframe)
    text = (tmp_path / "r.html").read_text()
    # no network at view time: nothing fetched (no URLs, no external scripts or style sheets)
    assert "http://" not in text and "https://" not in text
    assert "<script src" not in text and "<link" not in text and "import(" not in text
    assert "three" not in text.lower().replace("threshold", "")
    assert payload_from_html(tmp_path / "r.html") == json.loads(json.dumps(rep.payload))
    assert isinstance(rep, Replay) and rep.path == tmp_path / "r.html"
    assert "<iframe srcdoc=" in rep._repr_html_()


def test_viewer_geometry_is_the_footprint(airframe):
    # the page draws motor i at hinge_b[i] + l_i (cos(h0_i - theta_i), sin(h0_i - theta_i)) in
    # the plane plane_z[i]; the library's footprint() is the reference, at X, H and mixed shapes
    res = make_result()
    af = build_payload(res, airframe)["runs"][0]["airframe"]
    hinge = np.array(af["hinge_b"]).reshape(4, 3)
    for deg in ([45.0] * 4, [0.0, 90.0, 0.0, 90.0], [10.0, 70.0, 30.0, 80.0]):
        theta = np.deg2rad(deg)
        head = np.array(af["heading0"]) - theta
        motor = hinge[:, :2] + np.array(af["arm_length"])[:, None] * np.stack(
            [np.cos(head), np.sin(head)], -1
        )
        fp = footprint(airframe, theta)
        # 1e-5 m: the payload's geometry is rounded to 0.01 mm (5 decimals)
        np.testing.assert_allclose(motor, np.asarray(fp.disc_center)[:, :2], atol=2e-5)
        np.testing.assert_allclose(af["plane_z"], np.asarray(fp.disc_center)[:, 2], atol=1e-5)
        np.testing.assert_allclose(af["rotor_radius"], np.asarray(fp.disc_radius), atol=1e-5)


def test_walls_are_cut_around_their_opening_which_is_kept():
    world = World(walls=[Wall(center_ned=(3.0, 0.0, -1.5), width=0.3, kind="vertical_slot")])
    payload = build_payload(make_result(), _af(), world)
    boxes = payload["world"]["boxes"]
    assert [b["label"] for b in boxes] == ["wall[0].left", "wall[0].right"]
    for b, side in zip(boxes, (-1, 1), strict=True):
        c, h = np.array(b["center"]), np.array(b["half"])
        # the opening edge is at +-0.15 m east of the centre; the drawn piece ends 1.5 m out
        # (WALL_VIEW) and spans 1.5 m up and down; 0.025 m: half the default thickness
        inner, outer = c[1] - side * h[1], c[1] + side * h[1]
        assert inner == pytest.approx(side * 0.15) and outer == pytest.approx(side * 1.5)
        assert h[2] == pytest.approx(1.5) and h[0] == pytest.approx(0.025)
        assert c[2] == pytest.approx(-1.5)


def _af():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_airframe("default")


def test_nan_samples_become_null_and_two_runs_share_a_page(tmp_path):
    bad = make_result()
    bad.data["pos_w"] = bad.data["pos_w"].copy()
    bad.data["pos_w"][-10:] = np.nan  # a run that diverged to NaN at its end
    rep = animate([make_result(), bad], tmp_path / "two.html", airframe=_af(), layout="side",
                  labels=["PD", "GPI-ADRC"])  # fmt: skip
    p = payload_from_html(tmp_path / "two.html")
    assert [r["label"] for r in p["runs"]] == ["PD", "GPI-ADRC"] and p["layout"] == "side"
    assert p["runs"][1]["pos_w"][-3:] == [None, None, None]
    assert rep.payload["runs"][0]["n"] == p["runs"][1]["n"]


def test_simresult_animate(tmp_path):
    res = make_result()
    rep = res.animate(tmp_path / "a.html", airframe=_af(), others=[make_result(h_shape=True)])
    assert len(payload_from_html(tmp_path / "a.html")["runs"]) == 2
    assert rep.path is not None and rep.path.stat().st_size > 0
    assert res.animate(airframe=_af()).path is None  # nothing written without a path


def test_bad_calls_say_what_to_do(tmp_path):
    res = make_result()
    with pytest.raises(ConfigError, match="airframe.*scenario=the Scenario"):
        res.animate(tmp_path / "x.html")
    with pytest.raises(ConfigError, match="load_scenario"):
        res.animate(tmp_path / "x.html", scenario="hover")
    with pytest.raises(ConfigError, match="fps"):
        res.animate(airframe=_af(), fps=0)
    with pytest.raises(ConfigError, match="layout"):
        res.animate(airframe=_af(), layout="grid")
    with pytest.raises(ConfigError, match=r"\.html, \.gif or \.mp4"):
        res.animate(tmp_path / "x.png", airframe=_af())


def test_gif_through_matplotlib(tmp_path):
    # 5 frames/s for 2 s: 11 frames, small, through matplotlib's Pillow writer
    res = make_result()
    path = res.animate(tmp_path / "a.gif", airframe=_af(), fps=5, size=(160, 120)).path
    from PIL import Image

    with Image.open(path) as im:
        assert im.n_frames == 11 and im.size == (160, 120)


def test_mp4_without_ffmpeg_names_the_fix(tmp_path, monkeypatch):
    import shutil

    monkeypatch.setattr(shutil, "which", lambda name: None)  # as on a machine without ffmpeg
    with pytest.raises(ConfigError, match="--animate.*install ffmpeg"):
        make_result().animate(tmp_path / "a.mp4", airframe=_af(), option="--animate")


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "hover"],
        ["gap", "gap-slot"],
        ["reproduce", "--quick"],
        ["montecarlo", "hover", "--runs", "2"],
    ],
)
def test_cli_refuses_a_bad_animation_file_before_running(argv, tmp_path, capsys):
    from morphquad.cli import build_parser, main

    args = build_parser().parse_args([*argv, "--out", str(tmp_path / "o"), "--animate", "a.html"])
    assert args.animate == "a.html"
    # exit 2 with the option and the fix, before anything is simulated (nothing in --out)
    assert main([*argv, "--out", str(tmp_path / "o"), "--animate", str(tmp_path / "a.png")]) == 2
    err = capsys.readouterr().err
    assert "--animate" in err and ".html, .gif or .mp4" in err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_montecarlo_worst_runs_order():
    # failed runs first, then the largest position RMSE; never-flown (invalid) runs left out
    from types import SimpleNamespace

    from morphquad.cli.montecarlo import worst_runs

    ok = np.array([True, True, False, True, False])
    invalid = np.array([False, False, False, False, True])
    rmse = np.array([0.1, 0.3, np.nan, 0.2, np.nan])
    study = SimpleNamespace(ok=ok, invalid=invalid, metrics={"pos_rmse": rmse})
    assert worst_runs(study, 3) == [2, 1, 3]


# compile-heavy (the README's test command stays under 5 min)
@pytest.mark.slow
def test_gap_command_animates_the_run_with_its_wall(tmp_path):
    from morphquad.cli import main
    from morphquad.results import load_result

    out, page = tmp_path / "out", tmp_path / "gap.html"
    assert main(["gap", "gap-slot", "--out", str(out), "--animate", str(page)]) == 0
    p = payload_from_html(page)
    res = load_result(out / "gap-slot.nc")
    run = p["runs"][0]
    # the wall's two pieces around the 300 mm slot 3 m north (src/morphquad/scenarios/gap-slot.toml)
    assert [b["label"] for b in p["world"]["boxes"]] == ["wall[0].left", "wall[0].right"]
    assert p["world"]["boxes"][0]["center"][0] == pytest.approx(3.0)
    # 30 frames/s of a 500 Hz log: every third frame is sample 50 m (0.1 s), exactly
    kept = np.arange(0, run["n"], 3)
    for name, dim in (("pos_w", 3), ("arm_angle", 4), ("pos_ref", 3)):
        np.testing.assert_allclose(
            _rows(run, name, dim)[kept], res[name][kept * 50 // 3], rtol=0, atol=_half_unit(name)
        )
    assert "clearance_min" in run  # the world's clearance is logged and plotted


# compile-heavy (the README's test command stays under 5 min)
@pytest.mark.slow
def test_montecarlo_command_animates_its_worst_runs(tmp_path):
    from importlib import resources

    import pandas as pd

    from morphquad.cli import main

    text = (resources.files("morphquad") / "scenarios" / "paper-external.toml").read_text()
    src = tmp_path / "ext.toml"
    src.write_text(text.replace("duration = 12.0", "duration = 0.3"))  # a short run: cheap
    out, page = tmp_path / "mc", tmp_path / "worst.html"
    argv = ["montecarlo", str(src), "--runs", "4", "--out", str(out), "--no-progress"]
    vary = ["--vary", "airframe.body_mass=scale_normal:0.1"]
    assert main([*argv, *vary, "--animate", str(page), "--animate-worst", "2"]) == 0
    # the expected pick from the study's own table: failed first, then the largest pos_rmse
    table = pd.read_csv(out / "metrics.csv", index_col="run")
    table["failed"] = table["status"] != "SUCCESS"
    picked = list(table.sort_values(["failed", "pos_rmse"], ascending=False).index[:2])
    p = payload_from_html(page)
    assert [r["label"].split(":")[0] for r in p["runs"]] == [f"run {i}" for i in picked]
    # 300 samples at 1 kHz (the last at 0.299 s): frames k / 30 s for k = 0..8
    assert p["layout"] == "side" and all(r["n"] == 9 for r in p["runs"])
