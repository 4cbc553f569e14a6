"""The ``rgb_array`` frame of MorphGap: top and side views drawn with matplotlib (Agg)."""

from __future__ import annotations

import numpy as np

from ..airframe import rotor_positions
from ..frames import quat_to_rotmat
from .core import MorphGapState
from .params import MorphGapParams

__all__ = ["render_frame"]


def render_frame(
    params: MorphGapParams,
    state: MorphGapState,
    trail: np.ndarray,
    size: tuple[int, int] = (480, 320),
) -> np.ndarray:
    """A frame of the episode, (H, W, 3) uint8.

    Left: top view (east right, north up); right: side view (north right, up up). The wall is
    grey with its opening, the CoG's trail blue, the rotors red, the goal a green circle.

    Args:
        params: the task.
        state: the (unbatched) state.
        trail: CoG positions so far (m, NED), (T, 3).
        size: width and height (pixels).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    ep = state.episode
    o, w, h = np.asarray(ep.opening), float(ep.width), float(ep.height)
    goal = np.asarray(ep.goal)
    s = state.sim.plant
    rot = np.asarray(quat_to_rotmat(s.quat_wb))
    rotors = (
        np.asarray(s.pos_w)[None]
        + np.asarray(rotor_positions(params.template.airframe, s.arm_angle)) @ rot.T
    )
    fig = Figure(figsize=(size[0] / 80, size[1] / 80), dpi=80)
    top, side = fig.subplots(1, 2)
    t = params.wall_thickness
    for ax, lat, sign, half in ((top, 1, 1.0, w / 2), (side, 2, -1.0, h / 2)):
        c = sign * o[lat]
        for lo, hi in ((c - 3.0, c - half), (c + half, c + 3.0)):
            ax.fill_between([lo, hi], o[0] - t / 2, o[0] + t / 2, color="0.5")
        ax.plot(sign * trail[:, lat], trail[:, 0], color="tab:blue", lw=1)
        ax.plot(sign * rotors[:, lat], rotors[:, 0], "o", color="tab:red", ms=3)
        ax.add_patch(
            Circle((sign * goal[lat], goal[0]), params.goal_radius, fill=False, color="tab:green")
        )
        ax.set_xlim(c - 1.0, c + 1.0)
        ax.set_ylim(-0.5, goal[0] + 0.5)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6)
    top.set_title("top: east (m) / north (m)", fontsize=7)
    side.set_title("side: up (m) / north (m)", fontsize=7)
    fig.tight_layout()
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    buf = np.asarray(canvas.buffer_rgba())
    return np.ascontiguousarray(buf[..., :3])
