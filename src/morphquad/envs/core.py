"""MorphGap's pure JAX functions: :func:`reset` and :func:`step` (jit-, vmap- and grad-able).

One agent step (``params.agent_dt``) runs ``params.samples_per_step`` control samples of
:func:`morphquad.sim.run.sample_step` -- the same stages as :func:`morphquad.simulate`
(measure, servos, control, environment, truth, RK4 integration, status, clearance to the
wall) -- with the episode's drawn vehicle and opening put into the model's slots:

* the arm command (the action's arm part) as the morph schedule (:class:`~morphquad.morphing.Hold`),
  through the servo model (rate limit, lag);
* position mode: the set point (the vehicle's position plus the action's offset) as the
  reference, through the full cascade (PD position loop, ADRC + GPI attitude, allocation with
  limits);
* rates mode: the control stage replaced by :func:`rates_control`, which runs the cascade's
  attitude channels on body-rate commands and allocates the commanded thrust the same way.

The episode's gust is the wind at each sample (through the rotor drag, as
:func:`morphquad.simulate` applies a :class:`~morphquad.disturbances.Wind`).
"""

from __future__ import annotations

import functools
from typing import Any, cast

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..actuators import clip_rotor_speed
from ..airframe import effectiveness_matrix, mass_properties
from ..controllers import CascadeOutput, CascadeState, ChannelRef
from ..disturbances import Gust
from ..errors import ExitStatus
from ..frames import euler_from_quat, euler_rate_matrix, quat_to_rotmat
from ..morphing import Hold
from ..scalarize import scan_scalarized
from ..sim.model import SimModel
from ..sim.run import SampleCarry, initial_carry, sample_step
from ..sim.stages import DEFAULT_STAGES, Command, ControlState, Stages, clearance
from ..types import Measurement
from .params import X_SHAPE, MorphGapParams

__all__ = [
    "REWARD_TERMS",
    "Episode",
    "MorphGapState",
    "arm_action",
    "episode_model",
    "observation",
    "rates_control",
    "reset",
    "step",
    "true_observation",
]

REWARD_TERMS = ("progress", "alignment", "rate", "success", "crash")
"""The reward's named terms; ``info["reward_terms"]`` holds each, their sum is the reward."""

_SUCCESS = ExitStatus.SUCCESS.code
_COLLISION = ExitStatus.COLLISION.code


class Episode(eqx.Module):
    """What is drawn per episode (NED world frame, SI units).

    Attributes:
        opening: centre of the opening (m), (3,). width, height: the opening (m).
        goal: goal position (m), (3,).
        mass_scale, inertia_scale: factors on the body mass and inertia.
        rotor_lag: rotor time constant (s).
        delay: observation delay (agent steps, integer).
        gust: the 1-cosine gust (:class:`~morphquad.disturbances.Gust`, m/s, s).
    """

    opening: Array
    width: Array
    height: Array
    goal: Array
    mass_scale: Array
    inertia_scale: Array
    rotor_lag: Array
    delay: Array
    gust: Gust


class MorphGapState(eqx.Module):
    """The environment's state (a pytree; batch it with ``jax.vmap``).

    Attributes:
        sim: the simulator's carry (plant, controller, status; :data:`~morphquad.sim.run.SampleCarry`).
        episode: the :class:`Episode`.
        buffer: the undelayed state part of the last observations, newest first,
            (params.delay_buffer, 19).
        last_action: the last action (clipped to [-1, 1]), (params.action_dim,).
        steps: agent steps taken (integer).
        crossed: the CoG has passed the wall's mid-plane through the opening.
        goal_distance: CoG to goal at the last step (m).
    """

    sim: SampleCarry
    episode: Episode
    buffer: Array
    last_action: Array
    steps: Array
    crossed: Array
    goal_distance: Array


