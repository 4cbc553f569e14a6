"""The replay page in a real headless browser (Chromium; marker ``browser``).

Chromium runs as a plain command (``--screenshot``, ``--dump-dom``): no driver, no browser
download. The page writes its state into ``<pre id="mq-status">`` (errors caught by the page,
the time, the camera, the projected rotor centres), which ``--dump-dom`` returns. Skipped with
the reason when no ``chromium`` is installed (``.ci/run`` installs the distribution's package).
"""

from __future__ import annotations

import html
import json
import math
import os
import re
import shutil
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest

from morphquad.airframe import load_airframe
from morphquad.airframe.clearance import footprint
from morphquad.frames import rotmat_from_euler
from morphquad.replay import animate
from test_replay import make_result

CHROMIUM = os.environ.get("MORPHQUAD_CHROMIUM") or shutil.which("chromium")
pytestmark = [
    pytest.mark.browser,
    # five Chromium starts of ~3-4 s each (the README's test command stays under 5 min)
    pytest.mark.slow,
    pytest.mark.skipif(
        CHROMIUM is None,
        reason="chromium not installed (apt-get install chromium; .ci/run does it): "
        "the replay's browser tests are skipped",
    ),
]

SIZE = (800, 600)
"""Screenshot and canvas size (px); the page's ``#size=`` fixes its canvas to it."""
RAMP = np.array([[49, 104, 212], [46, 170, 80], [220, 50, 47]], float)
"""The rotor-speed colour ramp of docs/replay.md (min, middle, max)."""


def _chromium(url: str, *extra: str) -> subprocess.CompletedProcess[str]:
    cmd = [
        str(CHROMIUM), "--headless", "--disable-gpu", "--no-sandbox", "--hide-scrollbars",
        "--force-device-scale-factor=1", f"--window-size={SIZE[0]},{SIZE[1]}",
        "--virtual-time-budget=3000", "--enable-logging=stderr", "--v=0", *extra, url,
    ]  # fmt: skip
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)


def open_page(url: str, png: Path) -> tuple[dict, str, np.ndarray]:
    """One Chromium run: the page's status element (JSON), Chromium's log and the screenshot.

    The screenshot is RGB 0..255, shape (H, W, 3).
    """
    import matplotlib.image as mpimg

    out = _chromium(url, "--dump-dom", f"--screenshot={png}")
    m = re.search(r'<pre id="mq-status"[^>]*>(.*?)</pre>', out.stdout, re.S)
    assert m is not None and m.group(1), f"no status written by the page:\n{out.stderr[-2000:]}"
    assert png.is_file(), out.stderr[-2000:]
    img = mpimg.imread(png)[..., :3]
    rgb = np.round(img * 255.0) if img.dtype != np.uint8 else img.astype(float)
    return json.loads(html.unescape(m.group(1))), out.stderr, rgb


@pytest.fixture(scope="module")
def airframe():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the reference vehicle's known propeller overlap warning
        return load_airframe("default")


@pytest.fixture(scope="module")
def h_run():
    return make_result(dt=0.002, duration=2.0, h_shape=True)


@pytest.fixture(scope="module")
def page(tmp_path_factory, h_run, airframe):
    path = tmp_path_factory.mktemp("replay") / "h.html"
    animate(h_run, path, airframe=airframe, fps=25)
    return path


def _url(path: Path, **hash_: object) -> str:
    return path.as_uri() + "#" + "&".join(f"{k}={v}" for k, v in hash_.items())


def test_page_loads_without_console_error_and_draws(page, tmp_path):
    status, log, img = open_page(_url(page, t=1, paused=1), tmp_path / "ui.png")
    assert status["ready"] is True and status["errors"] == []
    # Chromium's log carries the page's uncaught exceptions and console errors
    assert "Uncaught" not in log and not re.search(r"CONSOLE.*(Error|error)", log)
    x0, y0, w, h = (int(v) for v in status["canvas"])
    view = img[y0 : y0 + h, x0 : x0 + w]
    # non-blank: the 3-D view holds far more than its background colour (grid, paths, vehicle)
    colours = np.unique(view.reshape(-1, 3), axis=0)
    assert len(colours) > 50 and float(np.std(view)) > 5.0


TOP = {"ui": 0, "size": f"{SIZE[0]}x{SIZE[1]}", "view": "top", "dist": 1.2, "fov": 45, "follow": 0}


def test_frames_at_two_times_differ_where_the_vehicle_moved(page, tmp_path):
    # a fixed camera above the middle of the path (0.5 m north at 1 s)
    cam = {**TOP, "dist": 2.5, "target": "0.5,0,-1.1"}
    sa, _, a = open_page(_url(page, t=0.2, paused=1, **cam), tmp_path / "a.png")
    sb, _, b = open_page(_url(page, t=1.8, paused=1, **cam), tmp_path / "b.png")
    moved = np.array(sb["rotors"][0]) - np.array(sa["rotors"][0])
    # the vehicle moved 0.8 m north: about 0.8 * F / 2.5 px up the screen (F = 300 / tan 22.5)
    expected = 0.8 * (SIZE[1] / 2 / math.tan(math.radians(22.5))) / (2.5 - 0.0)
    assert np.all(moved[:, 1] < -0.5 * expected)
    diff = np.any(np.abs(a - b) > 30, axis=-1)
    for pa, pb in zip(sa["rotors"][0], sb["rotors"][0], strict=True):
        for x, y in (pa, pb):  # the images differ around each rotor, where it was and where it is
            assert diff[int(y) - 3 : int(y) + 4, int(x) - 3 : int(x) + 4].any()


