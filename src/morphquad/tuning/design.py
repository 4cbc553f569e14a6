"""Loop figures of a design over the morph envelope: the constraints and the noise penalty.

The figures come from :func:`morphquad.analysis.analyze` (numpy, not differentiable): the
minimum disk margin over every analysed shape and axis (a shape whose loop is unstable counts
as a disk margin of 0) and the maximum noise-to-control gain ``max |K_y S|`` (rad/s^2 per rad).
The optimiser checks them at each candidate iterate and backtracks when a bound is violated;
the noise penalty's gradient, when it is weighted, is a central difference in log-space.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from ..analysis import analyze, envelope_shapes
from ..errors import MorphquadError
from ..sim import Scenario
from .params import TuneParam, design_scenario

__all__ = ["DesignFigures", "design_figures"]


@dataclasses.dataclass(frozen=True)
class DesignFigures:
    """Loop figures of one design over the analysed shapes and axes.

    Attributes:
        disk_margin: the least disk margin (0 where a loop is unstable or cannot be built).
        noise_gain: the largest noise-to-control gain (rad/s^2 per rad; inf if unbuildable).
        stable: every analysed loop stable.
        axis_disk_margin: the least disk margin of each analysed axis over the shapes (roll,
            pitch, yaw); empty where the design cannot be built.
        axis_noise_gain: the largest noise-to-control gain of each axis (rad/s^2 per rad).

    The per-axis figures are the tuner's constraints: each axis's loop depends only on that
    axis's gains, so one constraint per axis is smooth where the overall minimum is not (at
    equal gains the three axes tie, and a minimum of tied figures has no derivative).
    """

    disk_margin: float
    noise_gain: float
    stable: bool
    axis_disk_margin: tuple[float, ...] = ()
    axis_noise_gain: tuple[float, ...] = ()


def design_figures(
    scenario: Scenario,
    params: Sequence[TuneParam],
    values: Sequence[float] | np.ndarray,
    shapes: np.ndarray | None = None,
    n: int = 11,
) -> DesignFigures:
    """The figures of the design ``values`` (units of the paths) at the envelope's shapes.

    Args:
        scenario: the nominal scenario.
        params: the tuned parameters.
        values: their values.
        shapes: arm angles (rad), ``(N, 4)``; None: ``n`` shapes along the morph schedule.
        n: shapes along the schedule when ``shapes`` is None.

    Returns:
        The :class:`DesignFigures`; a design whose observer cannot be built (the discrete
        design check fails) gets disk margin 0 and noise gain inf.
    """
    try:
        sc = design_scenario(scenario, params, values)
        arms = envelope_shapes(scenario, n) if shapes is None else shapes
        env = analyze(sc, arm_angles=arms)
    except MorphquadError:
        return DesignFigures(0.0, float("inf"), False)
    stable = env.field("stable").astype(bool)
    dm = np.where(stable, env.field("disk_margin"), 0.0)
    noise = env.field("noise_to_control")
    return DesignFigures(
        float(np.min(dm)),
        float(np.max(noise)),
        bool(np.all(stable)),
        tuple(float(x) for x in np.min(dm, axis=0)),
        tuple(float(x) for x in np.max(noise, axis=0)),
    )
