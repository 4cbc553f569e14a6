"""Simulation results: labelled time series with units; save, load and CSV export.

A :class:`SimResult` holds numpy arrays with the time axis first. ``to_xarray()`` gives an
``xarray.Dataset`` with units and descriptions as attributes; ``save(path)`` writes it as netCDF
(``.nc``, opened directly by ``xarray.open_dataset`` or :func:`load_result`), and ``to_csv``
writes one flat table that pandas reads with ``pandas.read_csv``.
"""

from __future__ import annotations

import dataclasses
import json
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
    "f_true": ("rad/s^2", "true lumped disturbance x2' - b u - d_ext (NOTES.md C15)", RPY),
    "d_ext": ("rad/s^2", "external channel disturbance", RPY),
    "saturated": ("1", "rotor at a speed limit", ROTORS),
    "yaw_limited": ("1", "allocation reduced the yaw torque", None),
    "tilt_scale": ("1", "allocation factor on the roll/pitch torques", None),
    "singular": ("1", "allocation matrix singular", None),
}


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
    """

    t: np.ndarray
    data: dict[str, np.ndarray]
    status: ExitStatus
    scenario: str = "custom"
    meta: dict[str, Any] = dataclasses.field(default_factory=dict)

    @classmethod
    def from_logs(
        cls, scenario: Any, logs: dict[str, Any], status: int, step_end: int, model: Any = None
    ) -> SimResult:
        """Build from :func:`morphquad.sim.run_model` output, truncated where the run ended."""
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
        return cls(
            t=t, data=data, status=ExitStatus.from_code(status), scenario=scenario.name, meta=meta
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
    return SimResult(t=t, data=data, status=status, scenario=scenario, meta=meta)