def _uniform(key: Array, rng: tuple[float, float], shape: tuple[int, ...] = ()) -> Array:
    lo, hi = rng
    if lo == hi:  # a fixed value draws nothing (and keeps it exact)
        return jnp.full(shape, lo, dtype=float)
    return jax.random.uniform(key, shape, minval=lo, maxval=hi)


def _draw_episode(key: Array, params: MorphGapParams) -> Episode:
    k = jax.random.split(key, 12)
    dist = _uniform(k[0], params.wall_distance_range)
    lat = _uniform(k[1], params.lateral_offset_range)
    vert = _uniform(k[2], params.vertical_offset_range)
    opening = jnp.stack([dist, lat, vert - params.start_height])
    lo_d, hi_d = (round(d / params.agent_dt) for d in params.observation_delay_range)
    delay = jax.random.randint(k[8], (), lo_d, hi_d + 1)
    heading = jax.random.uniform(k[9], (), minval=-np.pi, maxval=np.pi)
    speed = _uniform(k[10], params.gust_speed_range)
    amp = speed * jnp.stack([jnp.cos(heading), jnp.sin(heading), jnp.zeros_like(heading)])
    t0 = jax.random.uniform(k[11], (), minval=0.0, maxval=4.0)
    gust = Gust(amp, t0, _uniform(k[7], params.gust_duration_range))
    return Episode(
        opening=opening,
        width=_uniform(k[3], params.width_range),
        height=_uniform(k[4], params.height_range),
        goal=opening + jnp.array([params.goal_distance, 0.0, 0.0]),
        mass_scale=_uniform(k[5], params.mass_scale_range),
        inertia_scale=_uniform(k[6], params.inertia_scale_range),
        rotor_lag=_uniform(jax.random.fold_in(k[6], 1), params.rotor_lag_range),
        delay=delay,
        gust=gust,
    )


def arm_action(params: MorphGapParams, action: Array) -> Array:
    """The arm-angle command (rad), (4,): the action's arm part mapped onto the arm range.

    ``a = -1`` is the arm minimum, ``a = 1`` its maximum; the rigid variant holds the X shape.
    """
    af = params.template.airframe
    if params.rigid:
        return jnp.full(4, X_SHAPE, dtype=action.dtype)
    a = jnp.clip(action[-4:], -1.0, 1.0)
    return af.arm_min + 0.5 * (a + 1.0) * (af.arm_max - af.arm_min)


def episode_model(
    params: MorphGapParams, ep: Episode, set_point: Array | None = None, arms: Array | None = None
) -> SimModel:
    """The template with the episode's vehicle and opening in its slots.

    Args:
        params: the task.
        ep: the episode.
        set_point: the position set point (m, NED, (3,)) for the reference slot; None: kept.
        arms: the arm command (rad, (4,)) for the morph slot; None: kept.
    """
    m = params.template
    af = m.airframe
    wall = m.world.walls[0] if m.world is not None else None
    if wall is None:  # the template always has its wall (params._template)
        raise ValueError("episode_model: the template has no wall")
    new_af = eqx.tree_at(
        lambda a: (a.body_mass, a.body_inertia, a.rotor_time_constant),
        af,
        (
            af.body_mass * ep.mass_scale,
            af.body_inertia * ep.inertia_scale,
            jnp.broadcast_to(ep.rotor_lag, jnp.shape(af.rotor_time_constant)),
        ),
    )
    new_wall = eqx.tree_at(
        lambda w: (w.center_ned, w.width, w.height), wall, (ep.opening, ep.width, ep.height)
    )
    m = eqx.tree_at(lambda x: (x.airframe, x.world.walls[0]), m, (new_af, new_wall))
    if set_point is not None:
        m = eqx.tree_at(lambda x: x.reference.positions, m, set_point[None, :])
    if arms is not None:
        m = eqx.tree_at(lambda x: x.morph, m, Hold(arms))
    return cast("SimModel", m)


