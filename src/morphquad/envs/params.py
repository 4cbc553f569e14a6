"""The parameters of MorphGap: :class:`MorphGapParams` (task, randomisation, action mode, reward).

Frames and units: NED world frame (north x, east y, down z), FRD body frame, SI units; the
wall's normal points north (the vehicle flies north through it). Every range ``(lo, hi)`` is
drawn uniformly per episode (``lo == hi`` fixes the value).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Literal

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..airframe import Airframe, load_airframe
from ..config.scenario import (
    ControllerConfig,
    DivergenceLimits,
    InitialConditions,
    ObserverConfig,
    Scenario,
)
from ..config.validators import (
    FINITE,
    NONNEG,
    POSITIVE,
    Rule,
    check_bool,
    check_choice,
    check_int,
    check_number,
    check_str,
)
from ..disturbances import Wind
from ..errors import ConfigError
from ..morphing import Hold
from ..references import Setpoints
from ..sim.model import SimModel, build_model
from ..world import Wall, World

__all__ = ["ActionMode", "Layout", "MorphGapParams", "RewardWeights", "task_scenario"]

ActionMode = Literal["position", "rates"]
"""``"position"``: set points through the full cascade; ``"rates"``: body rates and collective
thrust through the inner attitude loop (docs/morphgap.md, "Actions")."""

Layout = Literal["array", "scalar"]
"""How a step's control samples are laid out for XLA: ``"array"``, the model's small arrays as
they are; ``"scalar"``, the loop of control samples through
:func:`morphquad.scalarize.scan_scalarized` (every 3-vector and matrix split into scalars, so a
``vmap``-ed batch runs as contiguous per-component arrays: faster batches, longer compilation;
the same values to rounding and the same ``jax.grad``: docs/morphgap.md, "Throughput")."""

POSITION_ESO_BANDWIDTH = 5.0
"""Bandwidth of the position loop's ESO (rad/s)."""

X_SHAPE = float(np.deg2rad(45.0))
"""The X shape's arm angle (rad): the start shape, and the rigid variant's only shape."""


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """The weights of the reward's named terms (docs/morphgap.md, "Reward").

    Attributes:
        progress: per metre of distance to the goal gained over the step (1/m).
        alignment: per metre of distance from the opening's axis per second, before the
            wall (1/(m s)).
        rate: per (rad/s)^2 of body rate per second (s/rad^2).
        success: once, on success.
        crash: once, on a contact or a crash (subtracted).
    """

    progress: float = 1.0
    alignment: float = 0.5
    rate: float = 0.01
    success: float = 10.0
    crash: float = 10.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            check_number(getattr(self, f.name), f"RewardWeights.{f.name}", NONNEG)


def _range(value: object, field: str, rule: Rule, unit: str = "") -> tuple[float, float]:
    """A ``(lo, hi)`` pair of numbers passing ``rule`` with ``lo <= hi``."""
    if not isinstance(value, tuple | list) or len(value) != 2:
        raise ConfigError(field, value, f"a pair (lo, hi) ({unit})", "write e.g. (0.3, 0.35)")
    lo = check_number(value[0], f"{field}[0]", rule, unit=unit)
    hi = check_number(value[1], f"{field}[1]", rule, unit=unit)
    if lo > hi:
        raise ConfigError(field, [lo, hi], "lo <= hi", "swap the two values")
    return lo, hi