def _camera_pixels(points_ned, target_ned, az, el, dist, fov, size):
    """docs/replay.md, "Camera": the page's projection written out again (NED points -> px)."""
    flip = np.array([1.0, -1.0, -1.0])
    a, e = math.radians(az), math.radians(el)
    b = np.array([math.cos(e) * math.cos(a), -math.cos(e) * math.sin(a), math.sin(e)])
    eye = flip * np.asarray(target_ned) + dist * b
    f, r = -b, np.array([math.sin(a), math.cos(a), 0.0])
    u = np.cross(r, f)
    F = size[1] / 2 / math.tan(math.radians(fov) / 2)
    d = flip * np.asarray(points_ned) - eye
    z = d @ f
    return np.stack([size[0] / 2 + F * (d @ r) / z, size[1] / 2 - F * (d @ u) / z], -1)


def _rotor_centres(run, airframe, k, arm_deg=None):
    """Rotor centres (NED, m) at log sample ``k`` from the log and footprint()."""
    theta = run["arm_angle"][k] if arm_deg is None else np.deg2rad(arm_deg)
    disc_b = np.asarray(footprint(airframe, theta).disc_center)
    R = np.asarray(rotmat_from_euler(run["euler"][k]))
    origin = run["pos_w"][k] - R @ run["cog"][k]
    return origin + disc_b @ R.T


def _ramp(s):
    j, u = (0, s / 0.5) if s < 0.5 else (1, (s - 0.5) / 0.5)
    return np.round(RAMP[j] + (RAMP[j + 1] - RAMP[j]) * u)


def test_screenshot_of_the_h_shape_shows_the_rotors_where_the_log_says(
    page, h_run, airframe, tmp_path
):
    k = 500  # log sample 500 = 1.0 s, frame 25 at 25 frames/s (a kept sample)
    target = h_run["pos_w"][k]
    cam = {**TOP, "target": ",".join(f"{v:.6f}" for v in target)}
    url = _url(page, t=1.0, paused=1, **cam)
    status, _, img = open_page(url, tmp_path / "h.png")
    px = _camera_pixels(_rotor_centres(h_run, airframe, k), target, 180, 90, 1.2, 45, SIZE)
    # the page's own projection agrees with the one computed here from the log: 1.5 px covers
    # the payload's rounding (1 mm, 1e-4 in the quaternion) at 250 px per 0.1 m
    np.testing.assert_allclose(np.array(status["rotors"][0]), px, atol=1.5)
    lo, hi = float(airframe.rotor_speed_min), float(airframe.rotor_speed_max)
    x_shape = _camera_pixels(
        _rotor_centres(h_run, airframe, k, [45.0] * 4), target, 180, 90, 1.2, 45, SIZE
    )
    for i, (x, y) in enumerate(px):
        # the hub at the rotor centre has the rotor-speed colour of the logged speed
        want = _ramp((h_run["rotor_speed"][k, i] - lo) / (hi - lo))
        patch = img[int(round(y)) - 1 : int(round(y)) + 2, int(round(x)) - 1 : int(round(x)) + 2]
        # 12 of 255: the logged speed is rounded to 1 rad/s and the hub's edge is antialiased
        np.testing.assert_allclose(patch.reshape(-1, 3).mean(0), want, atol=12)
        # where the X shape would put this rotor, there is no hub of that colour: the arms are
        # folded as logged (H), not drawn at a default shape
        xx, yy = (int(round(v)) for v in x_shape[i])
        assert np.abs(img[yy, xx] - want).max() > 30


def test_two_runs_side_by_side_with_a_wall(tmp_path, airframe):
    from morphquad.world import Wall, World

    world = World(walls=[Wall(center_ned=(0.6, 0.0, -1.0), width=0.5, kind="vertical_slot")])
    path = tmp_path / "two.html"
    runs = [make_result(), make_result(h_shape=True)]
    animate(runs, path, airframe=airframe, world=world, layout="side", labels=["A", "B"])
    status, log, img = open_page(_url(path, t=1.5, paused=1), tmp_path / "two.png")
    assert status["errors"] == [] and "Uncaught" not in log
    x0, _, w, _ = status["canvas"]
    # side by side: each run's rotors in its own half of the view
    assert all(x0 <= x < x0 + w / 2 for x, _ in status["rotors"][0])
    assert all(x0 + w / 2 <= x < x0 + w for x, _ in status["rotors"][1])
