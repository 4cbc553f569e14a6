"""Scenario schema: the known keys of each section and the small typed value readers.

Each reader names the dotted field (e.g. ``controller.observer.kind``) in its
:class:`~morphquad.errors.ConfigError`; the section builders in :mod:`morphquad.scenario.build`
use them.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

from ..config.scenario import (
    AllocationKind,
    AllocationRows,
    AttitudeKind,
    BMode,
    Discretization,
    GainsKind,
    LoopKind,
    ObserverKind,
    RateSource,
)
from ..config.scenario import Mapping as Mapping_
from ..config.validators import choices
from ..errors import ConfigError, unknown_key_error

__all__: list[str] = []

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
    "world",
    "plan",
)
_INITIAL = ("pos_m", "vel_m_s", "euler_deg", "omega_deg_s")
_REFERENCE = {
    "setpoints": (("times", "positions_m"), ("yaw_deg",)),
    "waypoints": (("times", "positions_m"), ("yaw_deg",)),
    "circle": (("center_m", "radius_m", "period_s"), ("yaw_deg",)),
}
_NOISE = ("position_m", "velocity_m_s", "angle_deg", "rate_deg_s")
_LIMITS = ("position_m", "speed_m_s", "rate_rad_s", "tilt_deg")
_PLANT = ("inertia_rate", "internal_momentum", "gravity", "integrator")
_OBSERVER = (
    "kind",
    "extended_states",
    "bandwidth",
    "discretization",
    "gains",
    "allow_unstable",
)
# choice lists: the Literal types of the configuration dataclasses (one source of truth)
_OBSERVER_ENUMS = {
    "kind": choices(ObserverKind),
    "discretization": choices(Discretization),
    "gains": choices(GainsKind),
}
_CONTROLLER_ENUMS = {
    "attitude": choices(AttitudeKind),
    "position": choices(LoopKind),
    "b_mode": choices(BMode),
    "rate_source": choices(RateSource),
    "mapping": choices(Mapping_),
    "allocation": choices(AllocationKind),
    "allocation_rows": choices(AllocationRows),
}
_CONTROLLER_NUMBERS = ("kp", "kd", "position_kp", "position_kd", "max_tilt_deg")
_AXIS = ("kp", "kd", "observer_bandwidth")
"""Keys of a ``[controller.roll]`` / ``pitch`` / ``yaw`` table (per-axis attitude gains)."""
_AXIS_UNITS = {"kp": "1/s^2", "kd": "1/s", "observer_bandwidth": "rad/s"}
_CONTROLLER = (
    *_CONTROLLER_ENUMS,
    *_CONTROLLER_NUMBERS,
    "roll",
    "pitch",
    "yaw",
    "observer",
    "position_observer",
    "monitors",
)

# --------------------------------------------------------------------------------------------
# Small typed readers: each names the dotted field in its error.


def _dotted(section: str, key: str) -> str:
    return f"{section}.{key}" if section else key


@contextlib.contextmanager
def _named(
    section: str, source: str | None, keys: Mapping[str, str] | None = None
) -> Iterator[None]:
    """Re-raise a constructor's ConfigError (``Class.attr``) as the file's dotted key + source.

    ``keys`` maps an attribute to its TOML key (e.g. ``pos_w -> pos_m``).
    """
    try:
        yield
    except ConfigError as err:
        if err.source is not None:
            raise
        head, _, attr = err.field.partition(".")
        if not (attr and head[:1].isupper()):
            attr = err.field
        key = (keys or {}).get(attr, attr)
        raise ConfigError(_dotted(section, key), err.value, err.expected, err.fix, source) from err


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
