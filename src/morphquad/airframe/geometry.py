"""Geometry and mass properties from the arm angles (paper Eq. 3-10).

Arm directions and rotor / arm CoG positions, the whole-vehicle mass, CoG and inertia
(:func:`mass_properties`), its time derivative (:func:`inertia_rate`) and the angular momentum
of the parts moving relative to the body (:func:`internal_angular_momentum`).
"""

from __future__ import annotations

from typing import Any, cast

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


def _checked_arm_angles(arm_angles: ArrayLike, dtype: Any = None) -> Array:
    theta = jnp.asarray(arm_angles, dtype=dtype)
    if theta.shape[-1:] != (4,):
        raise ConfigError(
            "arm_angles",
            tuple(theta.shape),
            "shape (..., 4): one angle per arm, in rad",
            "pass theta_1..theta_4 (e.g. jnp.deg2rad(jnp.array([45.0] * 4)) for the X shape)",
        )
    return theta


def arm_directions(arm_angles: ArrayLike) -> Array:
    """Unit arm directions ``u_i`` in the body frame, shape (..., 4, 3) (paper Eq. 3)."""
    theta = _checked_arm_angles(arm_angles)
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


def _rotated_arm_inertia(
    airframe: Airframe, arm_angles: Array, heading_cs: tuple[Array, Array] | None = None
) -> tuple[Array, Array, Array]:
    """``xx, yy, xy`` of each arm's ``Rz(a) diag(i1, i2, i3) Rz(a)^T`` (kg m^2), shape (..., 4).

    ``zz`` is ``i3``; the other entries are zero (the arm rotates about body z only).
    ``heading_cs``: cosine and sine of the arm headings, if already computed.
    """
    if airframe.arm_rotation != "paper" and heading_cs is not None:
        c, s = heading_cs
    else:
        angle = arm_angles if airframe.arm_rotation == "paper" else HEADING0 - arm_angles
        c, s = jnp.cos(angle), jnp.sin(angle)
    i1, i2 = airframe.arm_inertia[..., 0], airframe.arm_inertia[..., 1]
    return i1 * c * c + i2 * s * s, i1 * s * s + i2 * c * c, (i1 - i2) * c * s


def _arm_inertias(airframe: Airframe, arm_angles: Array) -> Array:
    """Arm inertias about their own CoG in body axes, shape (..., 4, 3, 3) (paper Eq. 9)."""
    xx, yy, xy = _rotated_arm_inertia(airframe, arm_angles)
    zero = jnp.zeros_like(xx)
    zz = jnp.broadcast_to(airframe.arm_inertia[..., 2], xx.shape)
    return jnp.stack(
        [
            jnp.stack([xx, xy, zero], -1),
            jnp.stack([xy, yy, zero], -1),
            jnp.stack([zero, zero, zz], -1),
        ],
        -2,
    )


