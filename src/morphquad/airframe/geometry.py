"""Geometry and mass properties from the arm angles (paper Eq. 3-10).

Arm directions and rotor / arm CoG positions, the whole-vehicle mass, CoG and inertia
(:func:`mass_properties`), its time derivative (:func:`inertia_rate`) and the angular momentum
of the parts moving relative to the body (:func:`internal_angular_momentum`).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from ..errors import ConfigError
from .model import HEADING0, Airframe

__all__ = [
    "MassProperties",
    "arm_cog_positions",
    "arm_directions",
    "inertia_rate",
    "internal_angular_momentum",
    "mass_properties",
    "rotor_positions",
]


class MassProperties(eqx.Module):
    """Mass properties of the whole vehicle for given arm angles.

    Attributes:
        mass: total mass (kg), shape (...).
        cog: centre of gravity in the body frame (m), shape (..., 3).
        inertia: inertia tensor about the CoG, body axes (kg m^2), shape (..., 3, 3).
    """

    mass: Array
    cog: Array
    inertia: Array


def arm_directions(arm_angles: ArrayLike) -> Array:
    """Unit arm directions ``u_i`` in the body frame, shape (..., 4, 3) (paper Eq. 3)."""
    theta = jnp.asarray(arm_angles)
    if theta.shape[-1:] != (4,):
        raise ConfigError(
            "arm_angles",
            tuple(theta.shape),
            "shape (..., 4): one angle per arm, in rad",
            "pass theta_1..theta_4 (e.g. jnp.deg2rad(jnp.array([45.0] * 4)) for the X shape)",
        )
    heading = jnp.asarray(HEADING0) - theta
    return jnp.stack([jnp.cos(heading), jnp.sin(heading), jnp.zeros_like(heading)], -1)


def rotor_positions(airframe: Airframe, arm_angles: ArrayLike) -> Array:
    """Rotor (motor) positions in the body frame (m), shape (..., 4, 3) (paper Eq. 3).

    Args:
        airframe: the vehicle.
        arm_angles: ``theta_i`` (rad), shape (..., 4).
    """
    dist = (
        airframe.arm_cog_distance if airframe.motor_offset == "paper" else airframe.motor_distance
    )
    return airframe.hinge_b + dist[..., None] * arm_directions(arm_angles)


def arm_cog_positions(airframe: Airframe, arm_angles: ArrayLike) -> Array:
    """Arm CoG positions in the body frame (m), shape (..., 4, 3) (paper Eq. 4)."""
    return airframe.hinge_b + airframe.arm_cog_distance[..., None] * arm_directions(arm_angles)


def _arm_inertias(airframe: Airframe, arm_angles: Array) -> Array:
    """Arm inertias about their own CoG in body axes, shape (..., 4, 3, 3) (paper Eq. 9)."""
    angle = arm_angles if airframe.arm_rotation == "paper" else jnp.asarray(HEADING0) - arm_angles
    # Rz(a) diag(i1, i2, i3) Rz(a)^T written out (elementwise, so XLA fuses it; two batched
    # 3x3 matrix products per call were separate kernels in every simulation step).
    c, s = jnp.cos(angle), jnp.sin(angle)
    i1, i2, i3 = (airframe.arm_inertia[..., k] for k in range(3))
    xx = i1 * c * c + i2 * s * s
    yy = i1 * s * s + i2 * c * c
    xy = (i1 - i2) * c * s
    zero = jnp.zeros_like(xx)
    zz = jnp.broadcast_to(i3, xx.shape)
    return jnp.stack(
        [
            jnp.stack([xx, xy, zero], -1),
            jnp.stack([xy, yy, zero], -1),
            jnp.stack([zero, zero, zz], -1),
        ],
        -2,
    )


def _parallel_axis(mass: Array, d: Array, diagonal: bool) -> Array:
    """Steiner term ``m (|d|^2 I - d d^T)`` (kg m^2) for offsets ``d`` (..., 3)."""
    full = mass[..., None, None] * (
        jnp.sum(d * d, -1)[..., None, None] * jnp.eye(3) - d[..., :, None] * d[..., None, :]
    )
    if diagonal:
        return full * jnp.eye(3)
    return full


def mass_properties(airframe: Airframe, arm_angles: ArrayLike) -> MassProperties:
    """Mass, CoG and inertia about the CoG for given arm angles (paper Eq. 6 and 10).

    Args:
        airframe: the vehicle.
        arm_angles: ``theta_i`` (rad), shape (..., 4).

    Returns:
        :class:`MassProperties` with leading shape ``...``.
    """
    theta = jnp.asarray(arm_angles, dtype=airframe.body_mass.dtype)
    r_motor = rotor_positions(airframe, theta)
    r_arm = arm_cog_positions(airframe, theta)
    m_total = airframe.total_mass
    first_moment = (
        airframe.body_mass * airframe.body_cog_b
        + jnp.sum(airframe.arm_mass[..., None] * r_arm, -2)
        + jnp.sum(airframe.motor_mass[..., None] * r_motor, -2)
    )
    cog = first_moment / m_total
    diagonal = airframe.inertia_model == "diagonal"
    cog_b = cog[..., None, :]
    inertia = (
        airframe.body_inertia
        + _parallel_axis(airframe.body_mass, airframe.body_cog_b - cog, diagonal)
        + jnp.sum(_arm_inertias(airframe, theta), -3)
        + jnp.sum(_parallel_axis(airframe.arm_mass, r_arm - cog_b, diagonal), -3)
        + jnp.sum(airframe.motor_inertia[..., :, :, None] * jnp.eye(3), -3)
        + jnp.sum(_parallel_axis(airframe.motor_mass, r_motor - cog_b, diagonal), -3)
    )
    mass = jnp.broadcast_to(m_total, theta.shape[:-1])
    return MassProperties(mass=mass, cog=cog, inertia=inertia)


def inertia_rate(airframe: Airframe, arm_angles: ArrayLike, arm_rates: ArrayLike) -> Array:
    """Time derivative of the inertia about the CoG, ``dJ/dt`` (kg m^2/s), shape (..., 3, 3).

    Computed exactly by forward-mode autodiff along the arm rates (rad/s, shape (..., 4)).
    """
    theta = jnp.asarray(arm_angles, dtype=airframe.body_mass.dtype)
    rates = jnp.asarray(arm_rates, dtype=theta.dtype)
    _, dj = jax.jvp(lambda a: mass_properties(airframe, a).inertia, (theta,), (rates,))
    return dj


def internal_angular_momentum(
    airframe: Airframe, arm_angles: ArrayLike, arm_rates: ArrayLike
) -> Array:
    """Angular momentum of the arms and motors moving relative to the body (N m s), shape (..., 3).

    About the CoG, body axes: ``sum m_p d_p x d_p' + sum J_arm,i (-theta_i') e_z``, where
    ``d_p`` is each part's offset from the CoG. The motors translate with the arm but keep
    body-parallel axes (paper Eq. 8), so only their translation counts.
    """
    theta = jnp.asarray(arm_angles, dtype=airframe.body_mass.dtype)
    rates = jnp.asarray(arm_rates, dtype=theta.dtype)

    def offsets(a: Array) -> tuple[Array, Array]:
        cog = mass_properties(airframe, a).cog[..., None, :]
        return arm_cog_positions(airframe, a) - cog, rotor_positions(airframe, a) - cog

    (d_arm, d_mot), (v_arm, v_mot) = jax.jvp(offsets, (theta,), (rates,))
    h = jnp.sum(airframe.arm_mass[..., None] * jnp.cross(d_arm, v_arm), -2)
    h = h + jnp.sum(airframe.motor_mass[..., None] * jnp.cross(d_mot, v_mot), -2)
    spin = jnp.stack([jnp.zeros_like(rates), jnp.zeros_like(rates), -rates], -1)
    h_arm_spin = jnp.einsum("...ijk,...ik->...j", _arm_inertias(airframe, theta), spin)
    return h + h_arm_spin
