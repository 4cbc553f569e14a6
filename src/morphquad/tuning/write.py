"""Write a tuned design as a scenario file that :func:`morphquad.load_scenario` reads back.

The source file (or built-in scenario) is read as TOML, the tuned keys of its ``[controller]``
table are set (``kp``, ``kd``, ``position_kp``, ``position_kd``, ``[controller.observer]`` and
``[controller.position_observer]`` ``bandwidth``), a relative airframe path is made relative
to the new file's folder, and the table is written back with :func:`dumps` (comments of the
source are not kept). A per-axis attitude value goes into the axis's table
(``[controller.roll]``, ``[controller.pitch]``, ``[controller.yaw]``: ``kp``, ``kd``,
``observer_bandwidth``); a shared value replaces the axis tables' key of the same quantity. A
per-axis position value has no key in the scenario format: writing it raises
:class:`~morphquad.errors.ConfigError`.
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

from ..config.scenario import AXIS_NAMES
from ..errors import ConfigError
from ..scenario import list_scenarios
from .params import TuneParam

__all__ = ["dumps", "tuned_table", "write_scenario"]


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ConfigError("value", v, "a finite number (TOML has no NaN in scenario files)")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, Mapping):  # an inline table inside an array
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise ConfigError("value", v, "a TOML value (bool, number, string, list, table)")


def _key(k: str) -> str:
    ok = k and all(c.isalnum() or c in "_-" for c in k)
    return k if ok else _value(k)


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, Mapping) for x in v)


def _emit(table: Mapping[str, Any], prefix: str, out: list[str]) -> None:
    for k, v in table.items():
        if not isinstance(v, Mapping) and not _is_table_array(v):
            out.append(f"{_key(k)} = {_value(v)}")
    for k, v in table.items():
        name = f"{prefix}.{_key(k)}" if prefix else _key(k)
        if isinstance(v, Mapping):
            out.append("")
            out.append(f"[{name}]")
            _emit(v, name, out)
        elif _is_table_array(v):
            for item in v:
                out.append("")
                out.append(f"[[{name}]]")
                _emit(item, name, out)


def dumps(data: Mapping[str, Any]) -> str:
    """TOML text of a table of scenario values (``tomllib.loads(dumps(d)) == d``)."""
    out: list[str] = []
    _emit(data, "", out)
    return "\n".join(out).lstrip("\n") + "\n"


def _source(source: str | Path) -> tuple[dict[str, Any], Path | None]:
    path = Path(source)
    if path.suffix == ".toml" or path.exists() or "/" in str(source):
        if not path.is_file():
            raise ConfigError("source", str(source), "an existing scenario TOML file")
        return tomllib.loads(path.read_text()), path.parent
    if str(source) not in list_scenarios():
        raise ConfigError("source", str(source), "a built-in scenario name or a TOML path")
    text = (resources.files("morphquad") / "scenarios" / f"{source}.toml").read_text()
    return tomllib.loads(text), None


def tuned_table(
    data: Mapping[str, Any], params: Sequence[TuneParam], values: Sequence[float]
) -> dict[str, Any]:
    """A copy of a scenario table with the tuned controller keys set.

    Raises:
        ConfigError: a per-axis position parameter (the scenario format holds one value for
            the three position axes).
    """
    out = dict(data)
    ctrl = dict(out.get("controller", {}))
    for p, v in zip(params, values, strict=True):
        if len(p.axes) != 3 and p.loop == "position":
            raise ConfigError(
                "params",
                p.path,
                "a position value shared by the three axes to write a scenario file",
                "the scenario format has one position gain per loop; use the tuned Scenario "
                "object (TuneResult.scenario), or tune the shared path",
            )
        if p.loop == "attitude":
            key = "observer_bandwidth" if p.quantity == "bandwidth" else p.quantity
            for a in p.axes if len(p.axes) == 3 else ():  # shared: drop the axes' own values
                ax = {k: x for k, x in dict(ctrl.get(AXIS_NAMES[a], {})).items() if k != key}
                ctrl.pop(AXIS_NAMES[a], None)
                if ax:
                    ctrl[AXIS_NAMES[a]] = ax
            if len(p.axes) != 3:
                name = AXIS_NAMES[p.axes[0]]
                ctrl[name] = {**dict(ctrl.get(name, {})), key: float(v)}
                continue
        if p.quantity == "bandwidth":
            name = "observer" if p.loop == "attitude" else "position_observer"
            ctrl[name] = {**dict(ctrl.get(name, {})), "bandwidth": float(v)}
        else:
            prefix = "" if p.loop == "attitude" else "position_"
            ctrl[prefix + p.quantity] = float(v)
    out["controller"] = ctrl
    return out


def _rebase(data: dict[str, Any], base: Path | None, target: Path) -> None:
    """Make relative airframe paths relative to the new file's folder."""
    if base is None:
        return
    for key in ("airframe", "controller_airframe"):
        v = data.get(key)
        if isinstance(v, str) and (v.endswith(".toml") or "/" in v) and not Path(v).is_absolute():
            data[key] = os.path.relpath((base / v).resolve(), target.parent.resolve())


def write_scenario(
    source: str | Path,
    params: Sequence[TuneParam],
    values: Sequence[float],
    path: str | Path,
    name: str | None = None,
) -> Path:
    """Write the scenario ``source`` with the tuned values to ``path``.

    Args:
        source: the scenario file or built-in name that was tuned.
        params: the tuned parameters.
        values: their values (units of the paths).
        path: the new file (``.toml``); its folder is created.
        name: the new scenario's name (default: the source's name + ``"-tuned"``).

    Returns:
        The path written.
    """
    data, base = _source(source)
    out = tuned_table(data, params, values)
    target = Path(path)
    _rebase(out, base, target)
    out["name"] = name if name is not None else f"{data.get('name', 'scenario')}-tuned"
    desc = ", ".join(f"{p.path} = {v:.6g} {p.unit}" for p, v in zip(params, values, strict=True))
    out["description"] = f"{data.get('description', '')} Tuned by morphquad tune: {desc}.".strip()
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(dumps(out))
    return target
