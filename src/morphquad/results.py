"""Simulation results: labelled time series with units; save, load and CSV export.

A :class:`SimResult` holds numpy arrays with the time axis first. ``to_xarray()`` gives an
``xarray.Dataset`` with units and descriptions as attributes; ``save(path)`` writes it as netCDF
(``.nc``, opened directly by ``xarray.open_dataset`` or :func:`load_result`), and ``to_csv``
writes one flat table that pandas reads with ``pandas.read_csv``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import equinox as eqx
import numpy as np

from .errors import ConfigError, ExitStatus

XYZ = ("x", "y", "z")
RPY = ("roll", "pitch", "yaw")
ROTORS = ("1", "2", "3", "4")
WRENCH = ("thrust", "tau_x", "tau_y", "tau_z")

VARIABLES: dict[str, tuple[str, str, tuple[str, ...] | None]] = {
    "pos_w": ("m", "CoG position, NED world frame", XYZ),
    "vel_w": ("m/s", "CoG velocity, NED world frame", XYZ),
    "euler": ("rad", "ZYX Euler angles (roll, pitch, yaw)", RPY),
    "omega_b": ("rad/s", "angular velocity, FRD body axes", XYZ),
    "arm_angle": ("rad", "arm angles theta_i", ROTORS),
    "rotor_speed": ("rad/s", "rotor speeds", ROTORS),
    "rotor_command": ("rad/s", "rotor speed commands after allocation", ROTORS),
    "pos_ref": ("m", "position set point, NED", XYZ),
    "yaw_ref": ("rad", "yaw set point", None),
    "attitude_sp": ("rad", "attitude set points from the position loop", RPY),
    "acc_cmd": ("m/s^2", "acceleration command after the tilt limit, NED", XYZ),
    "wrench_cmd": ("N, N m", "requested wrench [f, tau_x, tau_y, tau_z]", WRENCH),
    "wrench_applied": ("N, N m", "wrench of the rotor commands after saturation", WRENCH),
    "b": ("1/(kg m^2)", "input gain of each attitude channel", RPY),
    "cog": ("m", "centre of gravity, FRD body frame", XYZ),
    "inertia": ("kg m^2", "inertia about the CoG, body axes", None),
    "est_x1": ("rad", "observer estimate of each attitude angle", RPY),
    "est_x2": ("rad/s", "observer estimate of each attitude rate", RPY),
    "est_f": ("rad/s^2", "observer lumped-disturbance estimate z1", RPY),
    "f_true": (
        "rad/s^2",
        "true lumped disturbance x2' - b u - d_ext (docs/paper-notes.md C15)",
        RPY,
    ),
    "d_ext": ("rad/s^2", "external channel disturbance", RPY),
    "wind_w": ("m/s", "wind velocity at the sample times, NED world frame (windy runs)", XYZ),
    "saturated": ("1", "rotor at a speed limit", ROTORS),
    "yaw_limited": ("1", "allocation reduced the yaw torque", None),
    "tilt_scale": ("1", "allocation factor on the roll/pitch torques", None),
    "singular": ("1", "allocation matrix singular", None),
    "clearance_min": (
        "m",
        "least signed distance of the vehicle to the world's obstacles (negative = contact; "
        "exact within 0.5 m of an obstacle, a lower bound beyond)",
        None,
    ),
    "clearance_part": ("1", "index of the closest part (meta clearance_parts)", None),
    "clearance_obstacle": ("1", "index of the closest obstacle (meta clearance_obstacles)", None),
}

PART_LABELS = (*(f"disc[{i}]" for i in range(4)), *(f"arm[{i}]" for i in range(4)), "body")
"""Names of the parts that ``clearance_part`` indexes (:meth:`morphquad.world.Parts.labels`)."""


def _describe(name: str, monitors: list[str]) -> tuple[str, str, tuple[str, ...] | None]:
    if name in VARIABLES:
        return VARIABLES[name]
    if name.startswith("mon") and "_" in name:
        idx, what = name[3:].split("_", 1)
        label = monitors[int(idx)] if int(idx) < len(monitors) else f"monitor {idx}"
        if what == "f":
            return ("rad/s^2", f"lumped-disturbance estimate of monitor observer {label}", RPY)
        return ("rad", f"attitude estimate of monitor observer {label}", RPY)
    return ("", name, None)


@dataclasses.dataclass
class SimResult:
    """Time series of one run.

    Attributes:
        t: sample times (s), shape (T,).
        data: named arrays with time first (see :data:`VARIABLES` for units).
        status: how the run ended.
        scenario: scenario name.
        meta: free metadata (controller, observer, monitors, seed ...).
        status_detail: for a run that did not succeed, what ended it in words: the divergence
            limit that tripped with the value, the limit and the time, the quantities that
            became NaN, or the part and obstacle of a collision (empty for a successful run).
        collision: for a COLLISION run, ``{"time": s, "part": label, "obstacle": label,
            "clearance": m}`` (labels as ``"disc[2]"``, ``"wall[0].left"``); None otherwise.
    """

    t: np.ndarray
    data: dict[str, np.ndarray]
    status: ExitStatus
    scenario: str = "custom"
    meta: dict[str, Any] = dataclasses.field(default_factory=dict)
    status_detail: str = ""
    collision: dict[str, Any] | None = None

    @classmethod
    def from_logs(
        cls, scenario: Any, logs: dict[str, Any], status: int, step_end: int, model: Any = None
    ) -> SimResult:
        """Build from :func:`morphquad.sim.run_model` output, truncated where the run ended.

        Args:
            scenario: the scenario that was run (its ``dt`` in s, name and configuration).
            logs: ``SimLog.to_dict()``: each logged signal, shape ``(n_steps, ...)``.
            status: the run's exit code (:class:`ExitStatus`).
            step_end: the number of samples before the run ended.
            model: the compiled model that ran (not used here).

        Returns:
            The result; its ``status_detail`` says in words how the run ended.
        """
        n = int(step_end)
        data = {k: np.asarray(v)[:n] for k, v in logs.items()}
        t = np.arange(n) * scenario.dt
        ctrl = scenario.controller
        meta = {
            "attitude_controller": ctrl.attitude if isinstance(ctrl.attitude, str) else "custom",
            "observer": type(ctrl.observer).__name__
            if isinstance(ctrl.observer, eqx.Module)
            else dataclasses.asdict(ctrl.observer),
            "monitors": [
                m.kind if m.kind != "gpi" else f"gpi{m.extended_states}" for m in ctrl.monitors
            ],
            "seed": scenario.seed,
            "dt": scenario.dt,
            "duration": scenario.duration,
        }
        st = ExitStatus.from_code(status)
        world = getattr(model, "world", None) if model is not None else _active(scenario)
        collision = None
        if world is not None and "clearance_min" in logs:
            meta["clearance_parts"] = list(PART_LABELS)
            meta["clearance_obstacles"] = list(world.obstacle_labels())
            if st is ExitStatus.COLLISION:
                collision = _collision(logs, n, scenario.dt, meta)
        detail = _status_detail(st, logs, n, scenario)
        if collision is not None:
            detail = (
                f"COLLISION at t = {collision['time']:.3f} s: {collision['part']} hit "
                f"{collision['obstacle']} (clearance {collision['clearance'] * 1e3:.1f} mm)"
            )
        return cls(
            t=t,
            data=data,
            status=st,
            scenario=scenario.name,
            meta=meta,
            status_detail=detail,
            collision=collision,
        )

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[name]
        except KeyError:
            raise KeyError(
                f"{name!r}: not in this result; available: {', '.join(self.data)}"
            ) from None

    @property
    def ok(self) -> bool:
        """True when the run completed its duration."""
        return self.status is ExitStatus.SUCCESS

    def animate(self, path: str | Path | None = None, **opts: Any) -> Any:
        """A 3-D replay of this run (:func:`morphquad.replay.animate`, docs/replay.md).

        Args:
            path: ``.html`` (one self-contained page), ``.gif`` or ``.mp4``; None: not written
                (the returned replay shows itself in a notebook).
            **opts: :func:`morphquad.replay.animate`'s options: ``scenario=`` (the scenario
                that was run: its airframe and world; or ``airframe=``, ``world=``),
                ``others=[results]`` (more runs in the same page), ``labels``, ``fps``,
                ``layout`` ...

        Returns:
            A :class:`morphquad.replay.Replay`.
        """
        from .replay import animate

        others = list(opts.pop("others", []))
        return animate([self, *others] if others else self, path, **opts)

    def to_xarray(self) -> Any:
        """An ``xarray.Dataset`` with coordinates, units and descriptions."""
        import xarray as xr

        monitors = list(self.meta.get("monitors", []))
        coords: dict[str, Any] = {"time": ("time", self.t, {"units": "s"})}
        data_vars = {}
        for name, arr in self.data.items():
            unit, desc, labels = _describe(name, monitors)
            arr = np.asarray(arr)
            attrs_var = {"units": unit, "description": desc}
            if arr.dtype == bool:
                arr = arr.astype(np.int8)
                attrs_var["flag"] = "bool"
            dims: list[str] = ["time"]
            for axis, size in enumerate(arr.shape[1:]):
                if labels is not None and axis == 0 and size == len(labels):
                    dim = {XYZ: "xyz", RPY: "channel", ROTORS: "rotor", WRENCH: "wrench"}[labels]
                    coords.setdefault(dim, (dim, list(labels)))
                else:
                    dim = f"{name}_dim{axis}"
                dims.append(dim)
            data_vars[name] = (dims, arr, attrs_var)
        attrs = {
            "scenario": self.scenario,
            "status": self.status.name,
            "status_message": self.status.value,
            "status_detail": self.status_detail,
            "collision": json.dumps(self.collision),
            "meta": json.dumps(self.meta),
            "conventions": "NED world, FRD body, SI units; see docs/conventions.md",
        }
        return xr.Dataset(data_vars, coords=coords, attrs=attrs)

    def save(self, path: str | Path) -> Path:
        """Write to netCDF (``.nc``); returns the path."""
        path = Path(path)
        if path.suffix != ".nc":
            raise ConfigError("path", str(path), "a file name ending in .nc", "e.g. result.nc")
        path.parent.mkdir(parents=True, exist_ok=True)
        self.to_xarray().to_netcdf(path)
        return path

    def to_dataframe(self) -> Any:
        """A flat ``pandas.DataFrame`` indexed by time, one column per component."""
        import pandas as pd

        cols: dict[str, np.ndarray] = {}
        monitors = list(self.meta.get("monitors", []))
        for name, arr in self.data.items():
            unit, _, labels = _describe(name, monitors)
            arr = np.asarray(arr).reshape(len(self.t), -1)
            for j in range(arr.shape[1]):
                lab = labels[j] if labels is not None and arr.shape[1] == len(labels) else str(j)
                key = name if arr.shape[1] == 1 else f"{name}[{lab}]"
                cols[f"{key} ({unit})" if unit and unit != "1" else key] = arr[:, j]
        return pd.DataFrame(cols, index=pd.Index(self.t, name="time (s)"))

    def to_csv(self, path: str | Path) -> Path:
        """Write a flat CSV (one column per component, header with units)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.to_dataframe().to_csv(path)
        return path


