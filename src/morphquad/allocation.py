"""Control allocation: bounded allocation and saturation report.

The effectiveness matrix is geometry and lives with the airframe
(:func:`morphquad.airframe.effectiveness_matrix`, re-exported here). The wrench is
``F = [f, tau_x, tau_y, tau_z]``: total thrust ``f`` (N, along body -z) and the torques about
the current CoG (N m, FRD body axes). ``F = M(theta) Omega`` with
``Omega = [omega_1^2, ..., omega_4^2]`` ((rad/s)^2). Rows (docs/paper-notes.md C11):

* thrust: ``c_t eta_i``;
* ``tau_x = -c_t eta_i (y_i - y_cog)`` and ``tau_y = c_t eta_i (x_i - x_cog)`` from
  ``tau = (r_i - r_cog) x (-f_i e_3)`` (paper Eq. 13, signed coordinates);
* yaw: ``s_i c_m`` with ``s = [+1, -1, +1, -1]`` (paper Eq. 12).

The paper's Eq. 12 with unsigned distances and a fixed sign pattern is ``rows="paper"``.
"""

from __future__ import annotations

import abc
from typing import Literal, cast, final

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from .airframe import Airframe, effectiveness_matrix
from .airframe import require_airframe as _check_airframe
from .errors import AllocationError, ConfigError

__all__ = [
    "ALLOCATORS",
    "SINGULAR_TOL",
    "AbstractAllocator",
    "AllocationResult",
    "PrioritizedAllocator",
    "UnboundedAllocator",
    "allocator_from_name",
    "allocate",
    "effectiveness_matrix",
    "hover_speeds",
    "normalized_determinant",
]

SINGULAR_TOL = 1e-6
"""Threshold on the normalised determinant (2 for a square X of span ``L``) below which the
allocation matrix is reported singular."""


def _check_last_axis(x: Array, n: int, name: str, fn: str, what: str) -> None:
    if x.ndim == 0 or x.shape[-1] != n:
        raise ConfigError(
            f"{fn}: {name}",
            tuple(x.shape),
            f"shape (..., {n}): {what}",
            f"pass {n} values per case",
        )


def normalized_determinant(airframe: Airframe, matrix: ArrayLike) -> Array:
    """``det M`` scaled to be dimensionless: 2 for a square X of the vehicle's span, 0 when singular.

    ``det M = -2 c_t^3 c_m [(r1 - r3) x (r2 - r4)]``; dividing by ``c_t^3 c_m (2 L)^2`` with
    ``L`` = :attr:`Airframe.span` makes it a shape measure (0 = singular).
    """
    m = jnp.asarray(matrix)
    scale = airframe.thrust_coefficient**3 * airframe.torque_coefficient * (2 * airframe.span) ** 2
    det = _det_inv4(m)[0] if m.shape[-2:] == (4, 4) else jnp.linalg.det(m)
    return jnp.abs(det) / scale


def _det_inv4(m: Array) -> tuple[Array, Array]:
    """Determinant and inverse of 4x4 matrices (..., 4, 4) in closed form (2x2 minors).

    Much cheaper than LU (a LAPACK call per matrix) on CPU for a single small matrix; the
    inverse is ``inf``/``nan`` for a singular matrix (callers guard that case).
    """
    a = [[m[..., i, j] for j in range(4)] for i in range(4)]
    s0 = a[0][0] * a[1][1] - a[1][0] * a[0][1]
    s1 = a[0][0] * a[1][2] - a[1][0] * a[0][2]
    s2 = a[0][0] * a[1][3] - a[1][0] * a[0][3]
    s3 = a[0][1] * a[1][2] - a[1][1] * a[0][2]
    s4 = a[0][1] * a[1][3] - a[1][1] * a[0][3]
    s5 = a[0][2] * a[1][3] - a[1][2] * a[0][3]
    c5 = a[2][2] * a[3][3] - a[3][2] * a[2][3]
    c4 = a[2][1] * a[3][3] - a[3][1] * a[2][3]
    c3 = a[2][1] * a[3][2] - a[3][1] * a[2][2]
    c2 = a[2][0] * a[3][3] - a[3][0] * a[2][3]
    c1 = a[2][0] * a[3][2] - a[3][0] * a[2][2]
    c0 = a[2][0] * a[3][1] - a[3][0] * a[2][1]
    det = s0 * c5 - s1 * c4 + s2 * c3 + s3 * c2 - s4 * c1 + s5 * c0
    adj = [
        [
            a[1][1] * c5 - a[1][2] * c4 + a[1][3] * c3,
            -a[0][1] * c5 + a[0][2] * c4 - a[0][3] * c3,
            a[3][1] * s5 - a[3][2] * s4 + a[3][3] * s3,
            -a[2][1] * s5 + a[2][2] * s4 - a[2][3] * s3,
        ],
        [
            -a[1][0] * c5 + a[1][2] * c2 - a[1][3] * c1,
            a[0][0] * c5 - a[0][2] * c2 + a[0][3] * c1,
            -a[3][0] * s5 + a[3][2] * s2 - a[3][3] * s1,
            a[2][0] * s5 - a[2][2] * s2 + a[2][3] * s1,
        ],
        [
            a[1][0] * c4 - a[1][1] * c2 + a[1][3] * c0,
            -a[0][0] * c4 + a[0][1] * c2 - a[0][3] * c0,
            a[3][0] * s4 - a[3][1] * s2 + a[3][3] * s0,
            -a[2][0] * s4 + a[2][1] * s2 - a[2][3] * s0,
        ],
        [
            -a[1][0] * c3 + a[1][1] * c1 - a[1][2] * c0,
            a[0][0] * c3 - a[0][1] * c1 + a[0][2] * c0,
            -a[3][0] * s3 + a[3][1] * s1 - a[3][2] * s0,
            a[2][0] * s3 - a[2][1] * s1 + a[2][2] * s0,
        ],
    ]
    inv = jnp.stack([jnp.stack(row, -1) for row in adj], -2) / det[..., None, None]
    return det, inv


