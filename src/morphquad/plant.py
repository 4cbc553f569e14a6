"""Rigid-body dynamics of the morphing quadrotor with time-varying inertia; RK4 integrator.

State (:class:`PlantState`, documented once here):

=================  =====  =========================================================
field              shape  meaning
=================  =====  =========================================================
``pos_w``          (3,)   position of the vehicle's CoG, NED world frame (m)
``vel_w``          (3,)   velocity of the CoG, world frame (m/s)
``quat_wb``        (4,)   attitude, scalar-first unit quaternion, body FRD -> world NED
``omega_b``        (3,)   angular velocity of the body frame, body axes (rad/s)
``rotor_speed``    (4,)   rotor speeds (rad/s)
``arm_angle``      (4,)   arm angles ``theta_i`` (rad)
=================  =====  =========================================================

Equations (docs/paper-notes.md C7, C8), with ``J(theta)`` about the CoG and ``H_a`` the arms' internal
angular momentum (optional, :func:`morphquad.airframe.internal_angular_momentum`)::

    p' = v
    m v' = m g e3 + R(q) (-f e3) + F_ext,w
    J w' = tau + tau_ext,b - w x (J w + H_a) - J' w - H_a' + J W(Theta)^-1 d
    q' = 1/2 q * [0, w]
    omega_r' = (omega_cmd - omega_r) / tau_m          (0 without lag)
    theta' = theta_rate                               (held over the step)

Using the CoG as the translational state makes Newton's law exact while the CoG moves in the
body frame. ``d`` (rad/s^2, shape (3,)) is the paper's channel disturbance on the roll, pitch and
yaw angular accelerations; mapping it through ``W^-1`` makes it add exactly ``d`` to the Euler
angle accelerations.
"""

from __future__ import annotations

from typing import Any, Literal, cast

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array

from .actuators import rotor_speed_derivative
from .airframe import (
    Airframe,
    MassProperties,
    effectiveness_matrix,
    internal_angular_momentum,
    mass_properties,
)
from .frames import (
    euler_rate_matrix_inv_from_quat,
    quat_derivative,
    quat_normalize,
    quat_to_rotmat,
)

GRAVITY = 9.81
"""Gravitational acceleration (m/s^2)."""


class PlantState(eqx.Module):
    """Plant state; see the module docstring for units and frames."""

    pos_w: Array
    vel_w: Array
    quat_wb: Array
    omega_b: Array
    rotor_speed: Array
    arm_angle: Array


class PlantInput(eqx.Module):
    """Inputs held constant over one plant step.

    Attributes:
        rotor_command: rotor speed commands (rad/s), shape (4,).
        arm_rate: arm angular rates (rad/s), shape (4,).
        force_w: external force at the CoG, world frame (N), shape (3,).
        torque_b: external torque about the CoG, body frame (N m), shape (3,).
        channel_accel: channel disturbances on roll, pitch, yaw (rad/s^2), shape (3,).
    """

    rotor_command: Array
    arm_rate: Array
    force_w: Array
    torque_b: Array
    channel_accel: Array

    @staticmethod
    def zeros(rotor_command: Array, arm_rate: Array | None = None) -> PlantInput:
        """Input with the given rotor commands and no external load."""
        z3 = jnp.zeros(3, rotor_command.dtype)
        rate = jnp.zeros(4, rotor_command.dtype) if arm_rate is None else arm_rate
        return PlantInput(rotor_command, rate, z3, z3, z3)


IntegratorKind = Literal["rk4", "semi_implicit_euler"]
"""Names of the integrators (:mod:`morphquad.integrators`), the scenario's ``[plant] integrator``."""


class PlantOptions(eqx.Module):
    """Static modelling options of the plant.

    Attributes:
        inertia_rate: include ``-J' omega`` (default True; False is the paper's Eq. 2, C8).
        internal_momentum: include the arms' own angular momentum ``H_a`` (default False).
        gravity: gravitational acceleration (m/s^2).
        integrator: the integrator :func:`~morphquad.sim.build_model` puts in the model's
            slot (:mod:`morphquad.integrators`): ``"rk4"`` (default) or
            ``"semi_implicit_euler"`` (first order, cheaper: large RL batches).
    """

    inertia_rate: bool = eqx.field(static=True, default=True)
    internal_momentum: bool = eqx.field(static=True, default=False)
    gravity: float = eqx.field(static=True, default=GRAVITY)
    integrator: IntegratorKind = eqx.field(static=True, default="rk4")