def load_result(path: str | Path) -> SimResult:
    """Read a result written by :meth:`SimResult.save`."""
    import xarray as xr

    path = Path(path)
    if not path.is_file():
        raise ConfigError("path", str(path), "an existing .nc file written by SimResult.save")
    try:
        with xr.open_dataset(path) as ds:
            data = {}
            for name in ds.data_vars:
                arr = ds[name].values
                if ds[name].attrs.get("flag") == "bool":
                    arr = arr.astype(bool)
                data[str(name)] = arr
            t = ds["time"].values
            status = ExitStatus[ds.attrs["status"]]
            meta = json.loads(ds.attrs.get("meta", "{}"))
            scenario = ds.attrs.get("scenario", "custom")
            detail = str(ds.attrs.get("status_detail", ""))
            collision = json.loads(ds.attrs.get("collision", "null"))
    except (OSError, ValueError, KeyError, RuntimeError) as err:
        raise ConfigError(
            "path",
            str(path),
            "a readable .nc file written by SimResult.save",
            f"it cannot be read ({type(err).__name__}: {err}); is it truncated or from another "
            "program? rerun to rewrite it",
        ) from None
    return SimResult(
        t=t,
        data=data,
        status=status,
        scenario=scenario,
        meta=meta,
        status_detail=detail,
        collision=collision,
    )


