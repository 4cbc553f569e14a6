"""Frames, quaternions and rotations.

Conventions (see ``docs/conventions.md``):

* World frame NED (x north, y east, z down); body frame FRD (x forward, y right, z down).
* Quaternions are scalar first, ``q = [w, x, y, z]``, unit norm. ``quat_wb`` rotates body
  vectors into the world frame: ``v_w = R(quat_wb) @ v_b``.
* Euler angles are ZYX (yaw psi, then pitch theta, then roll phi): ``R = Rz(psi) Ry(theta) Rx(phi)``,
  returned in the order ``[roll, pitch, yaw]`` (rad).

All functions are pure, accept leading batch axes ``...`` and are jit-, vmap- and grad-able.
"""

from __future__ import annotations

from typing import Any, cast

import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike


def quat_to_rotmat(quat_wb: ArrayLike) -> Array:
    """Rotation matrix of a unit quaternion.

    Args:
        quat_wb: quaternion ``[w, x, y, z]``, shape (..., 4).

    Returns:
        ``R_wb``, shape (..., 3, 3), mapping body vectors to world vectors.
    """
    q = jnp.asarray(quat_wb)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r00 = 1 - 2 * (y * y + z * z)
    r01 = 2 * (x * y - w * z)
    r02 = 2 * (x * z + w * y)
    r10 = 2 * (x * y + w * z)
    r11 = 1 - 2 * (x * x + z * z)
    r12 = 2 * (y * z - w * x)
    r20 = 2 * (x * z - w * y)
    r21 = 2 * (y * z + w * x)
    r22 = 1 - 2 * (x * x + y * y)
    rows = [jnp.stack([r00, r01, r02], -1), jnp.stack([r10, r11, r12], -1)]
    rows.append(jnp.stack([r20, r21, r22], -1))
    return jnp.stack(rows, -2)


def quat_multiply(p: ArrayLike, q: ArrayLike) -> Array:
    """Hamilton product ``p * q`` of scalar-first quaternions, shape (..., 4)."""
    p = jnp.asarray(p)
    q = jnp.asarray(q)
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return jnp.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        -1,
    )


def quat_derivative(quat_wb: ArrayLike, omega_b: ArrayLike) -> Array:
    """Time derivative of ``quat_wb`` for body angular velocity ``omega_b`` (rad/s).

    ``q' = 1/2 q * [0, omega_b]``; shape (..., 4), unit 1/s.
    """
    omega_b = jnp.asarray(omega_b)
    zero = jnp.zeros(omega_b.shape[:-1] + (1,), omega_b.dtype)
    return 0.5 * quat_multiply(quat_wb, jnp.concatenate([zero, omega_b], -1))


def quat_normalize(quat: ArrayLike) -> Array:
    """Return the unit quaternion along ``quat``, shape (..., 4)."""
    q = jnp.asarray(quat)
    return cast("Array", q / jnp.linalg.norm(q, axis=-1, keepdims=True))


def _quat_from_euler(e: Any, xp: Any) -> Any:
    """The formula of :func:`quat_from_euler` with the array module ``xp`` (jnp or numpy)."""
    cr, sr = xp.cos(e[..., 0] / 2), xp.sin(e[..., 0] / 2)
    cp, sp = xp.cos(e[..., 1] / 2), xp.sin(e[..., 1] / 2)
    cy, sy = xp.cos(e[..., 2] / 2), xp.sin(e[..., 2] / 2)
    return xp.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        -1,
    )


def quat_from_euler(euler: ArrayLike) -> Array:
    """Quaternion ``quat_wb`` of ZYX Euler angles ``[roll, pitch, yaw]`` (rad), shape (..., 3)."""
    return cast(Array, _quat_from_euler(jnp.asarray(euler), jnp))


def quat_from_euler_np(euler: np.ndarray) -> np.ndarray:
    """:func:`quat_from_euler` in numpy (float64, no JAX dispatch), (..., 3) -> (..., 4)."""
    return cast(np.ndarray, _quat_from_euler(np.asarray(euler, float), np))