class MorphGapParams(eqx.Module):
    """Everything that defines a MorphGap task; validated at construction (:class:`ConfigError`).

    Geometry (drawn per episode): the start hover is at NED ``(0, 0, -start_height)``; the wall's
    plane lies ``wall_distance`` north of it; the opening (a window ``width`` x ``height``) is
    centred ``lateral_offset`` east and ``vertical_offset`` down of the start; the goal is
    ``goal_distance`` north of the opening's centre, reached within ``goal_radius``.

    Attributes:
        width_range: opening width (m); the X span of the reference vehicle is 381 mm.
        height_range: opening height (m).
        lateral_offset_range: opening centre east of the start (m).
        vertical_offset_range: opening centre below the start (m, NED down).
        wall_distance_range: start to the wall's mid-plane along north (m).
        wall_thickness: m. goal_distance: opening centre to goal along north (m).
        goal_radius: m. start_height: start above the ground (m; ground at NED z = 0).
        start_position_noise, start_velocity_noise: std of the start's position (m) and
            velocity (m/s) about hover, each axis.
        mass_scale_range: factor on the body mass (the controller keeps the nominal one).
        inertia_scale_range: factor on the body inertia (the controller keeps the nominal one).
        rotor_lag_range: first-order rotor time constant (s); the controller's model has the
            range's middle.
        observation_delay_range: delay of the agent's observation (s), rounded to whole agent
            steps; at most ``max_observation_delay``.
        max_observation_delay: the delay buffer's length (s, static).
        gust_speed_range: peak of a 1-cosine horizontal gust (m/s), random heading; it acts
            through the linear rotor drag ``drag_coeffs`` (N s/m, body axes).
        gust_duration_range: s; the gust starts uniformly within the episode's first 4 s.
        action_mode: :data:`ActionMode`.
        layout: :data:`Layout` (static): ``"scalar"`` for batches (vector envs, training),
            ``"array"`` (the default) compiles in about half the time.
        rigid: freeze the arms at the X shape (no arm actions).
        exact_clearance_within: the wall clearance's exact step runs where a part's bound is
            below this (m, static; :func:`morphquad.sim.collision.sample_clearance`). Every
            value >= 0 gives the same contacts, hence the same episodes; ``info["clearance"]``
            is exact below it and a lower bound above. The default 0 runs the exact step only
            where a bound is negative (a contact is possible): the simulator's 0.5 m costs a
            third of the throughput where envs fly through the opening (docs/decisions.md).
        agent_dt: agent step (s). control_dt: inner-loop sample (s). physics_substeps: RK4
            steps per control sample (physics at ``physics_substeps / control_dt`` Hz).
        max_episode_steps: agent steps before truncation.
        position_scale: position mode: the set point offset at action 1 (m).
        max_rate: rates mode: the body-rate command at action 1 (rad/s).
        thrust_range: rates mode: thrust ``m g (1 + thrust_range a)`` (nominal mass).
        crash_tilt_deg: a tilt beyond this ends the episode (deg).
        reward: :class:`RewardWeights`.
        airframe: the vehicle's preset name (static).
        template: the :class:`~morphquad.sim.SimModel` every episode starts from (built at
            construction: ADRC + GPI(m = 4, w0 = 50) attitude, PD position loop, the world of
            one window; the per-episode values replace its leaves). Built from the other fields
            at every construction (a value passed is replaced).
    """

    width_range: tuple[float, float] = eqx.field(static=True, default=(0.30, 0.37))
    height_range: tuple[float, float] = eqx.field(static=True, default=(0.15, 0.30))
    lateral_offset_range: tuple[float, float] = eqx.field(static=True, default=(-0.3, 0.3))
    vertical_offset_range: tuple[float, float] = eqx.field(static=True, default=(-0.2, 0.2))
    wall_distance_range: tuple[float, float] = eqx.field(static=True, default=(1.5, 2.5))
    wall_thickness: float = eqx.field(static=True, default=0.05)
    goal_distance: float = eqx.field(static=True, default=1.0)
    goal_radius: float = eqx.field(static=True, default=0.25)
    start_height: float = eqx.field(static=True, default=1.5)
    start_position_noise: float = eqx.field(static=True, default=0.02)
    start_velocity_noise: float = eqx.field(static=True, default=0.02)
    mass_scale_range: tuple[float, float] = eqx.field(static=True, default=(0.9, 1.1))
    inertia_scale_range: tuple[float, float] = eqx.field(static=True, default=(0.85, 1.15))
    rotor_lag_range: tuple[float, float] = eqx.field(static=True, default=(0.005, 0.025))
    observation_delay_range: tuple[float, float] = eqx.field(static=True, default=(0.0, 0.04))
    max_observation_delay: float = eqx.field(static=True, default=0.08)
    gust_speed_range: tuple[float, float] = eqx.field(static=True, default=(0.0, 1.0))
    gust_duration_range: tuple[float, float] = eqx.field(static=True, default=(0.5, 2.0))
    drag_coeffs: tuple[float, float, float] = eqx.field(static=True, default=(0.2, 0.2, 0.05))
    action_mode: ActionMode = eqx.field(static=True, default="position")
    layout: Layout = eqx.field(static=True, default="array")
    rigid: bool = eqx.field(static=True, default=False)
    exact_clearance_within: float = eqx.field(static=True, default=0.0)
    agent_dt: float = eqx.field(static=True, default=0.02)
    control_dt: float = eqx.field(static=True, default=0.002)
    physics_substeps: int = eqx.field(static=True, default=2)
    max_episode_steps: int = eqx.field(static=True, default=400)
    position_scale: float = eqx.field(static=True, default=1.0)
    max_rate: float = eqx.field(static=True, default=3.0)
    thrust_range: float = eqx.field(static=True, default=1.0)
    crash_tilt_deg: float = eqx.field(static=True, default=60.0)
    reward: RewardWeights = eqx.field(static=True, default=RewardWeights())
    airframe: str = eqx.field(static=True, default="default")
    template: SimModel = None  # type: ignore[assignment]  # built by __post_init__

    def __post_init__(self) -> None:
        self._validate()
        self.template = _template(self)

    def _validate(self) -> None:
        p = "MorphGapParams"
        for name, rule, unit in (
            ("width_range", POSITIVE, "m"),
            ("height_range", POSITIVE, "m"),
            ("lateral_offset_range", FINITE, "m"),
            ("vertical_offset_range", FINITE, "m"),
            ("wall_distance_range", POSITIVE, "m"),
            ("mass_scale_range", POSITIVE, ""),
            ("inertia_scale_range", POSITIVE, ""),
            ("rotor_lag_range", NONNEG, "s"),
            ("observation_delay_range", NONNEG, "s"),
            ("gust_speed_range", NONNEG, "m/s"),
            ("gust_duration_range", POSITIVE, "s"),
        ):
            _range(getattr(self, name), f"{p}.{name}", rule, unit)
        for name, unit in (
            ("wall_thickness", "m"),
            ("goal_radius", "m"),
            ("start_height", "m"),
            ("agent_dt", "s"),
            ("control_dt", "s"),
            ("position_scale", "m"),
            ("max_rate", "rad/s"),
            ("thrust_range", ""),
            ("crash_tilt_deg", "deg"),
        ):
            check_number(getattr(self, name), f"{p}.{name}", POSITIVE, unit=unit)
        for name, unit in (
            ("goal_distance", "m"),
            ("start_position_noise", "m"),
            ("start_velocity_noise", "m/s"),
            ("max_observation_delay", "s"),
            ("exact_clearance_within", "m"),
        ):
            check_number(getattr(self, name), f"{p}.{name}", NONNEG, unit=unit)
        check_choice(self.action_mode, f"{p}.action_mode", ActionMode)
        check_choice(self.layout, f"{p}.layout", Layout)
        check_bool(self.rigid, f"{p}.rigid")
        check_int(self.physics_substeps, f"{p}.physics_substeps", 1)
        check_int(self.max_episode_steps, f"{p}.max_episode_steps", 1)
        check_str(self.airframe, f"{p}.airframe")
        if not isinstance(self.reward, RewardWeights):
            raise ConfigError(f"{p}.reward", self.reward, "a RewardWeights")
        if len(self.drag_coeffs) != 3:
            raise ConfigError(f"{p}.drag_coeffs", self.drag_coeffs, "3 numbers (N s/m)")
        for i, c in enumerate(self.drag_coeffs):
            check_number(c, f"{p}.drag_coeffs[{i}]", NONNEG, unit="N s/m")
        self._validate_timing()

    def _validate_timing(self) -> None:
        p = "MorphGapParams"
        ratio = self.agent_dt / self.control_dt
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError(
                f"{p}.agent_dt",
                self.agent_dt,
                f"a whole multiple of control_dt = {self.control_dt} s",
                f"use agent_dt = {max(round(ratio), 1) * self.control_dt:g} s",
            )
        if self.observation_delay_range[1] > self.max_observation_delay + 1e-12:
            raise ConfigError(
                f"{p}.observation_delay_range",
                self.observation_delay_range,
                f"at most max_observation_delay = {self.max_observation_delay} s",
                "raise max_observation_delay or lower the range",
            )
        if self.width_range[1] >= 40.0 or self.height_range[1] >= 40.0:
            raise ConfigError(f"{p}.width_range", self.width_range, "openings under 40 m")

    @property
    def samples_per_step(self) -> int:
        """Control samples per agent step."""
        return round(self.agent_dt / self.control_dt)

    @property
    def delay_buffer(self) -> int:
        """Entries of the observation-delay buffer (the largest delay in agent steps, plus 1)."""
        return round(self.max_observation_delay / self.agent_dt) + 1

    @property
    def action_dim(self) -> int:
        """Length of the action vector: 3 (position) or 4 (rates), plus 4 arm commands."""
        return (3 if self.action_mode == "position" else 4) + (0 if self.rigid else 4)

    @property
    def obs_dim(self) -> int:
        """Length of the observation vector (docs/morphgap.md, "Observations")."""
        return 21 + self.action_dim

    def vehicle(self) -> Airframe:
        """The nominal airframe (the preset :attr:`airframe`)."""
        return self.template.airframe


