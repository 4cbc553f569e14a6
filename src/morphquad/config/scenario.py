"""The configuration dataclasses: observer, controller, initial conditions, noise, limits, scenario.

Every constructor validates its fields with the rules of :mod:`morphquad.config.validators` (the
same rules the TOML reader and the Monte-Carlo draws use) and names the field as
``Class.field`` in its :class:`~morphquad.errors.ConfigError`; the TOML reader renames it to the
file's dotted key. Choice lists are the ``Literal`` types below (``typing.get_args``).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from ..airframe import Airframe
from ..allocation import AbstractAllocator, allocator_from_name
from ..controllers import (
    AbstractChannelController,
    ADRCChannel,
    CascadeController,
    PDChannel,
)
from ..disturbances import DEFAULT_DRAG_COEFFS, ChannelDisturbance, ForceTorque, Wind
from ..errors import ConfigError
from ..morphing import AbstractMorphSchedule
from ..observers import ESO, AbstractObserver, GPIObserver, NonlinearESO, paper_gains
from ..plant import GRAVITY, IntegratorKind, PlantOptions
from ..references import AbstractReference
from ..world import World
from . import validators as v

__all__ = [
    "AXIS_NAMES",
    "AllocationKind",
    "AxisGains",
    "AllocationRows",
    "BMode",
    "ControllerConfig",
    "Discretization",
    "DivergenceLimits",
    "GainsKind",
    "InitialConditions",
    "LoopKind",
    "Mapping",
    "ObserverConfig",
    "ObserverKind",
    "RateSource",
    "Scenario",
    "SensorNoise",
    "check_morph",
]

ObserverKind = Literal["gpi", "eso", "nleso"]
Discretization = Literal["zoh", "euler"]
GainsKind = Literal["binomial", "paper"]
AttitudeKind = Literal["adrc", "pd"]
LoopKind = Literal["pd", "adrc"]
BMode = Literal["inertia", "paper", "nominal"]
RateSource = Literal["measured", "observer"]
Mapping = Literal["exact", "small_angle"]
AllocationKind = Literal["prioritized", "unbounded"]
AllocationRows = Literal["signed", "paper"]


@dataclasses.dataclass(frozen=True)
class ObserverConfig:
    """Observer settings.

    Attributes:
        kind: ``"gpi"`` (any order), ``"eso"`` (GPI with one extended state) or ``"nleso"``.
        extended_states: ``m`` for ``"gpi"`` (4 in the paper).
        bandwidth: ``w0`` (rad/s).
        discretization: ``"zoh"`` (exact, default) or ``"euler"``.
        gains: ``"binomial"`` or ``"paper"`` (the printed, unstable set; needs allow_unstable).
        allow_unstable: build an unstable design with a warning instead of an error.
    """

    kind: ObserverKind = "gpi"
    extended_states: int = 4
    bandwidth: float = 50.0
    discretization: Discretization = "zoh"
    gains: GainsKind = "binomial"
    allow_unstable: bool = False

    def __post_init__(self) -> None:
        c = "ObserverConfig"
        v.check_choice(self.kind, f"{c}.kind", ObserverKind)
        v.check_int(self.extended_states, f"{c}.extended_states", 1)
        v.check_number(self.bandwidth, f"{c}.bandwidth", v.POSITIVE, unit="rad/s")
        v.check_choice(self.discretization, f"{c}.discretization", Discretization)
        v.check_choice(self.gains, f"{c}.gains", GainsKind)
        v.check_bool(self.allow_unstable, f"{c}.allow_unstable")

    def build(self, dt: float) -> AbstractObserver:
        """The observer for sample time ``dt`` (s)."""
        if self.kind == "nleso":
            return NonlinearESO(bandwidth=self.bandwidth, dt=dt)
        if self.kind == "eso":
            return ESO(bandwidth=self.bandwidth, dt=dt, discretization=self.discretization)
        gains = paper_gains(self.bandwidth) if self.gains == "paper" else None
        m = 4 if self.gains == "paper" else self.extended_states
        return GPIObserver(
            extended_states=m,
            bandwidth=self.bandwidth,
            dt=dt,
            discretization=self.discretization,
            gains=gains,
            allow_unstable=self.allow_unstable,
        )

    def gains_at(self, bandwidth: float) -> Any:
        """Explicit gains of this design at another bandwidth (None: binomial)."""
        return paper_gains(bandwidth) if self.gains == "paper" else None


def _loop(value: Any, field: str, literal: Any) -> None:
    if isinstance(value, tuple | list):
        if len(value) != 3 or not all(isinstance(x, AbstractChannelController) for x in value):
            raise ConfigError(
                field,
                value,
                "three AbstractChannelController instances (one per channel)",
                "or one of " + ", ".join(map(repr, v.choices(literal))),
            )
        return
    v.check_choice(value, field, literal)


AXIS_NAMES = ("roll", "pitch", "yaw")
"""The attitude axes in channel order (the scenario file's ``[controller.roll]`` ... tables)."""


@dataclasses.dataclass(frozen=True)
class AxisGains:
    """One attitude axis's own gains, overriding the shared ones (None: the shared value).

    Attributes:
        kp: proportional gain (1/s^2), instead of :attr:`ControllerConfig.kp`.
        kd: derivative gain (1/s), instead of :attr:`ControllerConfig.kd`.
        observer_bandwidth: the axis observer's ``w0`` (rad/s), instead of the
            ``bandwidth`` of :attr:`ControllerConfig.observer` (an ``ObserverConfig``).
    """

    kp: float | None = None
    kd: float | None = None
    observer_bandwidth: float | None = None

    def __post_init__(self) -> None:
        for name, unit in (("kp", "1/s^2"), ("kd", "1/s"), ("observer_bandwidth", "rad/s")):
            value = getattr(self, name)
            if value is not None:
                v.check_number(value, f"AxisGains.{name}", v.POSITIVE, unit=unit)

    @property
    def empty(self) -> bool:
        """No value overridden."""
        return self.kp is None and self.kd is None and self.observer_bandwidth is None


def _check_axes(cfg: ControllerConfig) -> None:
    """Per-axis gains need a built-in attitude law (and, for a bandwidth, an ObserverConfig)."""
    f = "ControllerConfig.axes"
    axes = cfg.axes
    if not (
        isinstance(axes, tuple) and len(axes) == 3 and all(isinstance(a, AxisGains) for a in axes)
    ):
        raise ConfigError(
            f,
            axes,
            "three AxisGains (roll, pitch, yaw)",
            "e.g. (AxisGains(), AxisGains(kp=150.0), AxisGains())",
        )
    if all(a.empty for a in axes):
        return
    if not isinstance(cfg.attitude, str):
        raise ConfigError(
            f,
            axes,
            "per-axis gains only with a built-in attitude law ('adrc' or 'pd')",
            "set the gains of your own channel controllers directly",
        )
    if any(a.observer_bandwidth is not None for a in axes) and not (
        cfg.attitude == "adrc" and isinstance(cfg.observer, ObserverConfig)
    ):
        raise ConfigError(
            f,
            axes,
            "an observer bandwidth per axis only with attitude = 'adrc' and an observer "
            "configuration ([controller.observer])",
            "remove observer_bandwidth, or use the ADRC law",
        )


@dataclasses.dataclass(frozen=True)
class ControllerConfig:
    """Controller settings of a scenario (defaults: docs/paper-notes.md section 3 and C9, C13, C14).

    Attributes:
        attitude: ``"adrc"`` (Eq. 21 with :attr:`observer`) or ``"pd"`` (the paper's baseline).
        observer: the attitude channels' observer.
        kp, kd: attitude gains (1/s^2, 1/s); 100 and 20 in the paper.
        position: ``"pd"`` or ``"adrc"`` outer loop; gains ``position_kp``, ``position_kd``.
        position_observer: observer of the position channels when ``position = "adrc"``.
        b_mode: ``"inertia"``, ``"paper"`` or ``"nominal"`` (see CascadeController).
        rate_source: ``"measured"`` or ``"observer"`` rate for e' (C14).
        mapping: ``"exact"`` or ``"small_angle"`` (C13).
        max_tilt_deg: tilt limit (deg), in (0, 90).
        allocation: ``"prioritized"`` or ``"unbounded"`` (C12), or an
            :class:`~morphquad.allocation.AbstractAllocator` instance; ``allocation_rows``
            ``"signed"`` or ``"paper"`` (C11).
        monitors: passive observers run on every attitude channel beside the controller's, fed
            the same measurements and applied inputs (e.g. an ESO to compare with the GPI).
        axes: per-axis overrides (roll, pitch, yaw) of ``kp``, ``kd`` and the observer's
            bandwidth (:class:`AxisGains`; the file's ``[controller.roll]`` ... tables).

    Plugging in your own components: ``attitude`` (or ``position``) may be a tuple of three
    :class:`~morphquad.controllers.AbstractChannelController` instances (roll, pitch, yaw; or
    x, y, z), and ``observer`` may be any :class:`~morphquad.observers.AbstractObserver`
    instance used by the ADRC channels (see ``examples/``).
    """

    attitude: AttitudeKind | tuple[AbstractChannelController, ...] = "adrc"
    observer: ObserverConfig | AbstractObserver = ObserverConfig()
    kp: float = 100.0
    kd: float = 20.0
    position: LoopKind | tuple[AbstractChannelController, ...] = "pd"
    position_kp: float = 4.0
    position_kd: float = 4.0
    position_observer: ObserverConfig = ObserverConfig(kind="eso", bandwidth=10.0)
    b_mode: BMode = "inertia"
    rate_source: RateSource = "measured"
    mapping: Mapping = "exact"
    max_tilt_deg: float = 35.0
    allocation: AllocationKind | AbstractAllocator = "prioritized"
    allocation_rows: AllocationRows = "signed"
    monitors: tuple[ObserverConfig, ...] = ()
    axes: tuple[AxisGains, AxisGains, AxisGains] = (AxisGains(), AxisGains(), AxisGains())

    def __post_init__(self) -> None:
        c = "ControllerConfig"
        _loop(self.attitude, f"{c}.attitude", AttitudeKind)
        _loop(self.position, f"{c}.position", LoopKind)
        if not isinstance(self.observer, ObserverConfig | AbstractObserver):
            raise ConfigError(
                f"{c}.observer", self.observer, "an ObserverConfig or an AbstractObserver"
            )
        if not isinstance(self.position_observer, ObserverConfig):
            raise ConfigError(f"{c}.position_observer", self.position_observer, "an ObserverConfig")
        for name, unit in (
            ("kp", "1/s^2"),
            ("kd", "1/s"),
            ("position_kp", "1/s^2"),
            ("position_kd", "1/s"),
        ):
            v.check_number(getattr(self, name), f"{c}.{name}", v.POSITIVE, unit=unit)
        v.check_number(self.max_tilt_deg, f"{c}.max_tilt_deg", v.POSITIVE, unit="deg")
        if not self.max_tilt_deg < 90:
            raise ConfigError(
                f"{c}.max_tilt_deg", self.max_tilt_deg, "a tilt limit in (0, 90) deg", None
            )
        v.check_choice(self.b_mode, f"{c}.b_mode", BMode)
        v.check_choice(self.rate_source, f"{c}.rate_source", RateSource)
        v.check_choice(self.mapping, f"{c}.mapping", Mapping)
        if not isinstance(self.allocation, AbstractAllocator):
            v.check_choice(self.allocation, f"{c}.allocation", AllocationKind)
        v.check_choice(self.allocation_rows, f"{c}.allocation_rows", AllocationRows)
        if not isinstance(self.monitors, tuple) or not all(
            isinstance(m, ObserverConfig) for m in self.monitors
        ):
            raise ConfigError(f"{c}.monitors", self.monitors, "a tuple of ObserverConfig")
        _check_axes(self)

    def axis_values(self, i: int) -> tuple[Any, Any, Any]:
        """Attitude axis ``i``'s ``kp`` (1/s^2), ``kd`` (1/s) and observer (overrides applied)."""
        g = self.axes[i]
        obs = self.observer
        if g.observer_bandwidth is not None and isinstance(obs, ObserverConfig):
            obs = dataclasses.replace(obs, bandwidth=g.observer_bandwidth)
        kp = self.kp if g.kp is None else g.kp
        kd = self.kd if g.kd is None else g.kd
        return kp, kd, obs

    def build(self, airframe: Airframe, dt: float, gravity: float = GRAVITY) -> CascadeController:
        """The cascade controller for ``airframe``, sample time ``dt`` (s) and ``gravity`` (m/s^2).

        ``gravity`` is the plant's (:attr:`PlantOptions.gravity`, passed by
        :func:`~morphquad.sim.build_model`): the thrust feed-forward ``m (g - a_z)`` and the
        tilt mapping use it, so a vehicle on Mars hovers without a steady-state error.
        """

        def channel(kind: Any, kp: float, kd: float, obs: Any, angle: bool, i: int) -> Any:
            if isinstance(kind, tuple | list):  # the user's own channel controllers
                return kind[i]
            if kind == "pd":
                return PDChannel(kp, kd, angle=angle)
            observer = obs if isinstance(obs, AbstractObserver) else obs.build(dt)
            return ADRCChannel(observer, kp, kd, rate_source=self.rate_source, angle=angle)

        att = tuple(channel(self.attitude, *self.axis_values(i), i == 2, i) for i in range(3))
        pos = tuple(
            channel(
                self.position, self.position_kp, self.position_kd, self.position_observer, False, i
            )
            for i in range(3)
        )
        return CascadeController(
            airframe=airframe,
            attitude=att,
            position=pos,
            dt=dt,
            b_mode=self.b_mode,
            mapping=self.mapping,
            max_tilt=float(np.deg2rad(self.max_tilt_deg)),
            allocator=self.allocation
            if isinstance(self.allocation, AbstractAllocator)
            else allocator_from_name(self.allocation),
            allocation_rows=self.allocation_rows,
            gravity=float(gravity),
        )


@dataclasses.dataclass(frozen=True)
class InitialConditions:
    """Initial plant state (SI, NED/FRD), finite; rotors start at hover speed.

    Attributes:
        pos_w: m. vel_w: m/s. euler: ZYX Euler angles (rad). omega_b: body rates (rad/s).
        The arms start at ``morph(0)`` (checked against the airframe's limits by
        :class:`Scenario`).
    """

    pos_w: tuple[float, float, float] = (0.0, 0.0, 0.0)
    vel_w: tuple[float, float, float] = (0.0, 0.0, 0.0)
    euler: tuple[float, float, float] = (0.0, 0.0, 0.0)
    omega_b: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name, unit in (
            ("pos_w", "m"),
            ("vel_w", "m/s"),
            ("euler", "rad"),
            ("omega_b", "rad/s"),
        ):
            v.check_vector(getattr(self, name), f"InitialConditions.{name}", 3, v.FINITE, unit=unit)


class SensorNoise(eqx.Module):
    """Gaussian measurement noise standard deviations (0 = none), each >= 0.

    Attributes:
        position: m. velocity: m/s. angle: rad. rate: rad/s.
    """

    position: ArrayLike = eqx.field(converter=jnp.asarray, default=0.0)
    velocity: ArrayLike = eqx.field(converter=jnp.asarray, default=0.0)
    angle: ArrayLike = eqx.field(converter=jnp.asarray, default=0.0)
    rate: ArrayLike = eqx.field(converter=jnp.asarray, default=0.0)

    def __check_init__(self) -> None:
        for name, unit in (
            ("position", "m"),
            ("velocity", "m/s"),
            ("angle", "rad"),
            ("rate", "rad/s"),
        ):
            v.NONNEG.check(getattr(self, name), f"SensorNoise.{name}", unit=unit)


@dataclasses.dataclass(frozen=True)
class DivergenceLimits:
    """A run is ended as DIVERGED once it leaves these limits.

    Attributes:
        position: m from the origin. speed: m/s. rate: body rate (rad/s). tilt_deg: deg, (0, 180].
    """

    position: float = 1.0e3
    speed: float = 100.0
    rate: float = 60.0
    tilt_deg: float = 89.0

    def __post_init__(self) -> None:
        c = "DivergenceLimits"
        for name, unit in (
            ("position", "m"),
            ("speed", "m/s"),
            ("rate", "rad/s"),
            ("tilt_deg", "deg"),
        ):
            v.check_number(getattr(self, name), f"{c}.{name}", v.POSITIVE, unit=unit)
        if self.tilt_deg > 180:
            raise ConfigError(f"{c}.tilt_deg", self.tilt_deg, "a tilt in (0, 180] deg", None)


@functools.cache
def _default_arm_limits() -> tuple[float, float]:
    from ..airframe import load_airframe

    af = load_airframe("default")
    return float(af.arm_min), float(af.arm_max)


_MORPH_ANGLE_FIELDS = {"angles": "angles_deg", "start": "start_deg", "end": "end_deg"}


def check_morph(
    morph: AbstractMorphSchedule,
    arm_min: float | np.ndarray,
    arm_max: float | np.ndarray,
    duration: float,
    source: str | None = None,
) -> None:
    """The arm angles a schedule commands are finite and within ``[arm_min, arm_max]`` (rad).

    The limits are a scalar or one per arm, shape (4,) (the message then names the arm).

    The built-in schedules stay between their angle fields (``angles``, ``start``, ``end``: the
    ramps are monotone blends), so those fields are checked and named (``morph.end_deg``); any
    other schedule is sampled at 201 times over ``[0, duration]`` (field ``morph``).
    """
    if v.is_tracer(morph):
        return
    names = [
        n
        for n in _MORPH_ANGLE_FIELDS
        if isinstance(getattr(morph, n, None), jax.Array | np.ndarray)
    ]
    for n in names:
        v.check_arm_angles(
            getattr(morph, n), f"morph.{_MORPH_ANGLE_FIELDS[n]}", arm_min, arm_max, source
        )
    if not names:
        ts = jnp.linspace(0.0, duration, 201)
        v.check_arm_angles(jax.vmap(morph)(ts), "morph", arm_min, arm_max, source)


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A complete simulation case. Build one in code or with :func:`morphquad.load_scenario`.

    Attributes:
        name: scenario name; description: free text.
        airframe: the simulated vehicle (also the controller's model unless
            ``controller_airframe`` is given).
        duration: simulated time (s). dt: control and plant sample time (s), in (0, 0.05]
            and at most ``duration``.
        plant_substeps: integrator steps per control sample (``plant.integrator``).
        initial: initial state; the arms start at ``morph(0)``.
        reference: position/yaw reference.
        morph: arm-angle command schedule (the servo follows it within its limits); its angles
            must be finite and within the airframe's arm limits.
        disturbance: channel angular-acceleration disturbances (rad/s^2).
        force_torque: external force and torque (N, N m) in body or world frame.
        wind: wind model acting through the linear drag ``drag_coeffs`` (N s/m, body axes).
        noise: sensor noise; seed: its random seed (also of the turbulence).
        controller: controller settings.
        plant: plant modelling options (its ``gravity`` also reaches the controller).
        limits: divergence limits.
        controller_airframe: the controller's model of the vehicle (model mismatch studies).
        world: walls, boxes and ground (:class:`~morphquad.world.World`); the vehicle's
            clearance to them is logged every sample and a contact ends the run with
            :attr:`~morphquad.errors.ExitStatus.COLLISION`. None (or an empty world): no
            check, the run is the same as without.
    """

    name: str = "custom"
    airframe: Airframe | None = None
    duration: float = 10.0
    dt: float = 1e-3
    plant_substeps: int = 1
    initial: InitialConditions = InitialConditions()
    reference: AbstractReference | None = None
    morph: AbstractMorphSchedule | None = None
    disturbance: ChannelDisturbance = dataclasses.field(default_factory=ChannelDisturbance)
    force_torque: ForceTorque = dataclasses.field(default_factory=ForceTorque)
    wind: Wind | None = None
    drag_coeffs: tuple[float, float, float] = DEFAULT_DRAG_COEFFS
    noise: SensorNoise = dataclasses.field(default_factory=SensorNoise)
    seed: int = 0
    controller: ControllerConfig = ControllerConfig()
    plant: PlantOptions = PlantOptions()
    limits: DivergenceLimits = DivergenceLimits()
    controller_airframe: Airframe | None = None
    description: str = ""
    world: World | None = None

    def __post_init__(self) -> None:
        v.check_str(self.name, "name")
        v.check_str(self.description, "description")
        v.check_number(self.duration, "duration", v.POSITIVE, unit="s")
        v.check_number(self.dt, "dt", v.POSITIVE, unit="s")
        if not self.dt <= 0.05:
            raise ConfigError("dt", self.dt, "a sample time in (0, 0.05] s", "e.g. dt = 0.001")
        if self.dt > self.duration:
            raise ConfigError("dt", self.dt, f"a sample time <= duration = {self.duration} s")
        v.check_int(self.plant_substeps, "plant_substeps", 1)
        v.check_int(self.seed, "seed", 0)
        v.check_vector(self.drag_coeffs, "drag_coeffs", 3, v.NONNEG, unit="N s/m")
        v.check_number(self.plant.gravity, "plant.gravity", v.POSITIVE, unit="m/s^2")
        v.check_choice(self.plant.integrator, "plant.integrator", IntegratorKind)
        for name, cls in (
            ("initial", InitialConditions),
            ("controller", ControllerConfig),
            ("limits", DivergenceLimits),
            ("noise", SensorNoise),
        ):
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(name, getattr(self, name), f"a {cls.__name__}")
        if self.world is not None and not isinstance(self.world, World):
            raise ConfigError(
                "world",
                self.world,
                "a morphquad.world.World (or None for no obstacles)",
                "build one with World(walls=[...]) or a [world] table in the scenario file",
            )
        for name in ("airframe", "controller_airframe"):
            af = getattr(self, name)
            if af is not None and not isinstance(af, Airframe):
                raise ConfigError(name, af, "an Airframe (or None for the default preset)")
        if self.morph is not None:
            if self.airframe is not None:  # a stacked airframe: the narrowest limits (per arm)
                batch = tuple(range(np.ndim(self.airframe.body_mass)))
                lo = np.max(np.asarray(self.airframe.arm_min), axis=batch)
                hi = np.min(np.asarray(self.airframe.arm_max), axis=batch)
            else:
                lo, hi = _default_arm_limits()
            check_morph(self.morph, lo, hi, self.duration)

    @property
    def n_steps(self) -> int:
        """Number of control samples."""
        return int(round(self.duration / self.dt))

    def replace(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)