class AllocationResult(eqx.Module):
    """Result of :func:`allocate` (leading batch shape ``...``).

    Attributes:
        rotor_speed: rotor speed commands within limits (rad/s), shape (..., 4).
        achieved: wrench the commands produce, ``M @ omega^2``, shape (..., 4).
        requested: the requested wrench, shape (..., 4).
        saturated: rotors at a speed limit, shape (..., 4) bool.
        yaw_limited: the yaw torque was reduced to stay feasible, shape (...) bool.
        tilt_scale: factor (0 to 1) applied to the roll/pitch torques, shape (...).
        thrust_limited: even zero roll/pitch/yaw torque was infeasible: speeds clipped, shape (...).
        singular: the matrix is singular or ill-conditioned (rotor speeds are then hover-like
            equal speeds for the requested thrust, not an inverse), shape (...) bool.
        det_ratio: :func:`normalized_determinant`, shape (...).
        invalid_request: the requested wrench (or the matrix) holds NaN or infinite values;
            the rotor speeds are then NaN, shape (...) bool.
    """

    rotor_speed: Array
    achieved: Array
    requested: Array
    saturated: Array
    yaw_limited: Array
    tilt_scale: Array
    thrust_limited: Array
    singular: Array
    det_ratio: Array
    invalid_request: Array


def _feasible_interval(a: Array, c: Array, lo: Array, hi: Array) -> tuple[Array, Array]:
    """Interval of ``s`` with ``lo <= a + c s <= hi`` for every component (last axis)."""
    big = jnp.asarray(1e30, a.dtype)
    safe_c = jnp.where(jnp.abs(c) > 1e-300, c, 1.0)
    s1 = (lo - a) / safe_c
    s2 = (hi - a) / safe_c
    lower = jnp.where(
        jnp.abs(c) > 1e-300, jnp.minimum(s1, s2), jnp.where((a >= lo) & (a <= hi), -big, big)
    )
    upper = jnp.where(
        jnp.abs(c) > 1e-300, jnp.maximum(s1, s2), jnp.where((a >= lo) & (a <= hi), big, -big)
    )
    return jnp.max(lower, -1), jnp.min(upper, -1)