def _template(params: MorphGapParams) -> SimModel:
    """The model every episode starts from (nominal vehicle, a placeholder opening)."""
    af = load_airframe(params.airframe)
    if not bool(np.all((np.asarray(af.arm_min) <= X_SHAPE) & (np.asarray(af.arm_max) >= X_SHAPE))):
        raise ConfigError(
            "MorphGapParams.airframe", params.airframe, "an airframe whose arm range holds 45 deg"
        )
    wall = Wall(
        center_ned=jnp.asarray([2.0, 0.0, -params.start_height]),
        width=jnp.asarray(params.width_range[0]),
        height=jnp.asarray(params.height_range[0]),
        thickness=jnp.asarray(params.wall_thickness),
        kind="window",
    )
    start = (0.0, 0.0, -params.start_height)
    # the controller models the rotor lag at the middle of the drawn range (a nominal motor)
    lag = 0.5 * (params.rotor_lag_range[0] + params.rotor_lag_range[1])
    ctrl_af = af.with_options(rotor_time_constant=jnp.asarray(lag, af.body_mass.dtype))
    return build_model(task_scenario(params, af, ctrl_af, wall, start, np.full(4, X_SHAPE)))


def task_scenario(
    params: MorphGapParams,
    airframe: Airframe,
    controller_airframe: Airframe,
    wall: Wall,
    set_point: Sequence[float] | np.ndarray,
    arms: np.ndarray,
    *,
    duration: float | None = None,
    initial: InitialConditions | None = None,
    wind: Wind | None = None,
) -> Scenario:
    """The :class:`~morphquad.config.scenario.Scenario` of a MorphGap episode, for ``simulate``.

    The episode flown with a constant ``set_point`` (m, NED, (3,)) and arm command ``arms``
    (rad, (4,)) from ``initial`` (None: at rest at the set point) for ``duration`` s (None:
    the episode's limit), in ``wind`` (None: still air, no drag). The controller (ADRC + GPI(m = 4, w0 = 50) attitude, ADRC + ESO position loop), the
    timing, the drag and the crash tilt are the task's; ``airframe`` is the simulated vehicle,
    ``controller_airframe`` the controller's model of it.
    """
    return Scenario(
        name="morphgap",
        airframe=airframe,
        controller_airframe=controller_airframe,
        duration=params.agent_dt * params.max_episode_steps if duration is None else duration,
        dt=params.control_dt,
        plant_substeps=params.physics_substeps,
        initial=InitialConditions(pos_w=tuple(set_point)) if initial is None else initial,
        reference=Setpoints([0.0], [list(map(float, set_point))]),
        morph=Hold(jnp.asarray(arms, float)),
        drag_coeffs=params.drag_coeffs,
        wind=wind,
        controller=ControllerConfig(
            attitude="adrc",
            observer=ObserverConfig(kind="gpi", extended_states=4, bandwidth=50.0),
            kp=100.0,
            kd=20.0,
            position="adrc",
            position_kp=4.0,
            position_kd=4.0,
            position_observer=ObserverConfig(kind="eso", bandwidth=POSITION_ESO_BANDWIDTH),
        ),
        limits=DivergenceLimits(position=100.0, speed=20.0, tilt_deg=params.crash_tilt_deg),
        world=World(walls=(wall,)),
    )