def mass_properties(airframe: Airframe, arm_angles: ArrayLike) -> MassProperties:
    """Mass, CoG and inertia about the CoG for given arm angles (paper Eq. 6 and 10).

    Written out component by component (every term is an elementwise expression of the four
    arm angles, so XLA fuses it into a few vectorised loops; the tensor form with (4, 3, 3)
    intermediates dominated the run time). The parallel-axis sum is taken about the body
    origin and moved to the CoG once: ``J = sum_p [J_p + m_p (|r_p|^2 I - r_p r_p^T)]
    - M (|c|^2 I - c c^T)``, which equals ``sum_p [J_p + m_p (|d_p|^2 I - d_p d_p^T)]`` with
    ``d_p = r_p - c`` because ``sum_p m_p r_p = M c``. With ``inertia_model = "diagonal"`` the
    parallel-axis products of inertia are dropped (paper Eq. 10, C6).

    Args:
        airframe: the vehicle.
        arm_angles: ``theta_i`` (rad), shape (..., 4).

    Returns:
        :class:`MassProperties` with leading shape ``...``.
    """
    theta = _checked_arm_angles(arm_angles, airframe.body_mass.dtype)
    heading = jnp.asarray(HEADING0) - theta
    # Computed once and kept in memory: without the barrier XLA recomputes these sines and
    # cosines inside every fused kernel that uses them (dozens per step).
    ux, uy = jax.lax.optimization_barrier((jnp.cos(heading), jnp.sin(heading)))
    hx, hy, hz = (airframe.hinge_b[..., k] for k in range(3))
    dist = (
        airframe.arm_cog_distance if airframe.motor_offset == "paper" else airframe.motor_distance
    )
    l1 = airframe.arm_cog_distance
    ma, mm, mb = airframe.arm_mass, airframe.motor_mass, airframe.body_mass
    b = airframe.body_cog_b
    ax, ay = hx + l1 * ux, hy + l1 * uy  # arm CoGs (z = hz)
    mx, my = hx + dist * ux, hy + dist * uy  # motors (z = hz)
    m_total = airframe.total_mass

    def total(body: Array, arm: Array, motor: Array) -> Array:
        return body + jnp.sum(ma * arm + mm * motor, -1)

    sx = total(mb * b[..., 0], ax, mx)
    sy = total(mb * b[..., 1], ay, my)
    sz = total(mb * b[..., 2], hz, hz)
    cx, cy, cz = sx / m_total, sy / m_total, sz / m_total
    # second moments about the CoG: sum_p m_p a_p b_p - M c_a c_b
    pxx = total(mb * b[..., 0] ** 2, ax * ax, mx * mx) - m_total * cx * cx
    pyy = total(mb * b[..., 1] ** 2, ay * ay, my * my) - m_total * cy * cy
    pzz = total(mb * b[..., 2] ** 2, hz * hz, hz * hz) - m_total * cz * cz
    rxx, ryy, rxy = _rotated_arm_inertia(airframe, theta, (ux, uy))
    jb, mi = airframe.body_inertia, airframe.motor_inertia
    zz_own = jnp.sum(airframe.arm_inertia[..., 2] + mi[..., 2], -1)
    jxx = jb[..., 0, 0] + jnp.sum(rxx + mi[..., 0], -1) + pyy + pzz
    jyy = jb[..., 1, 1] + jnp.sum(ryy + mi[..., 1], -1) + pxx + pzz
    jzz = jb[..., 2, 2] + zz_own + pxx + pyy
    jxy = jb[..., 0, 1] + jnp.sum(rxy, -1)
    jxz, jyz = jb[..., 0, 2], jb[..., 1, 2]
    jyx, jzx, jzy = jb[..., 1, 0], jb[..., 2, 0], jb[..., 2, 1]
    if airframe.inertia_model != "diagonal":
        pxy = total(mb * b[..., 0] * b[..., 1], ax * ay, mx * my) - m_total * cx * cy
        pxz = total(mb * b[..., 0] * b[..., 2], ax * hz, mx * hz) - m_total * cx * cz
        pyz = total(mb * b[..., 1] * b[..., 2], ay * hz, my * hz) - m_total * cy * cz
        jxy, jxz, jyz = jxy - pxy, jxz - pxz, jyz - pyz
        jyx, jzx, jzy = jyx - pxy, jzx - pxz, jzy - pyz
    jyx = jyx + jnp.sum(rxy, -1)
    rows = [[jxx, jxy, jxz], [jyx, jyy, jyz], [jzx, jzy, jzz]]
    shape = jnp.broadcast_shapes(*(jnp.shape(x) for row in rows for x in row))
    inertia = jnp.stack(
        [jnp.stack([jnp.broadcast_to(x, shape) for x in row], -1) for row in rows], -2
    )
    cog = jnp.stack([jnp.broadcast_to(x, shape) for x in (cx, cy, cz)], -1)
    mass = jnp.broadcast_to(m_total, theta.shape[:-1])
    return MassProperties(mass=mass, cog=cog, inertia=inertia)


def inertia_rate(airframe: Airframe, arm_angles: ArrayLike, arm_rates: ArrayLike) -> Array:
    """Time derivative of the inertia about the CoG, ``dJ/dt`` (kg m^2/s), shape (..., 3, 3).

    Computed exactly by forward-mode autodiff along the arm rates (rad/s, shape (..., 4)).
    """
    theta = jnp.asarray(arm_angles, dtype=airframe.body_mass.dtype)
    rates = jnp.asarray(arm_rates, dtype=theta.dtype)
    _, dj = jax.jvp(lambda a: mass_properties(airframe, a).inertia, (theta,), (rates,))
    return cast("Array", dj)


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
