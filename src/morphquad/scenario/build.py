"""Scenario building: :func:`scenario_from_dict` and the builder of each section.

Every builder validates its table (unknown keys, types, values) and converts degrees to SI units.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..airframe import Airframe, airframe_from_dict, load_airframe
from ..config.scenario import (
    AXIS_NAMES,
    AxisGains,
    ControllerConfig,
    DivergenceLimits,
    InitialConditions,
    ObserverConfig,
    Scenario,
    SensorNoise,
)
from ..config.validators import NONNEG, check_choice, check_number
from ..disturbances import (
    DEFAULT_DRAG_COEFFS,
    AbstractSignal,
    ChannelDisturbance,
    ForceTorque,
    Wind,
    signal_from_config,
    wind_from_config,
)
from ..errors import ConfigError, unknown_key_error
from ..morphing import AbstractMorphSchedule, schedule_from_config
from ..planning import Plan, PlanningError, plan_from_config, plan_to_scenario
from ..plant import IntegratorKind, PlantOptions
from ..references import AbstractReference, Circle, Setpoints, Waypoints
from ..world import world_from_dict
from .schema import (
    _AXIS,
    _AXIS_UNITS,
    _CONTROLLER,
    _CONTROLLER_ENUMS,
    _CONTROLLER_NUMBERS,
    _INITIAL,
    _LIMITS,
    _NOISE,
    _OBSERVER,
    _OBSERVER_ENUMS,
    _PLANT,
    _REFERENCE,
    _TOP,
    _boolean,
    _deg3,
    _enum,
    _integer,
    _named,
    _number,
    _numbers,
    _require,
    _string,
    _table,
    _vec3,
    _vector,
)

__all__ = ["planned_scenario_from_dict", "scenario_from_dict"]

# --------------------------------------------------------------------------------------------
# Sections


def _airframe(value: Any, field: str, source: str | None, base: Path | None) -> Airframe:
    """A preset name, a TOML path (relative to the scenario file) or an inline table."""
    if isinstance(value, Mapping):
        return airframe_from_dict(dict(value), source=f"{source or 'scenario'} [{field}]")
    if not isinstance(value, str):
        raise ConfigError(
            field,
            value,
            "a preset name, a path to an airframe TOML file, or an inline [airframe] table",
            None,
            source,
        )
    looks_like_path = value.endswith(".toml") or "/" in value or "\\" in value
    if looks_like_path:
        path = Path(value)
        if not path.is_absolute() and base is not None:
            path = base / path
        if not path.is_file():
            raise ConfigError(
                field,
                value,
                "an existing airframe TOML file (relative paths start at the scenario file)",
                f"no file at {path}",
                source,
            )
        return load_airframe(path)
    try:
        return load_airframe(value)
    except ConfigError as err:
        raise ConfigError(field, err.value, err.expected, err.fix, source) from err


def _initial(cfg: Any, source: str | None) -> InitialConditions:
    sec = "initial"
    c = _table(cfg, sec, _INITIAL, source)
    kw: dict[str, Any] = {}
    if "pos_m" in c:
        kw["pos_w"] = _vec3(c["pos_m"], f"{sec}.pos_m", source)
    if "vel_m_s" in c:
        kw["vel_w"] = _vec3(c["vel_m_s"], f"{sec}.vel_m_s", source)
    if "euler_deg" in c:
        kw["euler"] = _deg3(c["euler_deg"], f"{sec}.euler_deg", source)
    if "omega_deg_s" in c:
        kw["omega_b"] = _deg3(c["omega_deg_s"], f"{sec}.omega_deg_s", source)
    keys = {"pos_w": "pos_m", "vel_w": "vel_m_s", "euler": "euler_deg", "omega_b": "omega_deg_s"}
    with _named(sec, source, keys):
        return InitialConditions(**kw)


def _reference(cfg: Any, source: str | None) -> AbstractReference:
    sec = "reference"
    if not isinstance(cfg, Mapping):
        raise ConfigError(sec, cfg, "a table [reference]", None, source)
    kind = _enum(
        _require(cfg, "kind", sec, source, '"setpoints"'), f"{sec}.kind", list(_REFERENCE), source
    )
    required, optional = _REFERENCE[kind]
    _table(cfg, sec, ("kind", *required, *optional), source)
    for key in required:
        _require(cfg, key, sec, source, "...")
    if kind == "circle":
        center = _vec3(cfg["center_m"], f"{sec}.center_m", source)
        radius = _number(cfg["radius_m"], f"{sec}.radius_m", source, positive=True, unit="m")
        period = _number(cfg["period_s"], f"{sec}.period_s", source, positive=True, unit="s")
        yaw = math.radians(_number(cfg.get("yaw_deg", 0.0), f"{sec}.yaw_deg", source, unit="deg"))
        return Circle(np.asarray(center), radius, period, yaw)
    times = _numbers(cfg["times"], f"{sec}.times", source)
    if any(b <= a for a, b in zip(times, times[1:], strict=False)):
        raise ConfigError(f"{sec}.times", times, "strictly increasing times in s", None, source)
    pos = cfg["positions_m"]
    if not isinstance(pos, list) or len(pos) != len(times):
        raise ConfigError(
            f"{sec}.positions_m",
            pos,
            f"a list of {len(times)} NED positions [x, y, z] in m, one per time",
            None,
            source,
        )
    positions = [_vec3(p, f"{sec}.positions_m[{i}]", source) for i, p in enumerate(pos)]
    yaw_list = [0.0] * len(times)
    if "yaw_deg" in cfg:
        yaw_list = _numbers(cfg["yaw_deg"], f"{sec}.yaw_deg", source)
        if len(yaw_list) != len(times):
            raise ConfigError(
                f"{sec}.yaw_deg", cfg["yaw_deg"], f"{len(times)} yaw angles in deg, one per time",
                None, source,
            )  # fmt: skip
    yaw_rad = [math.radians(y) for y in yaw_list]
    cls = Setpoints if kind == "setpoints" else Waypoints
    return cls(times, positions, yaw_rad)


def _channel_disturbance(cfg: Any, source: str | None) -> ChannelDisturbance:
    """``[disturbance.roll|pitch|yaw]`` signal tables (rad/s^2); a missing channel is zero."""
    sec = "disturbance"
    c = _table(cfg, sec, ("roll", "pitch", "yaw"), source)
    sigs: dict[str, AbstractSignal] = {
        k: signal_from_config(v, f"{sec}.{k}", source) for k, v in c.items()
    }
    return ChannelDisturbance(**sigs)


def _force_torque(cfg: Any, source: str | None) -> ForceTorque:
    """``[force_torque]``: ``frame`` and lists of 3 signal tables ``force`` (N), ``torque`` (N m)."""
    sec = "force_torque"
    c = _table(cfg, sec, ("frame", "force", "torque"), source)
    frame = _enum(c.get("frame", "body"), f"{sec}.frame", ("body", "world"), source)
    parts: dict[str, tuple[AbstractSignal, ...]] = {}
    for name in ("force", "torque"):
        if name not in c:
            continue
        lst = c[name]
        if not isinstance(lst, list) or len(lst) != 3:
            raise ConfigError(
                f"{sec}.{name}",
                lst,
                "a list of 3 signal tables (x, y, z)",
                'e.g. [{kind = "zero"}, {kind = "step", amplitude = 0.5}, {kind = "zero"}]',
                source,
            )
        parts[name] = tuple(
            signal_from_config(s, f"{sec}.{name}[{i}]", source) for i, s in enumerate(lst)
        )
    return ForceTorque(frame=frame, **parts)  # type: ignore[arg-type]


def _noise(cfg: Any, source: str | None) -> SensorNoise:
    sec = "noise"
    c = _table(cfg, sec, _NOISE, source)

    def get(key: str, unit: str) -> float:  # the rule of SensorNoise, in the file's unit
        return check_number(c.get(key, 0.0), f"{sec}.{key}", NONNEG, source, unit)

    keys = {"position": "position_m", "velocity": "velocity_m_s"}
    keys.update(angle="angle_deg", rate="rate_deg_s")
    with _named(sec, source, keys):
        return SensorNoise(
            position=get("position_m", "m"),
            velocity=get("velocity_m_s", "m/s"),
            angle=math.radians(get("angle_deg", "deg")),
            rate=math.radians(get("rate_deg_s", "deg/s")),
        )


def _limits(cfg: Any, source: str | None) -> DivergenceLimits:
    sec = "limits"
    c = _table(cfg, sec, _LIMITS, source)
    d = DivergenceLimits()
    keys = {"position": "position_m", "speed": "speed_m_s", "rate": "rate_rad_s"}
    kw = {
        attr: _number(c.get(key, getattr(d, attr)), f"{sec}.{key}", source)
        for attr, key in (*keys.items(), ("tilt_deg", "tilt_deg"))
    }
    with _named(sec, source, keys):
        return DivergenceLimits(**kw)


def _plant(cfg: Any, source: str | None) -> PlantOptions:
    sec = "plant"
    c = _table(cfg, sec, _PLANT, source)
    d = PlantOptions()
    return PlantOptions(
        inertia_rate=_boolean(c.get("inertia_rate", d.inertia_rate), f"{sec}.inertia_rate", source),
        internal_momentum=_boolean(
            c.get("internal_momentum", d.internal_momentum), f"{sec}.internal_momentum", source
        ),
        gravity=_number(
            c.get("gravity", d.gravity), f"{sec}.gravity", source, positive=True, unit="m/s^2"
        ),
        integrator=check_choice(
            c.get("integrator", d.integrator), f"{sec}.integrator", IntegratorKind, source
        ),  # type: ignore[arg-type]
    )


def _observer(cfg: Any, sec: str, default: ObserverConfig, source: str | None) -> ObserverConfig:
    c = _table(cfg, sec, _OBSERVER, source)
    # TOML keys are the attribute names; the constructor validates (choices, ranges)
    kw: dict[str, Any] = {key: c[key] for key in (*_OBSERVER_ENUMS, "extended_states") if key in c}
    if "bandwidth" in c:
        kw["bandwidth"] = _number(c["bandwidth"], f"{sec}.bandwidth", source, unit="rad/s")
    if "allow_unstable" in c:
        kw["allow_unstable"] = _boolean(c["allow_unstable"], f"{sec}.allow_unstable", source)
    with _named(sec, source):
        return ObserverConfig(**{**_asdict(default), **kw})


def _asdict(obs: ObserverConfig) -> dict[str, Any]:
    import dataclasses

    return dataclasses.asdict(obs)


def _controller(cfg: Any, source: str | None) -> ControllerConfig:
    sec = "controller"
    c = _table(cfg, sec, _CONTROLLER, source)
    d = ControllerConfig()
    kw: dict[str, Any] = {}
    kw.update({key: c[key] for key in _CONTROLLER_ENUMS if key in c})  # checked by the class
    for key in _CONTROLLER_NUMBERS:
        if key in c:
            kw[key] = _number(c[key], f"{sec}.{key}", source)
    if "observer" in c:
        kw["observer"] = _observer(c["observer"], f"{sec}.observer", d.observer, source)  # type: ignore[arg-type]
    if "position_observer" in c:
        kw["position_observer"] = _observer(
            c["position_observer"], f"{sec}.position_observer", d.position_observer, source
        )
    if "monitors" in c:
        mons = c["monitors"]
        if not isinstance(mons, list):
            raise ConfigError(
                f"{sec}.monitors",
                mons,
                "an array of tables [[controller.monitors]]",
                "write each monitor as a [[controller.monitors]] table",
                source,
            )
        kw["monitors"] = tuple(
            _observer(m, f"{sec}.monitors[{i}]", ObserverConfig(), source)
            for i, m in enumerate(mons)
        )
    axes = _axes(c, sec, source)
    if axes is not None:
        kw["axes"] = axes
    with _named(sec, source, {"axes": "roll/pitch/yaw"}):
        return ControllerConfig(**kw)


def _axes(c: Mapping[str, Any], sec: str, source: str | None) -> tuple[AxisGains, ...] | None:
    """The ``[controller.roll]``, ``[controller.pitch]``, ``[controller.yaw]`` tables, if any."""
    if not any(name in c for name in AXIS_NAMES):
        return None
    out = []
    for name in AXIS_NAMES:
        sub = f"{sec}.{name}"
        t = _table(c.get(name, {}), sub, _AXIS, source)
        kw = {k: _number(t[k], f"{sub}.{k}", source, unit=_AXIS_UNITS[k]) for k in _AXIS if k in t}
        with _named(sub, source):
            out.append(AxisGains(**kw))
    return tuple(out)


def _base_dir(source: str | None, base_dir: str | Path | None) -> Path | None:
    """The folder a relative airframe path is resolved against (None: the working directory)."""
    if base_dir is not None:
        return Path(base_dir)
    if source is not None and Path(source).is_file():
        return Path(source).parent
    return None


def _timing(data: Mapping[str, Any], source: str | None) -> dict[str, Any]:
    """The scenario's name, description, duration (s), sample time (s), substeps and seed.

    With a ``[plan]`` the duration is optional (the plan's; a placeholder until it is planned).
    """
    kw: dict[str, Any] = {}
    default_name = Path(source).stem if source and source.endswith(".toml") else "custom"
    kw["name"] = _string(data.get("name", default_name), "name", source)
    kw["description"] = _string(data.get("description", ""), "description", source)
    duration = data.get("duration", _PLAN_DURATION) if "plan" in data else None
    kw["duration"] = _number(
        duration if duration is not None else _require(data, "duration", "", source, "10.0  # s"),
        "duration",
        source,
        positive=True,
        unit="s",
    )
    dt = _number(data.get("dt", 1e-3), "dt", source, positive=True, unit="s")
    if dt > 0.05:
        raise ConfigError("dt", dt, "a sample time in (0, 0.05] s", "e.g. dt = 0.001", source)
    if dt > kw["duration"]:
        raise ConfigError("dt", dt, f"a sample time <= duration = {kw['duration']} s", None, source)
    kw["dt"] = dt
    kw["plant_substeps"] = _integer(data.get("plant_substeps", 1), "plant_substeps", source, 1)
    kw["seed"] = _integer(data.get("seed", 0), "seed", source, 0)
    return kw


def _components(data: Mapping[str, Any], source: str | None, base: Path | None) -> dict[str, Any]:
    """The scenario's components, each validated by its section's reader.

    Airframes, drag, initial state, reference, morph, disturbances, wind, noise, controller,
    plant, limits and world.
    """
    kw: dict[str, Any] = {}
    kw["airframe"] = _airframe(data.get("airframe", "default"), "airframe", source, base)
    if "controller_airframe" in data:
        kw["controller_airframe"] = _airframe(
            data["controller_airframe"], "controller_airframe", source, base
        )
    kw["drag_coeffs"] = _vector(
        data.get("drag_coeffs", list(DEFAULT_DRAG_COEFFS)), "drag_coeffs", source, nonneg=True
    )
    if "initial" in data:
        kw["initial"] = _initial(data["initial"], source)
    if "reference" in data:
        kw["reference"] = _reference(data["reference"], source)
    if "morph" in data:
        morph: AbstractMorphSchedule = schedule_from_config(data["morph"], "morph", source)
        kw["morph"] = morph
    if "disturbance" in data:
        kw["disturbance"] = _channel_disturbance(data["disturbance"], source)
    if "force_torque" in data:
        kw["force_torque"] = _force_torque(data["force_torque"], source)
    if "wind" in data:
        wind: Wind = wind_from_config(data["wind"], "wind", source)
        kw["wind"] = wind
    if "noise" in data:
        kw["noise"] = _noise(data["noise"], source)
    if "controller" in data:
        kw["controller"] = _controller(data["controller"], source)
    if "plant" in data:
        kw["plant"] = _plant(data["plant"], source)
    if "limits" in data:
        kw["limits"] = _limits(data["limits"], source)
    if "world" in data:
        kw["world"] = world_from_dict(data["world"], source=source)
    return kw


# --------------------------------------------------------------------------------------------
# The [plan] table: a planned gap traversal (morphquad.planning)

_PLAN_DURATION = 10.0
"""Placeholder duration (s) of a planned scenario without ``duration`` until it is planned."""
_PLAN_REPLACES = {
    "reference": "the plan's trajectory is the reference",
    "morph": "the plan's morph is the arm command",
    "initial": "the vehicle starts at rest at the plan's start_m",
}
_REFUSAL_FIELDS = {
    "speed": "plan.speed_m_s",
    "servo": "plan.servo_rate_deg_s",
    "limits": "plan.max_tilt_deg",
    "start": "plan.start_m",
    "goal": "plan.goal_m",
    "start_arm_angles": "plan.start_arm_deg",
    "airframe": "airframe",
}


def _plan_conflicts(data: Mapping[str, Any], source: str | None) -> None:
    """Refuse the tables a ``[plan]`` replaces (reference, morph, initial state)."""
    for key, why in _PLAN_REPLACES.items():
        if key in data:
            raise ConfigError(
                key,
                f"[{key}] with [plan]",
                f"no [{key}] table in a scenario with a [plan] ({why})",
                f"remove [{key}], or remove [plan] to fly your own {key}",
                source,
            )


def _refusal(err: PlanningError, wall: int, source: str | None) -> PlanningError:
    """The planner's refusal naming the scenario's key and file (same numbers and reason)."""
    fields = {
        "gap.width": f"world.walls[{wall}].width_m",
        "gap.height": f"world.walls[{wall}].height_m",
        **_REFUSAL_FIELDS,
    }
    field = fields.get(err.field, f"plan.{err.field}")
    out = PlanningError(
        err.reason, field, err.value, err.expected, err.fix, err.needed, err.available
    )
    # the message with the file, as every other scenario error (ConfigError builds it)
    ConfigError.__init__(out, field, err.value, err.expected, err.fix, source)
    return out


def _planned(
    data: Mapping[str, Any], scenario: Scenario, source: str | None
) -> tuple[Scenario, Plan]:
    """``scenario`` flying the traversal its ``[plan]`` table asks for through its walls."""
    # Wall satisfies the planner's WallLike read-only (its kind is a frozen Literal field)
    walls: tuple[Any, ...] = scenario.world.walls if scenario.world is not None else ()
    if not walls:
        raise ConfigError(
            "plan",
            "[plan] without walls",
            "a [[world.walls]] entry with the opening to plan through",
            'add [[world.walls]] with kind = "vertical_slot", center_m, width_m (see the '
            "[world] section of docs/scenario-reference.md)",
            source,
        )
    cfg = data["plan"]
    wall = cfg.get("wall", 0) if isinstance(cfg, Mapping) else 0
    airframe = scenario.airframe if scenario.airframe is not None else load_airframe("default")
    try:
        plan = plan_from_config(cfg, airframe, walls, "plan", source)
    except PlanningError as err:
        raise _refusal(err, wall if isinstance(wall, int) else 0, source) from err
    out = plan_to_scenario(plan, scenario)
    if "duration" in data:  # the file's duration wins over the plan's
        out = dataclasses.replace(out, duration=scenario.duration)
    return out, plan


# --------------------------------------------------------------------------------------------
# Public API


def scenario_from_dict(
    data: Mapping[str, Any], source: str | None = None, base_dir: str | Path | None = None
) -> Scenario:
    """Build and validate a :class:`~morphquad.sim.Scenario` from the TOML layout.

    Args:
        data: the parsed TOML document (see ``docs/scenario-reference.md``).
        source: where it came from (file name), for error messages.
        base_dir: folder against which a relative ``airframe`` path is resolved (default: the
            folder of ``source`` if it is a file, else the working directory).

    A ``[plan]`` table is planned and flown (:func:`planned_scenario_from_dict`).

    Returns:
        The scenario, in SI units.

    Raises:
        ConfigError: an unknown key (with the closest valid one suggested), a missing required
            key, or a wrong type or value, naming the dotted field; a
            :class:`~morphquad.planning.PlanningError` (a ``ConfigError``) when a ``[plan]``
            cannot be planned.
    """
    return planned_scenario_from_dict(data, source, base_dir)[0]


def planned_scenario_from_dict(
    data: Mapping[str, Any], source: str | None = None, base_dir: str | Path | None = None
) -> tuple[Scenario, Plan | None]:
    """As :func:`scenario_from_dict`, also returning the plan of a ``[plan]`` table.

    A scenario with a ``[plan]`` table (keys :data:`morphquad.planning.PLAN_KEYS`) is planned
    through its ``[[world.walls]]`` (:func:`morphquad.planning.plan_from_config`) and becomes an
    ordinary scenario flying the plan (:func:`morphquad.planning.plan_to_scenario`): the plan's
    reference, morph, start state and, without a ``duration`` key, duration. Such a file has no
    ``[reference]``, ``[morph]`` or ``[initial]`` table.

    Args:
        data: the parsed TOML document (see ``docs/scenario-reference.md``).
        source: where it came from (file name), for error messages.
        base_dir: folder against which a relative ``airframe`` path is resolved.

    Returns:
        ``(scenario, plan)``; ``plan`` is None without a ``[plan]`` table.

    Raises:
        ConfigError: as :func:`scenario_from_dict`.
        PlanningError: the traversal cannot be planned (a ``ConfigError`` naming the key, with
            the planner's numbers).
    """
    if not isinstance(data, Mapping):
        raise ConfigError("scenario", data, "a table of scenario keys", None, source)
    for key in data:
        if key not in _TOP:
            raise unknown_key_error(str(key), _TOP, "", source)
    if "plan" in data:
        _plan_conflicts(data, source)
    kw = _timing(data, source)
    kw.update(_components(data, source, _base_dir(source, base_dir)))
    try:
        scenario = Scenario(**kw)
    except ConfigError as err:
        raise ConfigError(err.field, err.value, err.expected, err.fix, source) from err
    if "plan" not in data:
        return scenario, None
    return _planned(data, scenario, source)
