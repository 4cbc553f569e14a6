"""The stages of one control sample: small pure functions, each with one job.

:func:`~morphquad.sim.run_model` runs, at each sample ``t = k dt`` (s), the stages of a
:class:`Stages` tuple in this order (docs/paper-notes.md C15, section 5):

1. :func:`measure` the plant (position, velocity, ZYX Euler angles and rates, arm angles) with
   optional Gaussian noise;
2. :func:`actuate_servos`: the arm command (the morph schedule at ``t + dt``) through the servo
   model (rate limit, lag), as an arm rate held over the sample;
3. :func:`control`: reference, cascade controller, rotor limits and the monitor observers
   (observers see the input applied over the last sample);
4. :func:`environment`: disturbances at mid-sample ``t + dt/2``, wind drag from the air
   velocity relative to the body, all in the frames the plant takes;
5. :func:`truth`: the plant's derivative at the start of the sample and the true lumped
   disturbance ``f_true = x2' - b u - d`` of each attitude channel;
6. :func:`integrate`: ``substeps`` steps of the model's integrator, the rotor commands held;
7. :func:`status`: the :class:`~morphquad.errors.ExitStatus` code of the new state and the
   sample's allocation;
8. :func:`clearance` (only with a world, :attr:`SimModel.world`; run after :func:`truth`,
   whose CoG it uses): the clearance to the obstacles of the state at ``t`` (the one logged,
   :mod:`morphquad.sim.collision`); a negative minimum (contact) ends the run at this sample
   with status COLLISION, the state frozen at the touching one.

Every stage takes the :class:`~morphquad.sim.SimModel` first; replace one with
``DEFAULT_STAGES._replace(measure=my_measure)`` and pass ``stages=`` to ``run_model``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple, cast

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..actuators import clip_rotor_speed, servo_rate
from ..controllers import CascadeOutput
from ..disturbances import drag_force
from ..errors import ExitStatus
from ..frames import euler_from_quat, euler_rate_matrix, quat_to_rotmat
from ..plant import PlantInput, PlantState, dynamics, geometry
from ..types import Measurement, Reference
from .collision import EXACT_WITHIN, SampleClearance, state_clearance
from .model import SimModel

__all__ = [
    "DEFAULT_STAGES",
    "Command",
    "ControlState",
    "Environment",
    "Stages",
    "Truth",
    "actuate_servos",
    "clearance",
    "control",
    "environment",
    "integrate",
    "measure",
    "status",
    "truth",
]


# --------------------------------------------------------------------------------------------
# What the stages exchange


class ControlState(eqx.Module):
    """What the control stage carries from one sample to the next.

    Attributes:
        ctrl: the cascade controller's state (:class:`~morphquad.controllers.CascadeState`).
        monitors: each monitor observer's state, vmapped over the three attitude channels.
        mon_u: attitude torques applied over the last sample (N m), FRD body axes, (3,): the
            monitors' input.
        mon_b: the input gains used with them (1/(kg m^2)), (3,).
    """

    ctrl: Any
    monitors: tuple[Any, ...]
    mon_u: Array
    mon_b: Array


class Command(eqx.Module):
    """What the control stage commands over one sample.

    Attributes:
        ref: the reference at ``t`` (NED, SI; yaw in rad).
        out: the cascade's output (set points, wrenches, allocation flags).
        rotor_command: rotor speed commands clipped to the rotor limits (rad/s), (4,).
    """

    ref: Reference
    out: CascadeOutput
    rotor_command: Array


class Environment(eqx.Module):
    """External loads at mid-sample, in the frames the plant takes.

    Attributes:
        force_w: external force (N), NED world frame, (3,): the force disturbance and the wind
            drag.
        torque_b: external torque (N m), FRD body axes, (3,).
        channel_accel: the paper's channel disturbance on the roll, pitch, yaw angular
            accelerations (rad/s^2), (3,).
    """

    force_w: Array
    torque_b: Array
    channel_accel: Array


class Truth(eqx.Module):
    """The plant at the start of the sample, as the integrator and the log see it.

    Attributes:
        state: the state with the rotor speeds set to the commands when the rotors have no lag.
        deriv: :func:`morphquad.plant.dynamics` at ``state`` (SI units per second).
        cog: centre of gravity (m), FRD body frame, (3,).
        inertia: inertia about the CoG (kg m^2), FRD body axes, (3, 3).
        f_true: true lumped disturbance ``x2' - b u - d`` of each attitude channel (rad/s^2),
            (3,), with the torque the rotors actually apply.
    """

    state: PlantState
    deriv: PlantState
    cog: Array
    inertia: Array
    f_true: Array


# --------------------------------------------------------------------------------------------
# The stages


def measure(model: SimModel, state: PlantState, key: Array | None) -> Measurement:
    """Measure the plant, with Gaussian noise of ``model.noise`` unless ``key`` is None.

    Position (m, NED), velocity (m/s, NED), ZYX Euler angles (rad), their rates (rad/s) and the
    arm angles (rad). A model without noise draws nothing.
    """
    euler = euler_from_quat(state.quat_wb)
    rate = euler_rate_matrix(euler) @ state.omega_b
    if key is None:
        return Measurement(state.pos_w, state.vel_w, euler, rate, state.arm_angle)
    noise = model.noise
    k = jax.random.split(key, 4)
    n3 = lambda kk: jax.random.normal(kk, (3,), state.pos_w.dtype)  # noqa: E731
    return Measurement(
        pos_w=state.pos_w + noise.position * n3(k[0]),
        vel_w=state.vel_w + noise.velocity * n3(k[1]),
        euler=euler + noise.angle * n3(k[2]),
        euler_rate=rate + noise.rate * n3(k[3]),
        arm_angle=state.arm_angle,
    )


def actuate_servos(model: SimModel, state: PlantState, t: Array) -> Array:
    """Arm rates (rad/s), (4,), held over ``[t, t + dt)``.

    The servos follow the morph schedule's command for ``t + dt`` (s) within their rate limit
    and lag (:func:`morphquad.actuators.servo_rate`).
    """
    return servo_rate(model.airframe, state.arm_angle, model.morph(t + model.dt), model.dt)


def control(
    model: SimModel, cs: ControlState, meas: Measurement, t: Array
) -> tuple[ControlState, Command]:
    """Reference at ``t`` (s), one cascade step, the rotor limits and each monitor's step.

    Each monitor observer is fed the torques applied over the last sample. Returns the new state
    (its ``mon_u``, ``mon_b`` the torques and gains applied now) and the command.
    """
    ref = model.reference(t)
    with jax.named_scope("controller"):
        ctrl_state, out = model.controller.step(cs.ctrl, meas, ref)
    cmd = clip_rotor_speed(model.airframe, out.rotor_command)
    mons = tuple(
        jax.vmap(obs.step)(ms, meas.euler, cs.mon_u, cs.mon_b)
        for obs, ms in zip(model.monitors, cs.monitors, strict=True)
    )
    new = ControlState(ctrl_state, mons, out.wrench_applied[1:], out.b)
    return new, Command(ref, out, cmd)


def environment(model: SimModel, state: PlantState, t: Array, wind_w: Array | None) -> Environment:
    """Channel disturbances, external force/torque and wind drag at mid-sample ``t + dt/2`` (s).

    Force in the world frame, torque in the body frame; the linear wind drag from the velocity
    of the body relative to the wind ``wind_w`` (m/s, NED, (3,); None: no wind).
    """
    t_mid = t + 0.5 * model.dt
    d_ch = model.disturbance(t_mid)
    f_ext, tau_ext = model.force_torque(t_mid)
    rot = quat_to_rotmat(state.quat_wb)
    if model.force_torque.frame == "body":
        f_ext_w, tau_ext_b = rot @ f_ext, tau_ext
    else:
        f_ext_w, tau_ext_b = f_ext, rot.T @ tau_ext
    if wind_w is not None:
        v_rel = rot.T @ (state.vel_w - wind_w)
        f_ext_w = f_ext_w + rot @ drag_force(v_rel, model.drag_coeffs)
    return Environment(f_ext_w, tau_ext_b, d_ch)


def _euler_accel(state: PlantState, deriv: PlantState) -> Array:
    """Second derivative of the ZYX Euler angles (rad/s^2) from the plant derivative."""

    def rate(q: Array, w: Array) -> Array:
        return euler_rate_matrix(euler_from_quat(q)) @ w

    _, acc = jax.jvp(rate, (state.quat_wb, state.omega_b), (deriv.quat_wb, deriv.omega_b))
    return cast("Array", acc)


def truth(model: SimModel, state: PlantState, inp: PlantInput, b: Array) -> Truth:
    """The plant's derivative at the start of the sample and the true lumped disturbances.

    The true lumped disturbance of each attitude channel is taken for the controller's input
    gains ``b`` (1/(kg m^2), (3,)).
    """
    af = model.airframe
    no_lag = ~(af.rotor_time_constant > 0)
    speed = jnp.where(no_lag, inp.rotor_command, state.rotor_speed)
    s_now = eqx.tree_at(lambda x: x.rotor_speed, state, speed)
    with jax.named_scope("plant_derivative"):
        geo = geometry(af, state.arm_angle, inp.arm_rate, model.plant)
        deriv = dynamics(s_now, inp, af, model.plant, geo)
        mp = geo.mass_properties
        tau_applied = (geo.effectiveness @ s_now.rotor_speed**2)[1:]
        f_true = _euler_accel(s_now, deriv) - b * tau_applied - inp.channel_accel
    return Truth(s_now, deriv, mp.cog, mp.inertia, f_true)


def integrate(model: SimModel, state: PlantState, inp: PlantInput, deriv: PlantState) -> PlantState:
    """The state after one sample: ``model.substeps`` steps of ``model.integrator``, ``inp`` held.

    The first step reuses ``deriv`` (the derivative at the start, :func:`truth`).
    """
    h = model.dt / model.substeps
    new = state
    with jax.named_scope("plant_integrate"):
        for i in range(model.substeps):
            k1 = deriv if i == 0 else None
            new = model.integrator.step(new, inp, h, model.airframe, model.plant, k1)
    return new


def status(model: SimModel, state: PlantState, singular: Array) -> Array:
    """:class:`~morphquad.errors.ExitStatus` code after a sample.

    NAN if any value of ``state`` is not finite, DIVERGED past a
    :class:`~morphquad.config.scenario.DivergenceLimits`
    (position m, speed m/s, body rate rad/s, tilt of the body z axis from the world z axis
    deg), SINGULAR_ALLOCATION if the sample's allocation matrix was singular (``singular``,
    bool, from :class:`~morphquad.allocation.AllocationResult`), else SUCCESS.
    """
    limits = model.limits
    leaves = jax.tree_util.tree_leaves(state)
    finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in leaves]))
    tilt_cos = quat_to_rotmat(state.quat_wb)[2, 2]
    out = (
        (jnp.linalg.norm(state.pos_w) > limits.position)
        | (jnp.linalg.norm(state.vel_w) > limits.speed)
        | (jnp.linalg.norm(state.omega_b) > limits.rate)
        | (tilt_cos < np.cos(np.deg2rad(limits.tilt_deg)))
    )
    ok = jnp.where(singular, ExitStatus.SINGULAR_ALLOCATION.code, ExitStatus.SUCCESS.code)
    return jnp.where(~finite, ExitStatus.NAN.code, jnp.where(out, ExitStatus.DIVERGED.code, ok))


def clearance(
    model: SimModel, state: PlantState, cog: Array, exact_within: float = EXACT_WITHIN
) -> SampleClearance:
    """The clearance of ``state``'s vehicle to ``model.world`` (not None).

    The footprint (propeller discs, arm capsules, body box) at the state's arm angles and
    attitude, its body origin at the CoG ``pos_w`` minus the rotated CoG offset ``cog`` (m,
    FRD body frame, (3,): :attr:`Truth.cog`); the minimum (m) is exact within
    :data:`~morphquad.sim.collision.EXACT_WITHIN` of an obstacle and a lower bound beyond
    (:mod:`morphquad.sim.collision`); ``exact_within`` (m) is that threshold
    (``functools.partial`` it for a stage with another one, as MorphGap does).
    """
    if model.world is None:
        raise ValueError("clearance: the model has no world (SimModel.world is None)")
    return state_clearance(
        model.world, model.airframe, state.pos_w, state.quat_wb, state.arm_angle, cog, exact_within
    )


class Stages(NamedTuple):
    """The pipeline of one sample, in order.

    Each field is a stage with the signature of the default of the same name in this module.
    """

    measure: Callable[[SimModel, PlantState, Array | None], Measurement] = measure
    actuate_servos: Callable[[SimModel, PlantState, Array], Array] = actuate_servos
    control: Callable[
        [SimModel, ControlState, Measurement, Array], tuple[ControlState, Command]
    ] = control
    environment: Callable[[SimModel, PlantState, Array, Array | None], Environment] = environment
    truth: Callable[[SimModel, PlantState, PlantInput, Array], Truth] = truth
    integrate: Callable[[SimModel, PlantState, PlantInput, PlantState], PlantState] = integrate
    status: Callable[[SimModel, PlantState, Array], Array] = status
    clearance: Callable[[SimModel, PlantState, Array], SampleClearance] = clearance


DEFAULT_STAGES = Stages()
"""The default pipeline."""
