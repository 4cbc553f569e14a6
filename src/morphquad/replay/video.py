"""GIF and MP4 of a replay payload through matplotlib's animation writers (Pillow, ffmpeg).

The frames are drawn with the same camera, the same z-up viewer frame and the same parts as the
browser page (``docs/replay.md``), in 2-D with matplotlib's polygons (painter's order by depth):
ground grid, walls, reference and flown path, body, arms, propeller discs coloured by rotor
speed and the CoG. matplotlib is imported here only (the ``plot`` extra).
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError

__all__ = ["Camera", "write_video"]

_RAMP = np.array([[49, 104, 212], [46, 170, 80], [220, 50, 47]], float) / 255.0
_FLIP = np.array([1.0, -1.0, -1.0])


def ramp_color(s: float) -> np.ndarray:
    """The rotor-speed colour (RGB in [0, 1]) of a speed fraction ``s`` in [0, 1] (as the page)."""
    s = min(max(float(s), 0.0), 1.0)
    j, u = (0, s / 0.5) if s < 0.5 else (1, (s - 0.5) / 0.5)
    out: np.ndarray = np.round((_RAMP[j] + (_RAMP[j + 1] - _RAMP[j]) * u) * 255.0) / 255.0
    return out


class Camera:
    """The page's orbit camera (``docs/replay.md``, "Camera").

    Args:
        az: azimuth of the camera seen from the target, from north towards east (deg).
        el: elevation above the horizon (deg).
        dist: distance to the target (m).
        fov: vertical field of view (deg).
        width: image width (px).
        height: image height (px).
    """

    def __init__(self, az: float, el: float, dist: float, fov: float, width: int, height: int):
        a, e = math.radians(az), math.radians(el)
        self.b = np.array([math.cos(e) * math.cos(a), -math.cos(e) * math.sin(a), math.sin(e)])
        self.r = np.array([math.sin(a), math.cos(a), 0.0])
        self.f = -self.b
        self.u = np.cross(self.r, self.f)
        self.dist, self.width, self.height = dist, width, height
        self.F = (height / 2) / math.tan(math.radians(fov) / 2)

    def project(self, target_ned: np.ndarray, p_ned: np.ndarray) -> np.ndarray:
        """Pixel ``(x, y)`` (y down) and depth (m) of NED points, shape (..., 3) -> (..., 3)."""
        eye = _FLIP * np.asarray(target_ned, float) + self.dist * self.b
        d = _FLIP * np.asarray(p_ned, float) - eye
        z = d @ self.f
        zs = np.where(z > 0.02, z, np.nan)
        x = self.width / 2 + self.F * (d @ self.r) / zs
        y = self.height / 2 - self.F * (d @ self.u) / zs
        return np.stack([x, y, z], -1)


def _frame_state(run: dict[str, Any], i: int) -> dict[str, np.ndarray | None]:
    """Frame ``i`` of a payload run as arrays (None where absent or not finite)."""
    out: dict[str, np.ndarray | None] = {}
    for name, dim in (
        ("pos_w", 3),
        ("quat_wb", 4),
        ("arm_angle", 4),
        ("rotor_speed", 4),
        ("cog", 3),
    ):
        vals = run.get(name)
        row = None if vals is None else vals[i * dim : (i + 1) * dim]
        out[name] = None if row is None or any(v is None for v in row) else np.array(row, float)
    return out


def _rotmat(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def _vehicle_polys(run: dict[str, Any], i: int, cam: Camera, target: np.ndarray) -> list[Any]:
    """(depth, kind, xy points, colour) of the vehicle's arms, discs and CoG at frame ``i``."""
    st = _frame_state(run, i)
    if st["pos_w"] is None or st["quat_wb"] is None or st["arm_angle"] is None:
        return []
    af = run["airframe"]
    R = _rotmat(st["quat_wb"])
    cog = st["cog"] if st["cog"] is not None else np.zeros(3)
    origin = st["pos_w"] - R @ cog
    hinge = np.array(af["hinge_b"], float).reshape(4, 3)
    head = np.array(af["heading0"]) - st["arm_angle"]
    motor = hinge + np.array(af["arm_length"])[:, None] * np.stack(
        [np.cos(head), np.sin(head), np.zeros(4)], -1
    )
    lo, hi = af["rotor_speed_min"], af["rotor_speed_max"]
    items: list[Any] = []
    ang = np.linspace(0, 2 * np.pi, 33)
    for k in range(4):
        seg = cam.project(target, origin + (R @ np.stack([hinge[k], motor[k]]).T).T)
        items.append((float(np.mean(seg[:, 2])), "line", seg[:, :2], (0.13, 0.13, 0.13)))
        w = st["rotor_speed"][k] if st["rotor_speed"] is not None else lo
        col = ramp_color((w - lo) / max(hi - lo, 1e-9))
        r = af["rotor_radius"][k]
        rim = np.stack([motor[k, 0] + r * np.cos(ang), motor[k, 1] + r * np.sin(ang)], -1)
        rim_b = np.concatenate([rim, np.full((33, 1), af["plane_z"][k])], -1)
        pts = cam.project(target, origin + rim_b @ R.T)
        items.append((float(np.mean(pts[:, 2])) - 0.002, "disc", pts[:, :2], col))
    c = cam.project(target, st["pos_w"])
    items.append((float(c[2]) - 0.03, "cog", c[None, :2], (0.0, 0.0, 0.0)))
    return items