def true_observation(state: MorphGapState) -> Array:
    """The undelayed state part of the observation, (19,) (docs/morphgap.md, "Observations").

    ``[p - opening (3, m, NED), v (3, m/s, NED), roll pitch yaw (3, rad), omega (3, rad/s,
    FRD), arm angles (4, rad), goal - p (3, m, NED)]``.
    """
    s = state.sim.plant
    ep = state.episode
    return jnp.concatenate(
        [
            s.pos_w - ep.opening,
            s.vel_w,
            euler_from_quat(s.quat_wb),
            s.omega_b,
            s.arm_angle,
            ep.goal - s.pos_w,
        ]
    )


def observation(state: MorphGapState) -> Array:
    """The agent's observation of ``state`` (delayed by ``state.episode.delay`` steps), (obs_dim,)."""
    delayed = state.buffer[state.episode.delay]
    ep = state.episode
    return jnp.concatenate(
        [delayed[:16], jnp.stack([ep.width, ep.height]), delayed[16:], state.last_action]
    )


def reset(key: Array, params: MorphGapParams) -> tuple[Array, MorphGapState]:
    """Start an episode: draw the opening and the vehicle, hover at the start in the X shape.

    Args:
        key: ``jax.random`` key.
        params: the :class:`MorphGapParams`.

    Returns:
        ``(obs, state)``: the observation, (params.obs_dim,), and the :class:`MorphGapState`.
    """
    k_ep, k_pos, k_vel = jax.random.split(key, 3)
    ep = _draw_episode(k_ep, params)
    start = jnp.array([0.0, 0.0, -params.start_height])
    pos = start + params.start_position_noise * jax.random.normal(k_pos, (3,))
    vel = params.start_velocity_noise * jax.random.normal(k_vel, (3,))
    model = episode_model(params, ep, set_point=pos)
    model = eqx.tree_at(lambda m: (m.init_pos, m.init_vel), model, (pos, vel))
    carry = initial_carry(model, key)
    dtype = carry.plant.pos_w.dtype
    zero = jnp.zeros((), dtype)
    state = MorphGapState(
        sim=carry,
        episode=ep,
        buffer=jnp.zeros((params.delay_buffer, 19), dtype),
        last_action=jnp.zeros(params.action_dim, dtype),
        steps=jnp.zeros((), jnp.int32),
        crossed=jnp.zeros((), bool),
        goal_distance=zero,
    )
    now = true_observation(state)
    state = eqx.tree_at(
        lambda s: (s.buffer, s.goal_distance),
        state,
        (jnp.broadcast_to(now, state.buffer.shape), jnp.linalg.norm(now[16:19])),
    )
    # strong dtypes: the state that step returns has the same types (no second compilation)
    state = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=x.dtype), state)
    return observation(state), state