DEFAULT_OPTIONS = PlantOptions()
"""The default plant options."""


def initial_state(
    airframe: Airframe,
    arm_angle: Array,
    pos_w: Array | None = None,
    vel_w: Array | None = None,
    euler: Array | None = None,
    omega_b: Array | None = None,
    rotor_speed: Array | None = None,
) -> PlantState:
    """A plant state; omitted parts are zero (level, at rest), rotors at zero speed."""
    dt = airframe.body_mass.dtype
    z3 = jnp.zeros(3, dt)
    from .frames import quat_from_euler

    quat = quat_from_euler(z3 if euler is None else jnp.asarray(euler, dt))
    return PlantState(
        pos_w=z3 if pos_w is None else jnp.asarray(pos_w, dt),
        vel_w=z3 if vel_w is None else jnp.asarray(vel_w, dt),
        quat_wb=quat,
        omega_b=z3 if omega_b is None else jnp.asarray(omega_b, dt),
        rotor_speed=jnp.zeros(4, dt) if rotor_speed is None else jnp.asarray(rotor_speed, dt),
        arm_angle=jnp.asarray(arm_angle, dt),
    )


def wrench(airframe: Airframe, state: PlantState) -> Array:
    """Rotor wrench ``[f, tau_x, tau_y, tau_z]`` about the current CoG (N, N m), shape (4,)."""
    m = effectiveness_matrix(airframe, state.arm_angle)
    return m @ (state.rotor_speed**2)


class Geometry(eqx.Module):
    """What the dynamics need from the arm angles: mass properties, ``dJ/dt`` and ``M``.

    Attributes:
        mass_properties: mass (kg), CoG (m) and inertia about it (kg m^2).
        inertia_rate: ``dJ/dt`` along the arm rates (kg m^2/s), or None when not modelled.
        effectiveness: the effectiveness matrix about the CoG, shape (4, 4).
    """

    mass_properties: MassProperties
    inertia_rate: Array | None
    effectiveness: Array


def geometry(
    airframe: Airframe, arm_angle: Array, arm_rate: Array, options: PlantOptions = DEFAULT_OPTIONS
) -> Geometry:
    """The :class:`Geometry` at arm angles ``arm_angle`` (rad) moving at ``arm_rate`` (rad/s)."""
    if options.inertia_rate:
        # one forward-mode pass gives the mass properties and dJ/dt together
        mp, dmp = jax.jvp(lambda a: mass_properties(airframe, a), (arm_angle,), (arm_rate,))
        dj: Array | None = dmp.inertia
    else:
        mp, dj = mass_properties(airframe, arm_angle), None
    return Geometry(mp, dj, effectiveness_matrix(airframe, arm_angle, cog=mp.cog))


def dynamics(
    state: PlantState,
    inp: PlantInput,
    airframe: Airframe,
    options: PlantOptions = DEFAULT_OPTIONS,
    geo: Geometry | None = None,
) -> PlantState:
    """Time derivative of the plant state (a :class:`PlantState` of derivatives).

    ``geo``, if given, is :func:`geometry` at ``state.arm_angle`` and ``inp.arm_rate`` (the
    integrator shares it between stages at the same arm angles).
    """
    theta, rate = state.arm_angle, inp.arm_rate
    if geo is None:
        geo = geometry(airframe, theta, rate, options)
    mp = geo.mass_properties
    j = mp.inertia
    w = state.omega_b
    rot = quat_to_rotmat(state.quat_wb)
    e3 = jnp.array([0.0, 0.0, 1.0], w.dtype)
    wr = geo.effectiveness @ (state.rotor_speed**2)
    acc = options.gravity * e3 + (rot @ (-wr[0] * e3) + inp.force_w) / mp.mass
    h = j @ w
    w_inv = euler_rate_matrix_inv_from_quat(state.quat_wb)
    rhs = wr[1:] + inp.torque_b + j @ (w_inv @ inp.channel_accel)
    if geo.inertia_rate is not None:
        rhs = rhs - geo.inertia_rate @ w
    if options.internal_momentum:
        h_a, dh_a = jax.jvp(
            lambda a: internal_angular_momentum(airframe, a, rate), (theta,), (rate,)
        )
        h = h + h_a
        rhs = rhs - dh_a
    w_dot = _solve3(j, rhs - jnp.cross(w, h))
    return PlantState(
        pos_w=state.vel_w,
        vel_w=acc,
        quat_wb=quat_derivative(state.quat_wb, w),
        omega_b=w_dot,
        rotor_speed=rotor_speed_derivative(airframe, state.rotor_speed, inp.rotor_command),
        arm_angle=rate,
    )