def _tilt_interval(a: Array, c: Array, y: Array, lo: Array, hi: Array) -> tuple[Array, Array]:
    """Interval of ``s`` for which SOME ``z`` gives ``lo <= a + c s + y z <= hi`` (last axis).

    Each rotor with ``y_i != 0`` bounds ``z`` between two lines in ``s`` with slope
    ``-c_i / y_i``; a ``z`` exists iff every lower line lies below every upper line, one linear
    inequality in ``s`` per pair of rotors. Rotors with ``y_i = 0`` bound ``s`` directly.
    """
    big = jnp.asarray(1e30, a.dtype)
    has_y = jnp.abs(y) > 1e-300
    safe_y = jnp.where(has_y, y, 1.0)
    p1 = (lo - a) / safe_y
    p2 = (hi - a) / safe_y
    pl = jnp.where(has_y, jnp.where(y > 0, p1, p2), -big)  # z >= pl + q s
    pu = jnp.where(has_y, jnp.where(y > 0, p2, p1), big)  # z <= pu + q s
    q = jnp.where(has_y, -c / safe_y, 0.0)
    k = q[..., :, None] - q[..., None, :]  # pair (i, j): k_ij s <= b_ij
    b = pu[..., None, :] - pl[..., :, None]
    safe_k = jnp.where(k != 0, k, 1.0)
    upper = jnp.min(jnp.where(k > 0, b / safe_k, big), (-2, -1))
    lower = jnp.max(jnp.where(k < 0, b / safe_k, -big), (-2, -1))
    upper = jnp.where(jnp.any((k == 0) & (b < 0), (-2, -1)), -big, upper)
    mid = 0.5 * (lo + hi)
    d_lo, d_hi = _feasible_interval(jnp.where(has_y, mid, a), jnp.where(has_y, 0.0, c), lo, hi)
    return jnp.maximum(lower, d_lo), jnp.minimum(upper, d_hi)


def _allocate_one(airframe: Airframe, m: Array, wrench: Array, strategy: str) -> AllocationResult:
    lo = airframe.rotor_speed_min**2
    hi = airframe.rotor_speed_max**2
    det_ratio = normalized_determinant(airframe, m)
    singular = det_ratio < SINGULAR_TOL
    m_safe = jnp.where(singular, jnp.eye(4, dtype=m.dtype), m)
    minv = _det_inv4(m_safe)[1]
    if strategy == "unbounded":
        omega_sq = jnp.maximum(minv @ wrench, 0.0)
        yaw_lim = jnp.asarray(False)
        scale = jnp.asarray(1.0, m.dtype)
        thrust_lim = jnp.asarray(False)
    else:
        # Priority: thrust, then roll/pitch, then yaw. Omega(s_t, s_z) is affine in the tilt
        # scale s_t (on tau_x, tau_y) and in tau_z, so each stage is a 1-D interval problem.
        base = minv[..., :, 0] * wrench[..., 0]
        tilt_dir = minv[..., :, 1] * wrench[..., 1] + minv[..., :, 2] * wrench[..., 2]
        yaw_dir = minv[..., :, 3]
        # largest tilt scale for which some yaw torque keeps every rotor within its limits
        t_lo, t_hi = _tilt_interval(base, tilt_dir, yaw_dir, lo, hi)
        tilt_ok = (t_lo <= t_hi) & (t_hi >= 0.0) & (t_lo <= 1.0)
        scale = jnp.where(
            tilt_ok, jnp.clip(1.0, jnp.maximum(t_lo, 0.0), jnp.minimum(t_hi, 1.0)), 0.0
        )
        base2 = base + scale * tilt_dir
        z_lo, z_hi = _feasible_interval(base2, yaw_dir, lo, hi)
        yaw_ok = z_lo <= z_hi
        # at the largest tilt the yaw interval is a single point; rounding may invert it
        tau_z = jnp.where(
            yaw_ok,
            jnp.clip(wrench[3], z_lo, z_hi),
            jnp.where(tilt_ok, 0.5 * (z_lo + z_hi), 0.0),
        )
        omega_sq = base2 + tau_z * yaw_dir
        thrust_lim = ~tilt_ok
        yaw_lim = jnp.abs(tau_z - wrench[3]) > 1e-12 * (1.0 + jnp.abs(wrench[3]))
        omega_sq = jnp.clip(omega_sq, lo, hi)
    # Singular matrix: no inverse; equal speeds for the requested thrust.
    kt_sum = jnp.sum(m[0])
    hover_like = jnp.clip(jnp.full((4,), wrench[0] / kt_sum, m.dtype), lo, hi)
    omega_sq = jnp.where(singular, hover_like, omega_sq)
    # double where: a rotor at zero speed (its lower limit) has a finite derivative (0), not inf;
    # a NaN request stays NaN (the run's NaN status and invalid_request follow from it)
    pos = omega_sq > 0.0
    rest = jnp.where(jnp.isnan(omega_sq), omega_sq, 0.0)
    speed = jnp.where(pos, jnp.sqrt(jnp.where(pos, omega_sq, 1.0)), rest)
    tol = 1e-9 * hi
    saturated = (omega_sq <= lo + tol) | (omega_sq >= hi - tol)
    if strategy == "unbounded":
        saturated = omega_sq <= tol
    return AllocationResult(
        rotor_speed=speed,
        achieved=m @ omega_sq,
        requested=wrench,
        saturated=saturated,
        yaw_limited=yaw_lim,
        tilt_scale=jnp.where(singular, 0.0, scale),
        thrust_limited=thrust_lim | singular,
        singular=singular,
        det_ratio=det_ratio,
        invalid_request=~(jnp.all(jnp.isfinite(wrench)) & jnp.all(jnp.isfinite(m))),
    )