def rates_control(
    model: SimModel, cs: ControlState, meas: Measurement, t: Array, command: Array
) -> tuple[ControlState, Command]:
    """The control stage of rates mode: body rates and collective thrust through the inner loop.

    The cascade's attitude channels (ADRC + GPI) run with the set point at the measured angle and
    the rate set point the commanded body rates turned into Euler rates (a rate loop with the
    channels' ``kd`` and their disturbance estimate); the thrust and their torques are
    allocated with the cascade's allocator and limits, as
    :meth:`~morphquad.controllers.CascadeController.step` does.

    Args:
        model: the episode's model.
        cs: the control state.
        meas: the measurement.
        t: the time (s).
        command: ``[p, q, r]`` body rates (rad/s, FRD) and thrust (N), (4,).
    """
    ctrl = model.controller
    af = ctrl.airframe
    state: CascadeState = cs.ctrl
    mp = mass_properties(af, meas.arm_angle)
    b = state.b_nominal if ctrl.b_mode == "nominal" else ctrl.input_gains(meas.arm_angle)
    rate_sp = euler_rate_matrix(meas.euler) @ command[:3]
    zero = jnp.zeros((), meas.euler.dtype)
    att, tau = [], []
    for i, c in enumerate(ctrl.attitude):
        r = ChannelRef(meas.euler[i], rate_sp[i], zero)
        s, u = c.control(state.attitude[i], meas.euler[i], meas.euler_rate[i], r, b[i])
        att.append(s)
        tau.append(u)
    f_max = ctrl.max_thrust_fraction * jnp.sum(
        af.thrust_coefficient * af.thrust_efficiency * af.rotor_speed_max**2
    )
    wrench = jnp.concatenate([jnp.clip(command[3], 0.0, f_max)[None], jnp.stack(tau)])
    m = effectiveness_matrix(af, meas.arm_angle, cog=mp.cog, rows=ctrl.allocation_rows)
    alloc = ctrl.allocator(af, meas.arm_angle, wrench, matrix=m)
    cmd = alloc.rotor_speed
    lag = af.rotor_time_constant > 0  # the controller's rotor model, as in the cascade
    decay = jnp.exp(-0.5 * ctrl.dt / jnp.where(lag, af.rotor_time_constant, 1.0))
    mid = jnp.where(lag, cmd + (state.rotor_model - cmd) * decay, cmd)
    applied = m @ (mid**2)
    att = [
        c.applied(s, applied[i + 1], b[i])
        for i, (c, s) in enumerate(zip(ctrl.attitude, att, strict=True))
    ]
    model_next = jnp.where(lag, cmd + (state.rotor_model - cmd) * decay**2, cmd)
    new = CascadeState(state.position, tuple(att), model_next, state.b_nominal)
    sp = meas.euler
    out = CascadeOutput(cmd, jnp.zeros(3, cmd.dtype), sp, wrench, applied, b, alloc)
    ref = model.reference(t)
    return ControlState(new, cs.monitors, applied[1:], b), Command(
        ref, out, clip_rotor_speed(model.airframe, cmd)
    )


def _stages(params: MorphGapParams, action: Array) -> Stages:
    # the clearance stage at the task's threshold of the exact step
    stage = functools.partial(clearance, exact_within=params.exact_clearance_within)
    base = DEFAULT_STAGES._replace(clearance=stage)
    if params.action_mode == "position":
        return base
    a = jnp.clip(action[:4], -1.0, 1.0)
    m0 = params.template.controller.airframe
    hover = mass_properties(m0, jnp.full(4, X_SHAPE, a.dtype)).mass * params.template.plant.gravity
    command = jnp.concatenate(
        [params.max_rate * a[:3], hover * (1.0 + params.thrust_range * a[3:])]
    )

    def control(model: SimModel, cs: ControlState, meas: Measurement, t: Array) -> Any:
        return rates_control(model, cs, meas, t, command)

    return base._replace(control=control)


def _physics(
    params: MorphGapParams, state: MorphGapState, action: Array, key: Array
) -> tuple[SampleCarry, Array]:
    """The agent step's control samples; returns the carry and the least wall clearance (m)."""
    ep = state.episode
    set_point = None
    if params.action_mode == "position":
        set_point = state.sim.plant.pos_w + params.position_scale * jnp.clip(action[:3], -1, 1)
    model = episode_model(params, ep, set_point=set_point, arms=arm_action(params, action))
    stages = _stages(params, action)
    n = params.samples_per_step
    dt = params.control_dt

    def body(carry: tuple[SampleCarry, Array], i: Array) -> tuple[tuple[SampleCarry, Array], None]:
        sim, least = carry
        k = state.steps * n + i
        wind = ep.gust(k * dt)
        sim, log, alive = sample_step(model, sim, k, key, wind, stages)
        clr = log.clearance_min if log.clearance_min is not None else least
        return (sim, jnp.where(alive, jnp.minimum(least, clr), least)), None

    # as batched as the state under vmap: the scan's batching rule then batches the body once
    inf = jnp.full_like(state.goal_distance, jnp.inf)
    scan = scan_scalarized if params.layout == "scalar" else jax.lax.scan
    (sim, least), _ = scan(body, (state.sim, inf), jnp.arange(n))
    return sim, least