def _solve3(a: Array, b: Array) -> Array:
    """``a^-1 b`` for one 3x3 matrix by the adjugate (far cheaper than LU on CPU)."""
    c0 = jnp.cross(a[1], a[2])
    c1 = jnp.cross(a[2], a[0])
    c2 = jnp.cross(a[0], a[1])
    det = jnp.dot(a[0], c0)
    return (c0 * b[0] + c1 * b[1] + c2 * b[2]) / det


def _axpy(a: float | Array, x: PlantState, y: PlantState) -> PlantState:
    return cast("PlantState", jax.tree_util.tree_map(lambda xi, yi: yi + a * xi, x, y))


def rk4_step(
    state: PlantState,
    inp: PlantInput,
    dt: float,
    airframe: Airframe,
    options: PlantOptions = DEFAULT_OPTIONS,
    k1: PlantState | None = None,
) -> PlantState:
    """One classical fourth-order Runge-Kutta step of length ``dt`` (s), inputs held.

    The quaternion is renormalised after the step. Without rotor lag the rotor speeds are
    set to the (already limited) commands at the start of the step. ``k1``, if given, is
    ``dynamics`` at that start state (the simulator computes it anyway for its log).

    Stages 2 to 4 run as one loop (:func:`jax.lax.scan` of three steps, the same operations
    in the same order): XLA then compiles one copy of the dynamics instead of three, a
    quarter less of XLA's time on the Monte-Carlo batch (docs/decisions.md, "Closed-loop
    compile and throughput (issue 15)").

    The arm angles' derivative is the held ``inp.arm_rate``, so stages 2 and 3 sit at the
    same arm angles ``theta + dt/2 rate`` (the same floating-point value): their
    :func:`geometry` (mass properties, ``dJ/dt``, effectiveness) is computed once and shared,
    three geometries per step instead of four.
    """
    no_lag = ~(airframe.rotor_time_constant > 0)
    state = eqx.tree_at(
        lambda s: s.rotor_speed, state, jnp.where(no_lag, inp.rotor_command, state.rotor_speed)
    )

    def f(s: PlantState, geo: Geometry | None = None) -> PlantState:
        return dynamics(s, inp, airframe, options, geo)

    if k1 is None:
        k1 = f(state)
    dtype = state.pos_w.dtype
    # stage i: k_i = f(state + c_i k_(i-1)); the sum k1 + 2 k2 + 2 k3 + k4 in that order
    c = jnp.asarray([dt / 2, dt / 2, dt], dtype)
    coeffs = jnp.stack([c, jnp.asarray([2.0, 2.0, 1.0], dtype)], -1)
    # every stage's arm derivative is inp.arm_rate: the stage's arm angles are theta + c rate
    rate = inp.arm_rate
    geo_mid = geometry(airframe, state.arm_angle + c[0] * rate, rate, options)
    geo_end = geometry(airframe, state.arm_angle + c[2] * rate, rate, options)
    geos = jax.tree_util.tree_map(lambda a, b: jnp.stack([a, a, b]), geo_mid, geo_end)

    def stage(carry: tuple[PlantState, PlantState], xs: tuple[Array, Geometry]) -> tuple[Any, None]:
        (k_prev, acc), (cw, geo) = carry, xs
        k = f(_axpy(cw[0], k_prev, state), geo)
        return (k, jax.tree_util.tree_map(lambda a, b: a + cw[1] * b, acc, k)), None

    (_, total), _ = jax.lax.scan(stage, (k1, k1), (coeffs, geos))
    incr = jax.tree_util.tree_map(lambda a: a / 6, total)
    new = _axpy(dt, incr, state)
    return cast("PlantState", eqx.tree_at(lambda s: s.quat_wb, new, quat_normalize(new.quat_wb)))


def angular_momentum_world(
    airframe: Airframe, state: PlantState, arm_rate: Array, internal: bool = False
) -> Array:
    """Angular momentum about the CoG in world axes (N m s): ``R (J w [+ H_a])``."""
    j = mass_properties(airframe, state.arm_angle).inertia
    h = j @ state.omega_b
    if internal:
        h = h + internal_angular_momentum(airframe, state.arm_angle, arm_rate)
    return quat_to_rotmat(state.quat_wb) @ h
