"""Types exchanged between components (the ground floor: imports nothing of morphquad).

The simulation loop measures the plant into a :class:`Measurement`, asks a reference
(:mod:`morphquad.references`) for a :class:`Reference`, and hands both to a controller
(:mod:`morphquad.controllers`). Keeping these types here lets each component depend on them
without depending on the others.
"""

from __future__ import annotations

import equinox as eqx
from jax import Array

__all__ = ["Measurement", "Reference"]


class Measurement(eqx.Module):
    """What the controller measures at one sample.

    Attributes:
        pos_w: position (m), NED, shape (..., 3). vel_w: velocity (m/s), NED, shape (..., 3).
        euler: roll, pitch, yaw (rad), shape (..., 3). euler_rate: their rates (rad/s).
        arm_angle: arm angles (rad) from the servo encoders, shape (..., 4).
    """

    pos_w: Array
    vel_w: Array
    euler: Array
    euler_rate: Array
    arm_angle: Array


class Reference(eqx.Module):
    """Set points at one sample: position, velocity, acceleration (NED, SI) and yaw (rad)."""

    pos_w: Array
    vel_w: Array
    acc_w: Array
    yaw: Array