def _reward(
    params: MorphGapParams,
    state: MorphGapState,
    new: MorphGapState,
    success: Array,
    failed: Array,
) -> dict[str, Array]:
    w = params.reward
    s = new.sim.plant
    rel = s.pos_w - new.episode.opening
    before = rel[0] < 0
    off_axis = jnp.sqrt(rel[1] ** 2 + rel[2] ** 2 + 1e-12)
    dt = params.agent_dt
    return {
        "progress": w.progress * (state.goal_distance - new.goal_distance),
        "alignment": -w.alignment * dt * jnp.where(before, off_axis, 0.0),
        "rate": -w.rate * dt * jnp.sum(s.omega_b**2),
        "success": w.success * success.astype(rel.dtype),
        "crash": -w.crash * failed.astype(rel.dtype),
    }


def step(
    key: Array, state: MorphGapState, action: Array, params: MorphGapParams
) -> tuple[Array, MorphGapState, Array, Array, Array, dict[str, Any]]:
    """Advance one agent step (``params.agent_dt``).

    Args:
        key: ``jax.random`` key (the sensor-noise key of the samples; the default model has no
            noise).
        state: the :class:`MorphGapState`.
        action: (params.action_dim,), each in [-1, 1] (clipped): docs/morphgap.md, "Actions".
        params: the :class:`MorphGapParams`.

    Returns:
        ``(obs, state, reward, terminated, truncated, info)``; ``info`` holds ``success``,
        ``contact``, ``crash``, ``timeout`` (bool), ``status`` (the
        :class:`~morphquad.errors.ExitStatus` code), ``clearance`` (the step's least clearance
        to the wall, m: exact below ``params.exact_clearance_within``, a lower bound above)
        and ``reward_terms`` (a dict of :data:`REWARD_TERMS`). A step after the end keeps
        the state frozen.
    """
    action = jnp.asarray(action, state.goal_distance.dtype)
    sim, clearance = _physics(params, state, action, key)
    new = eqx.tree_at(lambda s: (s.sim, s.steps), state, (sim, state.steps + 1))
    now = true_observation(new)
    p = sim.plant.pos_w
    rel = p - state.episode.opening
    inside = (jnp.abs(rel[1]) < 0.5 * state.episode.width) & (
        jnp.abs(rel[2]) < 0.5 * state.episode.height
    )
    crossed = state.crossed | ((rel[0] >= 0) & inside)
    goal_distance = jnp.linalg.norm(now[16:19])
    contact = sim.status == _COLLISION
    tilt_cos = quat_to_rotmat(sim.plant.quat_wb)[2, 2]
    crash = (
        ((sim.status != _SUCCESS) & ~contact)
        | (p[2] > -0.05)  # the CoG within 5 cm of the ground (NED z = 0)
        | (tilt_cos < np.cos(np.deg2rad(params.crash_tilt_deg)))
    )
    success = crossed & (goal_distance < params.goal_radius) & ~contact & ~crash
    terminated = success | contact | crash
    timeout = (new.steps >= params.max_episode_steps) & ~terminated
    new = MorphGapState(
        sim=sim,
        episode=state.episode,
        buffer=jnp.concatenate([now[None], state.buffer[:-1]]),
        last_action=jnp.clip(action, -1.0, 1.0),
        steps=new.steps,
        crossed=crossed,
        goal_distance=goal_distance,
    )
    terms = _reward(params, state, new, success, contact | crash)
    reward = sum(terms.values(), jnp.zeros((), rel.dtype))
    info = {
        "success": success,
        "contact": contact,
        "crash": crash,
        "timeout": timeout,
        "status": sim.status,
        "clearance": clearance,
        "reward_terms": terms,
    }
    return observation(new), new, reward, terminated, timeout, info