def _active(scenario: Any) -> Any:
    """The scenario's world if it holds anything (as :func:`morphquad.sim.build_model`)."""
    w = getattr(scenario, "world", None)
    if w is None or not (w.walls or w.boxes or w.ground_z is not None):
        return None
    return w


def _collision(
    logs: dict[str, Any], step_end: int, dt: float, meta: dict[str, Any]
) -> dict[str, Any] | None:
    """Time (s), part, obstacle and clearance (m) of the contact that ended a run.

    The contact state is the one logged at sample ``step_end`` (the run ends at the sample
    whose state touches, frozen there).
    """
    clr = np.asarray(logs["clearance_min"])
    if step_end >= len(clr):
        return None
    part = int(np.asarray(logs["clearance_part"])[step_end])
    obstacle = int(np.asarray(logs["clearance_obstacle"])[step_end])
    return {
        "time": float(step_end * dt),
        "part": meta["clearance_parts"][part],
        "obstacle": meta["clearance_obstacles"][obstacle],
        "clearance": float(clr[step_end]),
    }


def _status_detail(status: ExitStatus, logs: dict[str, Any], step_end: int, scenario: Any) -> str:
    """What ended a run that did not succeed, from the untruncated logs.

    The step that trips a limit is sample ``step_end - 1``; the frozen state after it is logged
    at sample ``step_end`` (the state is held from then on), so that sample shows the values
    that tripped.
    """
    if status is ExitStatus.SUCCESS:
        return ""
    t = step_end * scenario.dt
    if "pos_w" not in logs or step_end >= len(np.asarray(logs["pos_w"])):
        return f"at t = {t:.3f} s (the last sample: the state after it is not logged)"
    at = {k: np.asarray(logs[k])[step_end] for k in ("pos_w", "vel_w", "omega_b", "euler")}
    if status is ExitStatus.NAN:
        bad = [k for k, v in at.items() if not np.all(np.isfinite(v))]
        return f"{', '.join(bad) or 'a state'} not finite at t = {t:.3f} s"
    if status is not ExitStatus.DIVERGED:
        return f"at t = {t:.3f} s"
    lim = scenario.limits
    roll, pitch = float(at["euler"][0]), float(at["euler"][1])
    # ZYX Euler angles: the body z axis makes the angle acos(cos(roll) cos(pitch)) with the
    # world z axis (the tilt that morphquad.sim.stages.status tests as R[2, 2])
    tilt = float(np.degrees(np.arccos(np.clip(np.cos(roll) * np.cos(pitch), -1.0, 1.0))))
    checks = [
        ("position |pos_w|", float(np.linalg.norm(at["pos_w"])), lim.position, "m"),
        ("speed |vel_w|", float(np.linalg.norm(at["vel_w"])), lim.speed, "m/s"),
        ("body rate |omega_b|", float(np.linalg.norm(at["omega_b"])), lim.rate, "rad/s"),
        ("tilt", tilt, lim.tilt_deg, "deg"),
    ]
    tripped = [
        f"{name} = {value:.4g} {unit} > limit {limit:g} {unit}"
        for name, value, limit, unit in checks
        if value > limit
    ]
    what = "; ".join(tripped) or "a divergence limit"
    return f"{what} at t = {t:.3f} s (set [limits] in the scenario to change the limits)"