def allocate(
    airframe: Airframe,
    arm_angles: ArrayLike,
    wrench: ArrayLike,
    *,
    strategy: Literal["prioritized", "unbounded"] = "prioritized",
    rows: Literal["signed", "paper"] = "signed",
    matrix: ArrayLike | None = None,
    raise_on_singular: bool = True,
) -> AllocationResult:
    """Rotor speeds for a requested wrench, within ``[omega_min, omega_max]``.

    Strategy ``"prioritized"`` (default): solve ``M Omega = F``; if a rotor leaves its limits,
    keep the thrust and the roll/pitch torques and reduce the yaw torque to the nearest feasible
    value; if that is not enough, scale the roll/pitch torques down by the largest feasible factor
    (direction kept), then choose the feasible yaw nearest the request; if even pure thrust is
    infeasible, clip the speeds. ``"unbounded"`` is the paper's ``Omega = M^-1 F`` (Eq. 15), only
    floored at zero since ``omega^2 < 0`` has no meaning.

    Args:
        airframe: the vehicle.
        arm_angles: ``theta_i`` (rad), shape (..., 4).
        wrench: requested ``[f (N), tau_x, tau_y, tau_z (N m)]``, shape (..., 4).
        strategy: ``"prioritized"`` or ``"unbounded"``.
        rows: effectiveness-matrix rows, see :func:`effectiveness_matrix`.
        matrix: precomputed ``M`` (..., 4, 4), to skip recomputing it.
        raise_on_singular: raise :class:`AllocationError` on a singular matrix when called
            eagerly (outside ``jit``); under ``jit`` the flag ``singular`` reports it.

    Returns:
        :class:`AllocationResult`.
    """
    _check_airframe(airframe, "allocate")
    if strategy not in ("prioritized", "unbounded"):
        raise ConfigError("strategy", strategy, "'prioritized' or 'unbounded'")
    theta = jnp.asarray(arm_angles, dtype=airframe.body_mass.dtype)
    w = jnp.asarray(wrench, dtype=theta.dtype)
    _check_last_axis(theta, 4, "arm_angles", "allocate", "one angle (rad) per arm")
    _check_last_axis(w, 4, "wrench", "allocate", "[thrust (N), tau_x, tau_y, tau_z (N m)]")
    m = effectiveness_matrix(airframe, theta, rows=rows) if matrix is None else jnp.asarray(matrix)
    if m.shape[-2:] != (4, 4):
        raise ConfigError("allocate: matrix", tuple(m.shape), "shape (..., 4, 4)")
    try:
        batch = jnp.broadcast_shapes(m.shape[:-2], w.shape[:-1])
    except ValueError:
        src = "arm_angles" if matrix is None else "matrix"
        raise ConfigError(
            "allocate: wrench",
            tuple(w.shape),
            f"a batch shape that broadcasts with {src} {tuple(jnp.shape(matrix if matrix is not None else theta))} "
            f"(batch {m.shape[:-2]} vs {w.shape[:-1]})",
            "give one wrench per arm-angle set, or a single wrench or a single set of angles",
        ) from None
    m_b = jnp.broadcast_to(m, batch + (4, 4)).reshape(-1, 4, 4)
    w_b = jnp.broadcast_to(w, batch + (4,)).reshape(-1, 4)
    out = jax.vmap(lambda mm, ww: _allocate_one(airframe, mm, ww, strategy))(m_b, w_b)
    out = jax.tree_util.tree_map(lambda x: x.reshape(batch + x.shape[1:]), out)
    eager = not isinstance(out.singular, jax.core.Tracer)
    if raise_on_singular and eager and bool(jnp.any(out.singular)):
        raise AllocationError(
            "allocate: the effectiveness matrix is singular or ill-conditioned "
            f"(normalised determinant {float(jnp.min(out.det_ratio)):.3g} < {SINGULAR_TOL}); "
            "the rotor diagonals (r1 - r3) and (r2 - r4) are (nearly) parallel at these arm "
            "angles. Fix: avoid this shape or move the hinges off the body centre."
        )
    return cast("AllocationResult", out)


