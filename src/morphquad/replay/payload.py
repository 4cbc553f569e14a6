"""The replay's data: a run's log decimated to a frame rate, rounded, as one JSON-ready dict.

Frames are the times ``t_k = k / fps`` (s) up to the run's last logged sample. At a frame that
falls on a logged sample (``k dt_log`` within 1e-9 of it; every frame when ``fps`` divides the
log rate ``1 / dt``) every value is the log's own value, rounded to :data:`PRECISION`; between
samples positions, arm angles, rotor speeds and the other signals are interpolated linearly and
the attitude quaternion by spherical linear interpolation (slerp) of the quaternions of the two
neighbouring samples (from the logged ZYX Euler angles, ``docs/conventions.md``).

Everything stays in the library's frames (NED world, FRD body, SI units): the viewer flips to
its own z-up frame (``docs/replay.md``). Each per-frame quantity is a flat list, frame after
frame (``pos_w``: ``x0, y0, z0, x1, ...``); :data:`FIELDS` gives the numbers per frame.

Nothing here imports :mod:`morphquad.results` or the simulator (a result is read through its
``t``, ``data``, ``status``, ``scenario``, ``meta`` and ``status_detail`` attributes), so that
``SimResult.animate`` can import this package without an import cycle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..config.validators import POSITIVE, check_number
from ..errors import ConfigError
from ..frames import quat_from_euler_np

__all__ = [
    "FIELDS",
    "FORMAT",
    "PRECISION",
    "WALL_VIEW",
    "build_payload",
    "decimate",
    "quat_from_euler_np",
    "slerp",
]

FORMAT = "morphquad-replay/1"
"""Name and version of the payload's layout (``payload["format"]``)."""

PRECISION: dict[str, int] = {
    "t": 4,
    "pos_w": 3,
    "quat_wb": 4,
    "arm_angle": 4,
    "rotor_speed": 0,
    "pos_ref": 3,
    "cog": 4,
    "d_ext": 2,
    "f_true": 2,
    "est_f": 2,
    "clearance_min": 4,
    "wind_w": 2,
    "pos_err": 4,
}
"""Decimal places kept of each quantity (``round(x, n)``): 0.1 ms, 1 mm, 1e-4 (quaternion,
about 0.01 deg), 1e-4 rad (0.006 deg), 1 rad/s, 1 mm, 0.1 mm (CoG), 0.01 rad/s^2, 0.1 mm
(clearance), 0.01 m/s (wind), 0.1 mm (position error)."""

FIELDS: dict[str, int] = {
    "pos_w": 3,
    "quat_wb": 4,
    "arm_angle": 4,
    "rotor_speed": 4,
    "pos_ref": 3,
    "cog": 3,
    "d_ext": 3,
    "f_true": 3,
    "est_f": 3,
    "clearance_min": 1,
    "wind_w": 3,
    "pos_err": 1,
}
"""Numbers per frame of each per-frame list of a run (those absent from the log are left out)."""

WALL_VIEW = 1.5
"""Half size (m) of the part of each wall drawn around its opening (lateral and vertical)."""

_EPS = 1e-9