def _draw(ax: Any, payload: dict[str, Any], i: int, cam: Camera, follow: bool) -> None:
    """Frame ``i`` of every run into ``ax`` (pixel axes, y down)."""
    ax.clear()
    ax.set_xlim(0, cam.width)
    ax.set_ylim(cam.height, 0)
    ax.set_axis_off()
    run0 = payload["runs"][0]
    j0 = min(i, run0["n"] - 1)
    target = np.array(run0["pos_w"][3 * j0 : 3 * j0 + 3], float) if follow else _center(payload)
    items: list[Any] = []
    for b in payload["world"]["boxes"]:
        c, rot, h = np.array(b["center"]), np.array(b["axes"]).reshape(3, 3), np.array(b["half"])
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        pts = cam.project(target, c + (corners * h) @ rot.T)
        for face in (
            (0, 1, 3, 2),
            (4, 5, 7, 6),
            (0, 1, 5, 4),
            (2, 3, 7, 6),
            (0, 2, 6, 4),
            (1, 3, 7, 5),
        ):
            items.append(
                (float(np.mean(pts[list(face), 2])), "wall", pts[list(face), :2], (0.7, 0.63, 0.55))
            )
    for ri, run in enumerate(payload["runs"]):
        j = min(i, run["n"] - 1)
        path = cam.project(target, np.array(run["pos_w"][: 3 * (j + 1)], float).reshape(-1, 3))
        ax.plot(path[:, 0], path[:, 1], color=("k", "tab:blue", "tab:orange")[ri % 3], lw=1.2)
        items += _vehicle_polys(run, j, cam, target)
    for _, kind, pts, col in sorted(items, key=lambda it: -it[0]):
        if not np.all(np.isfinite(pts)):
            continue
        if kind == "line":
            ax.plot(pts[:, 0], pts[:, 1], color=col, lw=2.5)
        elif kind == "cog":
            ax.plot(pts[:, 0], pts[:, 1], "o", color=col, ms=5, mec="w")
        else:
            alpha = 0.5 if kind == "disc" else 0.6
            ax.fill(pts[:, 0], pts[:, 1], color=col, alpha=alpha, ec=col, lw=1)
    t = run0["t"][j0]
    ax.text(8, cam.height - 10, f"t = {t:.2f} s", fontsize=9)


def _center(payload: dict[str, Any]) -> np.ndarray:
    pts = np.concatenate([np.array(r["pos_w"], float).reshape(-1, 3) for r in payload["runs"]])
    return np.nanmean(pts, 0) if len(pts) else np.zeros(3)


def write_video(
    payload: dict[str, Any],
    path: str | Path,
    *,
    az: float = 210.0,
    el: float = 25.0,
    dist: float = 2.5,
    fov: float = 45.0,
    size: tuple[int, int] = (480, 320),
    follow: bool = True,
    option: str = "--animate",
) -> Path:
    """Write a ``.gif`` (Pillow) or ``.mp4`` (ffmpeg) of a payload, one image per frame.

    Args:
        payload: :func:`~morphquad.replay.payload.build_payload`'s dict.
        path: output file; the suffix chooses the writer.
        az: camera azimuth from north towards east (deg), as the page's ``az``.
        el: camera elevation (deg).
        dist: camera distance to the target (m).
        fov: vertical field of view (deg).
        size: image size (px).
        follow: the camera follows the first run's CoG (else it looks at the paths' centre).
        option: the option or argument named in errors (``--animate`` on the command line).

    Raises:
        ConfigError: another suffix, matplotlib missing, or its writer for the suffix missing
            (ffmpeg for ``.mp4``), with the fix.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ConfigError(option, str(path), "a file ending in .html, .gif or .mp4")
    try:
        import matplotlib

        matplotlib.use("Agg", force=True)
        import matplotlib.pyplot as plt
        from matplotlib import animation
    except ImportError:
        raise ConfigError(
            option,
            str(path),
            "matplotlib for .gif/.mp4",
            "pip install 'morphquad[plot]', or write .html",
        ) from None
    if suffix == ".mp4" and not (
        animation.writers.is_available("ffmpeg") and shutil.which("ffmpeg")
    ):
        raise ConfigError(
            option, str(path), "an .mp4 writer: matplotlib's ffmpeg writer needs the ffmpeg program",
            "install ffmpeg (e.g. apt-get install ffmpeg) or write .gif or .html instead",
        )  # fmt: skip
    fps = max(1, round(float(payload["fps"])))
    writer = (
        animation.PillowWriter(fps=fps) if suffix == ".gif" else animation.FFMpegWriter(fps=fps)
    )
    cam = Camera(az, el, dist, fov, *size)
    fig = plt.figure(figsize=(size[0] / 100, size[1] / 100), dpi=100)
    ax = fig.add_axes((0, 0, 1, 1))
    n = max(r["n"] for r in payload["runs"])
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with writer.saving(fig, str(path), dpi=100):
            for i in range(n):
                _draw(ax, payload, i, cam, follow)
                writer.grab_frame()
    finally:
        plt.close(fig)
    return path