def euler_from_quat(quat_wb: ArrayLike) -> Array:
    """ZYX Euler angles ``[roll, pitch, yaw]`` (rad) of ``quat_wb``, shape (..., 3).

    Pitch is clipped to [-pi/2, pi/2]; yaw and roll lie in (-pi, pi].
    """
    q = jnp.asarray(quat_wb)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = jnp.arcsin(jnp.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return jnp.stack([roll, pitch, yaw], -1)


def rotmat_from_euler(euler: ArrayLike) -> Array:
    """``R = Rz(yaw) Ry(pitch) Rx(roll)`` for ``euler = [roll, pitch, yaw]`` (rad), shape (..., 3, 3)."""
    return quat_to_rotmat(quat_from_euler(euler))


def euler_rate_matrix(euler: ArrayLike) -> Array:
    """Matrix ``W`` with ``d/dt [roll, pitch, yaw] = W @ omega_b`` (ZYX Euler angles).

    Args:
        euler: ``[roll, pitch, yaw]`` (rad), shape (..., 3). Singular at pitch = +-pi/2.

    Returns:
        ``W``, shape (..., 3, 3), dimensionless.
    """
    e = jnp.asarray(euler)
    sr, cr = jnp.sin(e[..., 0]), jnp.cos(e[..., 0])
    tp, cp = jnp.tan(e[..., 1]), jnp.cos(e[..., 1])
    one = jnp.ones_like(sr)
    zero = jnp.zeros_like(sr)
    return jnp.stack(
        [
            jnp.stack([one, sr * tp, cr * tp], -1),
            jnp.stack([zero, cr, -sr], -1),
            jnp.stack([zero, sr / cp, cr / cp], -1),
        ],
        -2,
    )


def euler_rate_matrix_inv(euler: ArrayLike) -> Array:
    """Inverse of :func:`euler_rate_matrix`: ``omega_b = W^-1 @ d/dt [roll, pitch, yaw]``."""
    e = jnp.asarray(euler)
    sr, cr = jnp.sin(e[..., 0]), jnp.cos(e[..., 0])
    sp, cp = jnp.sin(e[..., 1]), jnp.cos(e[..., 1])
    one = jnp.ones_like(sr)
    zero = jnp.zeros_like(sr)
    return jnp.stack(
        [
            jnp.stack([one, zero, -sp], -1),
            jnp.stack([zero, cr, sr * cp], -1),
            jnp.stack([zero, -sr, cr * cp], -1),
        ],
        -2,
    )


def euler_rate_matrix_inv_from_quat(quat_wb: ArrayLike) -> Array:
    """:func:`euler_rate_matrix_inv` at the ZYX Euler angles of a unit quaternion, without trig.

    With ``R = R(quat_wb)``: ``sin(pitch) = -R[2, 0]``, ``cos(pitch) sin(roll) = R[2, 1]`` and
    ``cos(pitch) cos(roll) = R[2, 2]``. At pitch = +-pi/2 (roll undefined) roll is taken as 0.
    The plant evaluates this in every RK4 stage; the angle route cost seven transcendental
    functions there.
    """
    q = jnp.asarray(quat_wb)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r20 = 2 * (x * z - w * y)
    r21 = 2 * (y * z + w * x)
    r22 = 1 - 2 * (x * x + y * y)
    cp = jnp.sqrt(r21 * r21 + r22 * r22)
    ok = cp > 1e-12
    inv = 1.0 / jnp.where(ok, cp, 1.0)
    sr = jnp.where(ok, r21 * inv, 0.0)
    cr = jnp.where(ok, r22 * inv, 1.0)
    sp = jnp.clip(-r20, -1.0, 1.0)
    one, zero = jnp.ones_like(sr), jnp.zeros_like(sr)
    return jnp.stack(
        [
            jnp.stack([one, zero, -sp], -1),
            jnp.stack([zero, cr, r21], -1),
            jnp.stack([zero, -sr, r22], -1),
        ],
        -2,
    )


def rot_z(angle: ArrayLike) -> Array:
    """Rotation about z by ``angle`` (rad), shape (..., 3, 3)."""
    a = jnp.asarray(angle)
    c, s = jnp.cos(a), jnp.sin(a)
    one, zero = jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack(
        [
            jnp.stack([c, -s, zero], -1),
            jnp.stack([s, c, zero], -1),
            jnp.stack([zero, zero, one], -1),
        ],
        -2,
    )


def wrap_angle(angle: ArrayLike) -> Array:
    """Wrap an angle (rad) into [-pi, pi)."""
    a = jnp.asarray(angle)
    return (a + jnp.pi) % (2 * jnp.pi) - jnp.pi