class AbstractAllocator(eqx.Module):
    """The controller's allocator slot (:attr:`morphquad.controllers.CascadeController.allocator`).

    Rules:

    1. ``allocator(airframe, arm_angles, wrench, matrix)`` returns an :class:`AllocationResult`
       for the requested wrench ``[f (N), tau_x, tau_y, tau_z (N m)]`` at the arm angles
       ``theta_i`` (rad); ``matrix``, if given, is the effectiveness matrix ``M`` at those
       angles (the caller chooses its rows).
    2. It never raises under ``jit``: a singular matrix is reported in ``singular``.
    3. It is pure and jit-, vmap- and grad-able.
    """

    @abc.abstractmethod
    def __call__(
        self,
        airframe: Airframe,
        arm_angles: ArrayLike,
        wrench: ArrayLike,
        matrix: ArrayLike | None = None,
    ) -> AllocationResult:
        """Rotor speeds for ``wrench``."""


@final
class PrioritizedAllocator(AbstractAllocator):
    """:func:`allocate` with ``strategy="prioritized"``: thrust, then roll/pitch, then yaw."""

    def __call__(
        self,
        airframe: Airframe,
        arm_angles: ArrayLike,
        wrench: ArrayLike,
        matrix: ArrayLike | None = None,
    ) -> AllocationResult:
        """Rotor speeds for ``wrench``: thrust kept first, then roll/pitch, yaw given up first.

        Args:
            airframe: the airframe (geometry, rotor coefficients and speed limits).
            arm_angles: arm angles (rad), shape ``(..., 4)``.
            wrench: desired ``[thrust (N), roll, pitch, yaw torque (N m)]`` in the body frame FRD,
                shape ``(..., 4)``.
            matrix: the effectiveness matrix at ``arm_angles``, shape ``(..., 4, 4)``, if already
                computed; None computes it.

        Returns:
            Rotor speeds (rad/s) and saturation flags (:class:`AllocationResult`).
        """
        return allocate(
            airframe,
            arm_angles,
            wrench,
            strategy="prioritized",
            matrix=matrix,
            raise_on_singular=False,
        )


@final
class UnboundedAllocator(AbstractAllocator):
    """:func:`allocate` with ``strategy="unbounded"``: the paper's ``Omega = M^-1 F`` (Eq. 15)."""

    def __call__(
        self,
        airframe: Airframe,
        arm_angles: ArrayLike,
        wrench: ArrayLike,
        matrix: ArrayLike | None = None,
    ) -> AllocationResult:
        """Rotor speeds ``M^-1 wrench`` for ``wrench``, clipped to the speed limits only afterwards.

        Args:
            airframe: the airframe (geometry, rotor coefficients and speed limits).
            arm_angles: arm angles (rad), shape ``(..., 4)``.
            wrench: desired ``[thrust (N), roll, pitch, yaw torque (N m)]`` in the body frame FRD,
                shape ``(..., 4)``.
            matrix: the effectiveness matrix at ``arm_angles``, shape ``(..., 4, 4)``, if already
                computed; None computes it.

        Returns:
            Rotor speeds (rad/s) and saturation flags (:class:`AllocationResult`).
        """
        return allocate(
            airframe,
            arm_angles,
            wrench,
            strategy="unbounded",
            matrix=matrix,
            raise_on_singular=False,
        )


ALLOCATORS: dict[str, type[AbstractAllocator]] = {
    "prioritized": PrioritizedAllocator,
    "unbounded": UnboundedAllocator,
}
"""Allocators by the name of :attr:`ControllerConfig.allocation <morphquad.config.ControllerConfig>`."""


def allocator_from_name(name: str) -> AbstractAllocator:
    """The allocator named ``name`` (a key of :data:`ALLOCATORS`)."""
    try:
        return ALLOCATORS[name]()
    except KeyError:
        raise ConfigError(
            "allocation", name, "one of " + ", ".join(map(repr, ALLOCATORS))
        ) from None


def hover_speeds(airframe: Airframe, arm_angles: ArrayLike, gravity: float = 9.81) -> Array:
    """Rotor speeds (rad/s) that hover the vehicle (thrust = m g, zero torque), shape (..., 4)."""
    _check_airframe(airframe, "hover_speeds")
    theta = jnp.asarray(arm_angles, dtype=airframe.body_mass.dtype)
    f = airframe.total_mass * gravity
    zeros = jnp.zeros(theta.shape[:-1])
    w = jnp.stack([f + zeros, zeros, zeros, zeros], -1)
    return allocate(airframe, theta, w, raise_on_singular=False).rotor_speed
