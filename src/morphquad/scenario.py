"""Scenario files: load, validate and list the TOML descriptions of a simulation case.

A scenario file is a TOML document in the layout of ``src/morphquad/scenarios/*.toml``; every key,
unit and default is listed in ``docs/scenario-reference.md``. Degrees appear only at this boundary,
in keys ending in ``_deg`` (and ``_deg_s``); the :class:`~morphquad.sim.Scenario` built from a file
holds SI units only (m, s, rad, rad/s).

Validation follows the airframe loader: an unknown key is rejected with the closest valid key
suggested, and a wrong type or value, or a missing required key, raises
:class:`~morphquad.errors.ConfigError` naming the dotted field (e.g. ``controller.observer.kind``),
the value received, what was expected and the file it came from. :func:`check_scenario` also
designs the observers and the controller (``morphquad.sim.build_model``), so that an unstable
observer design is reported without running anything.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .airframe import Airframe, airframe_from_dict, load_airframe
from .disturbances import (
    DEFAULT_DRAG_COEFFS,
    AbstractSignal,
    ChannelDisturbance,
    ForceTorque,
    Wind,
    Zero,
    signal_from_config,
    wind_from_config,
)
from .errors import ConfigError, MorphquadError, ObserverDesignError, unknown_key_error
from .morphing import AbstractMorphSchedule, schedule_from_config
from .plant import PlantOptions
from .references import AbstractReference, Circle, Setpoints, Waypoints
from .sim import (
    ControllerConfig,
    DivergenceLimits,
    InitialConditions,
    ObserverConfig,
    Scenario,
    SensorNoise,
    build_model,
)

__all__ = [
    "check_scenario",
    "list_scenarios",
    "load_scenario",
    "scenario_from_dict",
    "scenario_summary",
]

# --------------------------------------------------------------------------------------------
# Schema: section -> known keys. Nested tables are validated by their own builders.

_TOP = (
    "name",
    "description",
    "duration",
    "dt",
    "plant_substeps",
    "seed",
    "airframe",
    "controller_airframe",
    "drag_coeffs",
    "initial",
    "reference",
    "morph",
    "disturbance",
    "force_torque",
    "wind",
    "noise",
    "controller",
    "plant",
    "limits",
)
_INITIAL = ("pos_m", "vel_m_s", "euler_deg", "omega_deg_s")
_REFERENCE = {
    "setpoints": (("times", "positions_m"), ("yaw_deg",)),
    "waypoints": (("times", "positions_m"), ("yaw_deg",)),
    "circle": (("center_m", "radius_m", "period_s"), ("yaw_deg",)),
}
_NOISE = ("position_m", "velocity_m_s", "angle_deg", "rate_deg_s")
_LIMITS = ("position_m", "speed_m_s", "rate_rad_s", "tilt_deg")
_PLANT = ("inertia_rate", "internal_momentum", "gravity")
_OBSERVER = (
    "kind",
    "extended_states",
    "bandwidth",
    "discretization",
    "gains",
    "allow_unstable",
)
_OBSERVER_ENUMS = {
    "kind": ("gpi", "eso", "nleso"),
    "discretization": ("zoh", "euler"),
    "gains": ("binomial", "paper"),
}
_CONTROLLER_ENUMS = {
    "attitude": ("adrc", "pd"),
    "position": ("pd", "adrc"),
    "b_mode": ("inertia", "paper", "nominal"),
    "rate_source": ("measured", "observer"),
    "mapping": ("exact", "small_angle"),
    "allocation": ("prioritized", "unbounded"),
    "allocation_rows": ("signed", "paper"),
}
_CONTROLLER_NUMBERS = ("kp", "kd", "position_kp", "position_kd", "max_tilt_deg")
_CONTROLLER = (
    *_CONTROLLER_ENUMS,
    *_CONTROLLER_NUMBERS,
    "observer",
    "position_observer",
    "monitors",
)

# --------------------------------------------------------------------------------------------
# Small typed readers: each names the dotted field in its error.


def _dotted(section: str, key: str) -> str:
    return f"{section}.{key}" if section else key


def _table(value: Any, section: str, valid: Sequence[str], source: str | None) -> Mapping[str, Any]:
    """``value`` as a table with only known keys (the closest valid key is suggested)."""
    if not isinstance(value, Mapping):
        raise ConfigError(
            section, value, f"a table [{section}]", f"write it as a [{section}] table", source
        )
    for key in value:
        if key not in valid:
            raise unknown_key_error(str(key), valid, section, source)
    return value


def _require(cfg: Mapping[str, Any], key: str, section: str, source: str | None, hint: str) -> Any:
    if key not in cfg:
        raise ConfigError(
            _dotted(section, key),
            None,
            "a value (required key missing)",
            f"add {key} = {hint}" + (f" under [{section}]" if section else ""),
            source,
        )
    return cfg[key]


def _number(
    value: Any,
    field: str,
    source: str | None,
    *,
    positive: bool = False,
    nonneg: bool = False,
    unit: str = "",
) -> float:
    u = f" {unit}" if unit else ""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(field, value, f"a finite number{u}", None, source)
    if positive and not value > 0:
        raise ConfigError(field, value, f"a number > 0{u}", None, source)
    if nonneg and not value >= 0:
        raise ConfigError(field, value, f"a number >= 0{u}", None, source)
    return float(value)


def _integer(value: Any, field: str, source: str | None, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(field, value, f"an integer >= {minimum}", None, source)
    return int(value)


def _boolean(value: Any, field: str, source: str | None) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(field, value, "true or false", None, source)
    return value


def _string(value: Any, field: str, source: str | None) -> str:
    if not isinstance(value, str):
        raise ConfigError(field, value, "a string", None, source)
    return value


def _enum(value: Any, field: str, choices: Sequence[str], source: str | None) -> str:
    if not isinstance(value, str) or value not in choices:
        import difflib

        close = difflib.get_close_matches(str(value), list(choices), n=1, cutoff=0.5)
        fix = f"did you mean {close[0]!r}?" if close else "use one of the listed values"
        raise ConfigError(
            field, value, "one of " + ", ".join(repr(c) for c in choices), fix, source
        )
    return value


def _vector(
    value: Any, field: str, source: str | None, n: int = 3, *, nonneg: bool = False
) -> tuple[float, ...]:
    ok = isinstance(value, list | tuple) and len(value) == n
    ok = ok and all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value
    )
    if not ok:
        raise ConfigError(field, value, f"a list of {n} finite numbers", None, source)
    if nonneg and min(value) < 0:
        raise ConfigError(field, value, f"a list of {n} numbers >= 0", None, source)
    return tuple(float(v) for v in value)


def _numbers(value: Any, field: str, source: str | None) -> list[float]:
    ok = isinstance(value, list | tuple) and len(value) > 0
    ok = ok and all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value
    )
    if not ok:
        raise ConfigError(field, value, "a non-empty list of finite numbers", None, source)
    return [float(v) for v in value]


def _deg3(value: Any, field: str, source: str | None) -> tuple[float, float, float]:
    x, y, z = (math.radians(v) for v in _vector(value, field, source))
    return (x, y, z)


def _vec3(value: Any, field: str, source: str | None) -> tuple[float, float, float]:
    x, y, z = _vector(value, field, source)
    return (x, y, z)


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

    def get(key: str, unit: str) -> float:
        return _number(c.get(key, 0.0), f"{sec}.{key}", source, nonneg=True, unit=unit)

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
    tilt = _number(c.get("tilt_deg", d.tilt_deg), f"{sec}.tilt_deg", source, positive=True)
    if tilt > 180:
        raise ConfigError(f"{sec}.tilt_deg", tilt, "a tilt in (0, 180] deg", None, source)
    return DivergenceLimits(
        position=_number(
            c.get("position_m", d.position), f"{sec}.position_m", source, positive=True, unit="m"
        ),
        speed=_number(
            c.get("speed_m_s", d.speed), f"{sec}.speed_m_s", source, positive=True, unit="m/s"
        ),
        rate=_number(
            c.get("rate_rad_s", d.rate), f"{sec}.rate_rad_s", source, positive=True, unit="rad/s"
        ),
        tilt_deg=tilt,
    )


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
    )


def _observer(cfg: Any, sec: str, default: ObserverConfig, source: str | None) -> ObserverConfig:
    c = _table(cfg, sec, _OBSERVER, source)
    kw: dict[str, Any] = {}
    for key, choices in _OBSERVER_ENUMS.items():
        if key in c:
            kw[key] = _enum(c[key], f"{sec}.{key}", choices, source)
    if "extended_states" in c:
        kw["extended_states"] = _integer(c["extended_states"], f"{sec}.extended_states", source, 1)
    if "bandwidth" in c:
        kw["bandwidth"] = _number(
            c["bandwidth"], f"{sec}.bandwidth", source, positive=True, unit="rad/s"
        )
    if "allow_unstable" in c:
        kw["allow_unstable"] = _boolean(c["allow_unstable"], f"{sec}.allow_unstable", source)
    return ObserverConfig(**{**_asdict(default), **kw})


def _asdict(obs: ObserverConfig) -> dict[str, Any]:
    import dataclasses

    return dataclasses.asdict(obs)


def _controller(cfg: Any, source: str | None) -> ControllerConfig:
    sec = "controller"
    c = _table(cfg, sec, _CONTROLLER, source)
    d = ControllerConfig()
    kw: dict[str, Any] = {}
    for key, choices in _CONTROLLER_ENUMS.items():
        if key in c:
            kw[key] = _enum(c[key], f"{sec}.{key}", choices, source)
    for key in _CONTROLLER_NUMBERS:
        if key in c:
            kw[key] = _number(c[key], f"{sec}.{key}", source, positive=True)
    if "max_tilt_deg" in kw and not kw["max_tilt_deg"] < 90:
        raise ConfigError(
            f"{sec}.max_tilt_deg", kw["max_tilt_deg"], "a tilt limit in (0, 90) deg", None, source
        )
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
    return ControllerConfig(**kw)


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

    Returns:
        The scenario, in SI units.

    Raises:
        ConfigError: an unknown key (with the closest valid one suggested), a missing required
            key, or a wrong type or value, naming the dotted field.
    """
    if not isinstance(data, Mapping):
        raise ConfigError("scenario", data, "a table of scenario keys", None, source)
    for key in data:
        if key not in _TOP:
            raise unknown_key_error(str(key), _TOP, "", source)
    base: Path | None
    if base_dir is not None:
        base = Path(base_dir)
    elif source is not None and Path(source).is_file():
        base = Path(source).parent
    else:
        base = None

    kw: dict[str, Any] = {}
    default_name = Path(source).stem if source and source.endswith(".toml") else "custom"
    kw["name"] = _string(data.get("name", default_name), "name", source)
    kw["description"] = _string(data.get("description", ""), "description", source)
    kw["duration"] = _number(
        _require(data, "duration", "", source, "10.0  # s"),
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
    try:
        return Scenario(**kw)
    except ConfigError as err:
        raise ConfigError(err.field, err.value, err.expected, err.fix, source) from err


def list_scenarios() -> list[str]:
    """Names of the built-in scenarios (``src/morphquad/scenarios/*.toml``)."""
    files = resources.files("morphquad") / "scenarios"
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml"))


def _read(name_or_path: str | Path) -> tuple[str, str, Path | None]:
    """``(text, source, base_dir)`` of a built-in scenario name or a TOML path."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists() or "/" in str(name_or_path):
        if not path.is_file():
            raise ConfigError(
                "scenario",
                str(name_or_path),
                "an existing scenario TOML file or a built-in scenario name",
                f"built-in scenarios: {', '.join(list_scenarios())}",
            )
        return path.read_text(), str(path), path.parent
    name = str(name_or_path)
    names = list_scenarios()
    if name not in names:
        import difflib

        close = difflib.get_close_matches(name, names, n=1)
        raise ConfigError(
            "scenario",
            name,
            f"a built-in scenario ({', '.join(names)}) or a .toml path",
            f"did you mean {close[0]!r}?" if close else None,
        )
    res = resources.files("morphquad") / "scenarios" / f"{name}.toml"
    return res.read_text(), f"scenario {name!r}", None


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a built-in scenario (see :func:`list_scenarios`) or a TOML file.

    A relative ``airframe`` path inside the file is resolved against the file's folder.

    Raises:
        ConfigError: missing file, TOML syntax error, or any invalid key or value.
    """
    text, source, base = _read(name_or_path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("file", source, "valid TOML", str(exc), source) from exc
    return scenario_from_dict(data, source=source, base_dir=base)


def _observer_fields(scenario: Scenario) -> list[tuple[str, ObserverConfig]]:
    ctrl = scenario.controller
    out: list[tuple[str, ObserverConfig]] = []
    if ctrl.attitude == "adrc" and isinstance(ctrl.observer, ObserverConfig):
        out.append(("controller.observer", ctrl.observer))
    if ctrl.position == "adrc":
        out.append(("controller.position_observer", ctrl.position_observer))
    out += [(f"controller.monitors[{i}]", m) for i, m in enumerate(ctrl.monitors)]
    return out


def check_scenario(name_or_path: str | Path | Scenario) -> Scenario:
    """Validate a scenario without running it: load it and build its model.

    Building the model designs every observer, so an unstable design (for instance the paper's
    printed gains without ``allow_unstable = true``) is reported here.

    Args:
        name_or_path: a built-in name, a TOML path, or a :class:`Scenario`.

    Returns:
        The validated scenario.

    Raises:
        ConfigError: an invalid file, or an observer design error, naming the observer's field.
    """
    sc = name_or_path if isinstance(name_or_path, Scenario) else load_scenario(name_or_path)
    try:
        build_model(sc)
    except ObserverDesignError as err:
        field = "controller.observer"
        for name, obs in _observer_fields(sc):
            try:
                obs.build(sc.dt)
            except ObserverDesignError:
                field = name
                break
        raise ConfigError(
            f"{field}.gains" if "gains:" in str(err) else field,
            str(err),
            "a stable observer design",
            'use gains = "binomial", or allow_unstable = true to reproduce the paper\'s '
            "printed gains on purpose",
            sc.name,
        ) from err
    except ConfigError:
        raise
    except MorphquadError:
        raise
    return sc


def _observer_label(obs: ObserverConfig) -> str:
    if obs.kind == "eso":
        return f"ESO(w0={obs.bandwidth:g})"
    if obs.kind == "nleso":
        return f"NLESO(w0={obs.bandwidth:g})"
    m = 4 if obs.gains == "paper" else obs.extended_states
    extra = ", paper gains" if obs.gains == "paper" else ""
    return f"GPI(m={m}, w0={obs.bandwidth:g}{extra})"


def _signal_label(sig: AbstractSignal) -> str:
    return type(sig).__name__.lower()


def scenario_summary(sc: Scenario) -> str:
    """A one-line human-readable summary of a scenario (what ``morphquad check`` prints)."""
    ctrl = sc.controller
    rate = 1.0 / sc.dt
    rate_s = f"{rate / 1000:g} kHz" if rate >= 1000 else f"{rate:g} Hz"
    if not isinstance(ctrl.attitude, str):
        att = "custom attitude controllers"
    elif ctrl.attitude == "adrc":
        obs = ctrl.observer
        att = "ADRC+" + (
            _observer_label(obs) if isinstance(obs, ObserverConfig) else type(obs).__name__
        )
    else:
        att = "PD"
    att += f" Kp={ctrl.kp:g} Kd={ctrl.kd:g}, b {ctrl.b_mode}"
    pos_kind = ctrl.position.upper() if isinstance(ctrl.position, str) else "custom"
    pos = f"position {pos_kind}({ctrl.position_kp:g}, {ctrl.position_kd:g})"
    parts = [f"{sc.name}, {sc.duration:g} s at {rate_s}", att, pos]
    if ctrl.monitors:
        parts.append("monitors " + ", ".join(_observer_label(m) for m in ctrl.monitors))
    af = sc.airframe.name if sc.airframe is not None else "default"
    parts.append(f"airframe {af}")
    if sc.morph is not None:
        m = sc.morph
        desc = type(m).__name__
        t0 = getattr(m, "t0", None)
        t1 = getattr(m, "t1", None)
        if t0 is not None and t1 is not None:
            desc += f" {float(t0):g}-{float(t1):g} s"
        elif t0 is not None:
            desc += f" at {float(t0):g} s"
        parts.append(f"morph {desc}")
    dist = [
        f"{ch} {_signal_label(getattr(sc.disturbance, ch))}"
        for ch in ("roll", "pitch", "yaw")
        if not isinstance(getattr(sc.disturbance, ch), Zero)
    ]
    if dist:
        parts.append("disturbance " + ", ".join(dist))
    if sc.wind is not None:
        parts.append("wind")
    noise = sc.noise
    if any(
        float(np.asarray(getattr(noise, k))) > 0 for k in ("position", "velocity", "angle", "rate")
    ):
        parts.append(f"sensor noise (seed {sc.seed})")
    return "; ".join(parts)