def slerp(q0: np.ndarray, q1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions along the shorter arc.

    Args:
        q0: quaternions at ``s = 0``, shape (..., 4).
        q1: quaternions at ``s = 1``, shape (..., 4).
        s: fractions in [0, 1], shape (...).

    Returns:
        Unit quaternions, shape (..., 4); exactly ``q0`` where ``s == 0``.
    """
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    s = np.asarray(s, float)[..., None]
    dot = np.sum(q0 * q1, -1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_t = np.sin(theta)
    near = sin_t < 1e-9
    safe = np.where(near, 1.0, sin_t)
    a = np.where(near, 1.0 - s, np.sin((1.0 - s) * theta) / safe)
    b = np.where(near, s, np.sin(s * theta) / safe)
    q = a * q0 + b * q1
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(s == 0, q0, q)


def frame_times(t: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The frame times (s), the index of the log sample at or before each and the fraction.

    Args:
        t: the log's sample times (s), shape (T,), evenly spaced from 0.
        fps: frames per second.

    Returns:
        ``(times, index, fraction)``, each shape (F,): ``times[k] = k / fps`` up to ``t[-1]``;
        ``fraction`` is 0 exactly where a frame falls on a logged sample.
    """
    n = len(t)
    if n < 2:
        return np.zeros(min(n, 1)), np.zeros(min(n, 1), int), np.zeros(min(n, 1))
    dt = float(t[1] - t[0])
    count = int(math.floor(float(t[-1] - t[0]) * fps + _EPS)) + 1
    k = np.arange(count)
    u = k / (fps * dt)
    idx = np.floor(u + _EPS).astype(int)
    frac = u - idx
    frac = np.where(np.abs(frac) < _EPS * max(1.0, float(np.max(u))), 0.0, frac)
    idx = np.clip(idx, 0, n - 1)
    frac = np.where(idx >= n - 1, 0.0, np.clip(frac, 0.0, 1.0))
    times = np.where(frac == 0, t[idx], t[0] + k / fps)
    return times, idx, frac


def decimate(values: np.ndarray, index: np.ndarray, fraction: np.ndarray) -> np.ndarray:
    """Linear interpolation of a logged array at the frames (exact at the kept samples).

    Args:
        values: logged samples, time first, shape (T, ...).
        index: sample at or before each frame, shape (F,).
        fraction: position between sample ``index`` and the next, shape (F,).

    Returns:
        The values at the frames, shape (F, ...).
    """
    v = np.asarray(values, float)
    nxt = np.minimum(index + 1, len(v) - 1)
    f = fraction.reshape((-1,) + (1,) * (v.ndim - 1))
    between = v[index] * (1.0 - f) + v[nxt] * f
    out: np.ndarray = np.where(f == 0, v[index], between)
    return out


def _rounded(values: np.ndarray, digits: int) -> list[Any]:
    """A flat list of ``values`` rounded to ``digits`` places (ints for 0; None for NaN/inf)."""
    flat = np.round(np.asarray(values, float).ravel(), digits) + 0.0  # + 0.0: no "-0.0"
    out: list[Any] = flat.astype(int).tolist() if digits == 0 else flat.tolist()
    if np.all(np.isfinite(flat)):
        return out
    return [x if math.isfinite(y) else None for x, y in zip(out, flat.tolist(), strict=True)]


def _airframe_geometry(airframe: Any) -> dict[str, Any]:
    """What the viewer needs to draw the vehicle at any arm angles (FRD body frame, m).

    The numbers of :func:`morphquad.airframe.clearance.footprint` (motor ``i`` at
    ``hinge_b[i] + l_i u_i(theta_i)``, disc ``i`` in the plane ``hinge z + rotor_plane_offset``),
    read from the airframe's fields with numpy: no JAX dispatch, so that a page is written in
    milliseconds (tests/test_replay.py checks the drawn rotor centres against ``footprint``).
    """
    from ..airframe.model import HEADING0

    paper = getattr(airframe, "motor_offset", "l") == "paper"
    length = np.asarray(airframe.arm_cog_distance if paper else airframe.motor_distance, float)
    hinge = np.asarray(airframe.hinge_b, float)
    radius = np.broadcast_to(np.asarray(airframe.rotor_radius, float), (4,))
    plane = hinge[:, 2] + np.broadcast_to(np.asarray(airframe.rotor_plane_offset, float), (4,))
    r5 = lambda x: _rounded(x, 5)  # noqa: E731  (0.01 mm)
    return {
        "name": str(getattr(airframe, "name", "")),
        "hinge_b": r5(hinge),
        "arm_length": r5(np.broadcast_to(length, (4,))),
        "heading0": r5(np.asarray(HEADING0)),
        "rotor_radius": r5(radius),
        "plane_z": r5(plane),
        "arm_width": round(float(airframe.arm_width), 5),
        "body_center": r5(np.asarray(airframe.body_box_center, float)),
        "body_size": r5(np.asarray(airframe.body_box, float)),
        "rotor_speed_min": round(float(airframe.rotor_speed_min), 3),
        "rotor_speed_max": round(float(airframe.rotor_speed_max), 3),
    }


def world_geometry(world: Any, view: float = WALL_VIEW) -> dict[str, Any]:
    """The world's solids as oriented boxes (NED, m); walls cut to ``view`` m around the opening.

    Args:
        world: a :class:`morphquad.world.World`, or None.
        view: half size (m) of the drawn part of each wall, laterally and vertically.

    Returns:
        ``{"boxes": [{"label", "center", "axes", "half"}], "ground_z"}``: ``axes`` the box's
        axes as the columns of a rotation (row-major, 9 numbers), ``half`` its half sizes.
    """
    if world is None:
        return {"boxes": [], "ground_z": None}
    from ..world.shapes import pieces

    pc = pieces(world)
    centers, rots, halves = (np.asarray(a, float) for a in (pc.center, pc.rot, pc.half))
    boxes = []
    for j, label in enumerate(pc.labels):
        c, rot, h = centers[j], rots[j], halves[j].copy()
        if label.startswith("wall["):
            wall = world.walls[int(label[5 : label.index("]")])]
            local = rot.T @ (c - np.asarray(wall.center_ned, float))
            lo = np.maximum(local - h, [-np.inf, -view, -view])
            hi = np.minimum(local + h, [np.inf, view, view])
            if np.any(hi <= lo):
                continue
            local, h = (lo + hi) / 2, (hi - lo) / 2
            c = np.asarray(wall.center_ned, float) + rot @ local
        boxes.append(
            {
                "label": label,
                "center": _rounded(c, 4),
                "axes": _rounded(rot, 6),
                "half": _rounded(h, 4),
            }
        )
    ground = None if world.ground_z is None else round(float(world.ground_z), 4)
    return {"boxes": boxes, "ground_z": ground}


def _run_frames(result: Any, fps: float) -> dict[str, Any]:
    """The per-frame lists of one result (see :data:`FIELDS`)."""
    t = np.asarray(result.t, float)
    data = result.data
    times, idx, frac = frame_times(t, fps)
    out: dict[str, Any] = {"n": len(times), "t": _rounded(times, PRECISION["t"])}
    if len(t) == 0:
        return out
    quats = quat_from_euler_np(np.asarray(data["euler"], float))
    nxt = np.minimum(idx + 1, len(t) - 1)
    out["quat_wb"] = _rounded(slerp(quats[idx], quats[nxt], frac), PRECISION["quat_wb"])
    for name in FIELDS:
        if name in data and name != "quat_wb":
            out[name] = _rounded(decimate(np.asarray(data[name]), idx, frac), PRECISION[name])
    if "pos_ref" in data:
        err = np.linalg.norm(
            np.asarray(data["pos_w"], float) - np.asarray(data["pos_ref"]), axis=-1
        )
        out["pos_err"] = _rounded(decimate(err, idx, frac), PRECISION["pos_err"])
    return out


def _run_entry(result: Any, airframe: Any, label: str, fps: float) -> dict[str, Any]:
    """One run of the payload: label, status, vehicle geometry and frames."""
    missing = [k for k in ("pos_w", "euler", "arm_angle") if k not in result.data]
    if missing:
        raise ConfigError(
            "result",
            getattr(result, "scenario", "?"),
            "a run's full log (pos_w, euler, arm_angle, ...)",
            f"it has no {', '.join(missing)}; simulate the run again with its full log",
        )
    status = getattr(result, "status", None)
    meta = getattr(result, "meta", {}) or {}
    t = np.asarray(result.t, float)
    return {
        "label": label,
        "scenario": str(getattr(result, "scenario", "")),
        "status": getattr(status, "name", str(status)),
        "status_detail": str(getattr(result, "status_detail", "")),
        "controller": str(meta.get("attitude_controller", "")),
        "dt": float(t[1] - t[0]) if len(t) > 1 else float(meta.get("dt", 0.0)),
        "airframe": _airframe_geometry(airframe),
        **_run_frames(result, fps),
    }


def build_payload(
    results: Any | Sequence[Any],
    airframes: Any | Sequence[Any],
    world: Any = None,
    *,
    labels: Sequence[str] | None = None,
    fps: float = 30.0,
    layout: str = "overlay",
    title: str = "",
    wall_view: float = WALL_VIEW,
) -> dict[str, Any]:
    """The replay's JSON-ready payload of one or more runs.

    Args:
        results: a :class:`~morphquad.results.SimResult` or a sequence of them (full logs).
        airframes: the airframe that flew each run (one for all, or one per run).
        world: the world the runs flew in (a :class:`morphquad.world.World`), or None.
        labels: a label per run (default: scenario name and attitude controller).
        fps: frames per second (> 0); every frame is a logged sample where it divides the log
            rate.
        layout: ``"overlay"`` (all runs in one view) or ``"side"`` (one view per run, side by
            side).
        title: the page's title (default: the runs' scenario names).
        wall_view: half size (m) of the drawn part of each wall around its opening.

    Returns:
        ``{"format", "fps", "precision", "fields", "layout", "title", "world", "runs"}``;
        each run as :func:`_run_entry` (per-frame lists of :data:`FIELDS`).

    Raises:
        ConfigError: no run, a run without its full log, ``fps`` or ``wall_view`` not a
            positive number, an unknown ``layout``, or labels/airframes not one per run.
    """
    runs: list[Any] = list(results) if isinstance(results, list | tuple) else [results]
    if not runs:
        raise ConfigError("results", results, "at least one SimResult", "pass the run(s) to draw")
    fps = check_number(fps, "fps", POSITIVE, unit="frames/s")
    wall_view = check_number(wall_view, "wall_view", POSITIVE, unit="m")
    if layout not in ("overlay", "side"):
        raise ConfigError("layout", layout, "'overlay' or 'side'", "use one of the two")
    afs = list(airframes) if isinstance(airframes, list | tuple) else [airframes] * len(runs)
    if len(afs) != len(runs) or any(a is None for a in afs):
        raise ConfigError(
            "airframe", len(afs), f"the airframe of each of the {len(runs)} runs",
            "pass scenario=... (its airframe) or one airframe per run",
        )  # fmt: skip
    if labels is None:
        labels = [_default_label(r, i) for i, r in enumerate(runs)]
    if len(labels) != len(runs):
        raise ConfigError("labels", list(labels), f"{len(runs)} labels, one per run")
    return {
        "format": FORMAT,
        "fps": fps,
        "precision": dict(PRECISION),
        "fields": dict(FIELDS),
        "layout": layout,
        "title": title or " vs ".join(dict.fromkeys(str(r.scenario) for r in runs)),
        "world": world_geometry(world, wall_view),
        "runs": [
            _run_entry(r, a, str(lab), fps) for r, a, lab in zip(runs, afs, labels, strict=True)
        ],
    }


def _default_label(result: Any, i: int) -> str:
    """``"SCENARIO (CONTROLLER)"``, or ``"run i"``."""
    meta = getattr(result, "meta", {}) or {}
    ctrl = meta.get("attitude_controller", "")
    name = str(getattr(result, "scenario", f"run {i}"))
    return f"{name} ({ctrl})" if ctrl else name