def check_output_dir(path: str | Path, option: str = "--out") -> Path:
    """Refuse an output folder that cannot receive results, before any work is done.

    Accepts an existing writable folder or a path whose nearest existing parent is a writable
    folder (nothing is created). Raises :class:`ConfigError` naming ``option`` when ``path`` is
    an existing file, lies under a file, or cannot be written (a probe file is created and
    removed, which also catches read-only file systems where ``os.access`` says yes).
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ConfigError(
            option,
            str(out),
            "a folder for the results",
            "it is an existing file; choose another folder",
        )
    parent = out
    while not parent.exists():
        if parent.parent == parent:
            break
        parent = parent.parent
    if parent.exists() and not parent.is_dir():
        raise ConfigError(
            option,
            str(out),
            "a folder for the results",
            f"{parent} is a file, so no folder can be created under it; choose another folder",
        )
    try:
        if not os.access(parent, os.W_OK | os.X_OK):
            raise PermissionError(13, "permission denied", str(parent))
        with tempfile.NamedTemporaryFile(dir=parent, prefix=".morphquad-probe-"):
            pass
    except OSError as err:
        raise ConfigError(
            option,
            str(out),
            "a folder this process can write",
            f"{parent} is not writable ({err.strerror or err}); choose another folder or fix "
            "its permissions",
        ) from None
    return out


def json_safe(value: Any) -> Any:
    """``value`` as JSON can hold it: NaN and infinities as None, numpy values as Python values.

    Dicts (keys as strings), lists and tuples are converted element by element; arrays and numpy
    scalars through ``tolist()``.
    """
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if hasattr(value, "tolist"):
        return json_safe(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
