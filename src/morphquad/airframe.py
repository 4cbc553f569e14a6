"""Airframe parameters, presets, geometry and mass properties from the arm angles.

The vehicle is a body with four arms on servo hinges (paper section 2.2, Eq. 3-10). Arm ``i``
rotates about the body z axis at its hinge; ``theta_i`` (rad) is the paper's arm angle. The arm
direction in the body frame (FRD) is, from Eq. 3:

=====  =========================  =====================
motor  direction ``u_i(theta)``    heading ``psi_i``
=====  =========================  =====================
1      ``( cos t, -sin t, 0)``     ``-t``
2      ``( sin t,  cos t, 0)``     ``pi/2 - t``
3      ``(-cos t,  sin t, 0)``     ``pi - t``
4      ``(-sin t, -cos t, 0)``     ``-pi/2 - t``
=====  =========================  =====================

so ``theta = 45 deg`` on every arm is the X shape (motor 1 front-left at (+x, -y)) and
``theta = (0, 90, 0, 90) deg`` is the H shape. The motor sits at ``hinge_i + l u_i`` and the arm's
CoG at ``hinge_i + l1 u_i`` (NOTES.md C4). The arm inertia is rotated by its heading
(NOTES.md C5) and the parallel-axis tensor is the full ``m (|d|^2 I - d d^T)`` (C6); the paper's
variants are the static options ``arm_rotation="paper"``, ``inertia_model="diagonal"`` and
``motor_offset="paper"``.
"""

from __future__ import annotations

import dataclasses
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from .errors import ConfigError, unknown_key_error
from .frames import rot_z

HEADING0 = np.array([0.0, np.pi / 2, np.pi, -np.pi / 2])
"""Arm heading (rad, about body z) of arm ``i`` at ``theta_i = 0``; heading = HEADING0 - theta."""
HINGE_SIGNS = np.array([[1.0, -1.0], [1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0]])
"""Quadrant of each hinge: (+h, -h), (+h, +h), (-h, +h), (-h, -h) (NOTES.md section 3)."""


class Airframe(eqx.Module):
    """Physical parameters of a morphing quadrotor (SI units, FRD body frame).

    Numeric fields are arrays, so a batch of airframes can be built with ``jax.vmap`` or by
    stacking. Use :func:`load_airframe` or :func:`airframe_from_dict` to build one with
    validation; the constructor itself does not validate.

    Attributes:
        hinge_b: hinge positions (m), shape (4, 3); z is the per-arm height offset.
        motor_distance: ``l``, hinge to motor axis (m), shape (4,).
        arm_cog_distance: ``l1``, hinge to arm CoG (m), shape (4,).
        body_mass: body mass (kg), scalar.
        body_cog_b: body CoG (m), shape (3,).
        body_inertia: body inertia about its CoG, body axes (kg m^2), shape (3, 3).
        arm_mass: arm masses (kg), shape (4,).
        arm_inertia: arm inertia about its CoG in arm axes (x along the arm), principal
            moments (kg m^2), shape (4, 3).
        motor_mass: motor + propeller masses (kg), shape (4,).
        motor_inertia: motor inertia about its CoG, body-parallel axes, principal moments
            (kg m^2), shape (4, 3).
        thrust_coefficient: ``c_t`` (N / (rad/s)^2), scalar.
        torque_coefficient: ``c_m`` (N m / (rad/s)^2), scalar.
        thrust_efficiency: per-rotor factor on ``c_t`` (1 = nominal), shape (4,).
        yaw_sign: sign of each rotor's reaction torque about body z, shape (4,).
        rotor_speed_min, rotor_speed_max: rotor speed limits (rad/s).
        rotor_time_constant: first-order rotor lag (s); 0 = instantaneous.
        servo_rate_max: arm rate limit (rad/s).
        servo_time_constant: first-order servo lag (s); 0 = pure rate limit.
        arm_min, arm_max: arm angle limits (rad).
        name: preset name (static).
        inertia_model: ``"full"`` parallel-axis tensor or the paper's ``"diagonal"`` (static).
        arm_rotation: ``"heading"`` (correct) or the paper's ``"paper"`` Rz(theta_i) (static).
        motor_offset: ``"l"`` (motor at ``l``) or the paper's ``"paper"`` (motor at ``l1``) (static).
    """

    hinge_b: Array
    motor_distance: Array
    arm_cog_distance: Array
    body_mass: Array
    body_cog_b: Array
    body_inertia: Array
    arm_mass: Array
    arm_inertia: Array
    motor_mass: Array
    motor_inertia: Array
    thrust_coefficient: Array
    torque_coefficient: Array
    thrust_efficiency: Array
    yaw_sign: Array
    rotor_speed_min: Array
    rotor_speed_max: Array
    rotor_time_constant: Array
    servo_rate_max: Array
    servo_time_constant: Array
    arm_min: Array
    arm_max: Array
    name: str = eqx.field(static=True, default="custom")
    inertia_model: Literal["full", "diagonal"] = eqx.field(static=True, default="full")
    arm_rotation: Literal["heading", "paper"] = eqx.field(static=True, default="heading")
    motor_offset: Literal["l", "paper"] = eqx.field(static=True, default="l")

    def with_options(self, **options: Any) -> Airframe:
        """Return a copy with other model options or parameters (``dataclasses.replace``)."""
        valid = {f.name for f in dataclasses.fields(self)}
        for key in options:
            if key not in valid:
                raise unknown_key_error(key, valid, "Airframe")
        _check_options(options)
        return dataclasses.replace(self, **options)

    @property
    def total_mass(self) -> Array:
        """Total mass (kg); it does not depend on the arm angles."""
        return self.body_mass + jnp.sum(self.arm_mass, -1) + jnp.sum(self.motor_mass, -1)

    @property
    def span(self) -> Array:
        """A length scale of the vehicle (m): hinge offset plus motor distance, averaged."""
        return jnp.mean(jnp.linalg.norm(self.hinge_b[..., :2], axis=-1) + self.motor_distance, -1)


def _check_options(options: dict[str, Any]) -> None:
    allowed = {
        "inertia_model": ("full", "diagonal"),
        "arm_rotation": ("heading", "paper"),
        "motor_offset": ("l", "paper"),
    }
    for key, values in allowed.items():
        if key in options and options[key] not in values:
            raise ConfigError(key, options[key], f"one of {values}")


class MassProperties(eqx.Module):
    """Mass properties of the whole vehicle for given arm angles.

    Attributes:
        mass: total mass (kg), shape (...).
        cog: centre of gravity in the body frame (m), shape (..., 3).
        inertia: inertia tensor about the CoG, body axes (kg m^2), shape (..., 3, 3).
    """

    mass: Array
    cog: Array
    inertia: Array


def arm_directions(arm_angles: ArrayLike) -> Array:
    """Unit arm directions ``u_i`` in the body frame, shape (..., 4, 3) (paper Eq. 3)."""
    theta = jnp.asarray(arm_angles)
    if theta.shape[-1:] != (4,):
        raise ConfigError(
            "arm_angles",
            tuple(theta.shape),
            "shape (..., 4): one angle per arm, in rad",
            "pass theta_1..theta_4 (e.g. jnp.deg2rad(jnp.array([45.0] * 4)) for the X shape)",
        )
    heading = jnp.asarray(HEADING0) - theta
    return jnp.stack([jnp.cos(heading), jnp.sin(heading), jnp.zeros_like(heading)], -1)


def rotor_positions(airframe: Airframe, arm_angles: ArrayLike) -> Array:
    """Rotor (motor) positions in the body frame (m), shape (..., 4, 3) (paper Eq. 3).

    Args:
        airframe: the vehicle.
        arm_angles: ``theta_i`` (rad), shape (..., 4).
    """
    dist = (
        airframe.arm_cog_distance if airframe.motor_offset == "paper" else airframe.motor_distance
    )
    return airframe.hinge_b + dist[..., None] * arm_directions(arm_angles)


def arm_cog_positions(airframe: Airframe, arm_angles: ArrayLike) -> Array:
    """Arm CoG positions in the body frame (m), shape (..., 4, 3) (paper Eq. 4)."""
    return airframe.hinge_b + airframe.arm_cog_distance[..., None] * arm_directions(arm_angles)


def _arm_inertias(airframe: Airframe, arm_angles: Array) -> Array:
    """Arm inertias about their own CoG in body axes, shape (..., 4, 3, 3) (paper Eq. 9)."""
    angle = arm_angles if airframe.arm_rotation == "paper" else jnp.asarray(HEADING0) - arm_angles
    rot = rot_z(angle)
    diag = airframe.arm_inertia[..., :, :, None] * jnp.eye(3)
    return rot @ diag @ jnp.swapaxes(rot, -1, -2)


def _parallel_axis(mass: Array, d: Array, diagonal: bool) -> Array:
    """Steiner term ``m (|d|^2 I - d d^T)`` (kg m^2) for offsets ``d`` (..., 3)."""
    full = mass[..., None, None] * (
        jnp.sum(d * d, -1)[..., None, None] * jnp.eye(3) - d[..., :, None] * d[..., None, :]
    )
    if diagonal:
        return full * jnp.eye(3)
    return full


def mass_properties(airframe: Airframe, arm_angles: ArrayLike) -> MassProperties:
    """Mass, CoG and inertia about the CoG for given arm angles (paper Eq. 6 and 10).

    Args:
        airframe: the vehicle.
        arm_angles: ``theta_i`` (rad), shape (..., 4).

    Returns:
        :class:`MassProperties` with leading shape ``...``.
    """
    theta = jnp.asarray(arm_angles, dtype=airframe.body_mass.dtype)
    r_motor = rotor_positions(airframe, theta)
    r_arm = arm_cog_positions(airframe, theta)
    m_total = airframe.total_mass
    first_moment = (
        airframe.body_mass * airframe.body_cog_b
        + jnp.sum(airframe.arm_mass[..., None] * r_arm, -2)
        + jnp.sum(airframe.motor_mass[..., None] * r_motor, -2)
    )
    cog = first_moment / m_total
    diagonal = airframe.inertia_model == "diagonal"
    cog_b = cog[..., None, :]
    inertia = (
        airframe.body_inertia
        + _parallel_axis(airframe.body_mass, airframe.body_cog_b - cog, diagonal)
        + jnp.sum(_arm_inertias(airframe, theta), -3)
        + jnp.sum(_parallel_axis(airframe.arm_mass, r_arm - cog_b, diagonal), -3)
        + jnp.sum(airframe.motor_inertia[..., :, :, None] * jnp.eye(3), -3)
        + jnp.sum(_parallel_axis(airframe.motor_mass, r_motor - cog_b, diagonal), -3)
    )
    mass = jnp.broadcast_to(m_total, theta.shape[:-1])
    return MassProperties(mass=mass, cog=cog, inertia=inertia)


def inertia_rate(airframe: Airframe, arm_angles: ArrayLike, arm_rates: ArrayLike) -> Array:
    """Time derivative of the inertia about the CoG, ``dJ/dt`` (kg m^2/s), shape (..., 3, 3).

    Computed exactly by forward-mode autodiff along the arm rates (rad/s, shape (..., 4)).
    """
    theta = jnp.asarray(arm_angles, dtype=airframe.body_mass.dtype)
    rates = jnp.asarray(arm_rates, dtype=theta.dtype)
    _, dj = jax.jvp(lambda a: mass_properties(airframe, a).inertia, (theta,), (rates,))
    return dj


def internal_angular_momentum(
    airframe: Airframe, arm_angles: ArrayLike, arm_rates: ArrayLike
) -> Array:
    """Angular momentum of the arms and motors moving relative to the body (N m s), shape (..., 3).

    About the CoG, body axes: ``sum m_p d_p x d_p' + sum J_arm,i (-theta_i') e_z``, where
    ``d_p`` is each part's offset from the CoG. The motors translate with the arm but keep
    body-parallel axes (paper Eq. 8), so only their translation counts.
    """
    theta = jnp.asarray(arm_angles, dtype=airframe.body_mass.dtype)
    rates = jnp.asarray(arm_rates, dtype=theta.dtype)

    def offsets(a: Array) -> tuple[Array, Array]:
        cog = mass_properties(airframe, a).cog[..., None, :]
        return arm_cog_positions(airframe, a) - cog, rotor_positions(airframe, a) - cog

    (d_arm, d_mot), (v_arm, v_mot) = jax.jvp(offsets, (theta,), (rates,))
    h = jnp.sum(airframe.arm_mass[..., None] * jnp.cross(d_arm, v_arm), -2)
    h = h + jnp.sum(airframe.motor_mass[..., None] * jnp.cross(d_mot, v_mot), -2)
    spin = jnp.stack([jnp.zeros_like(rates), jnp.zeros_like(rates), -rates], -1)
    h_arm_spin = jnp.einsum("...ijk,...ik->...j", _arm_inertias(airframe, theta), spin)
    return h + h_arm_spin


# --------------------------------------------------------------------------------------------
# Presets and validation


_SCHEMA: dict[str, dict[str, str]] = {
    "": {"name": "str", "description": "str"},
    "body": {"mass": "scalar", "cog": "vec3", "inertia": "inertia"},
    "arms": {
        "hinge_offset": "scalar",
        "hinges": "hinges",
        "heights": "vec4",
        "motor_distance": "vec4",
        "cog_distance": "vec4",
        "mass": "vec4",
        "inertia": "principal",
        "min_deg": "scalar",
        "max_deg": "scalar",
    },
    "motors": {"mass": "vec4", "inertia": "principal"},
    "rotors": {
        "thrust_coefficient": "scalar",
        "torque_coefficient": "scalar",
        "efficiency": "vec4",
        "spin": "vec4",
        "speed_min": "scalar",
        "speed_max": "scalar",
        "time_constant": "scalar",
    },
    "servos": {"rate_max_deg": "scalar", "time_constant": "scalar"},
    "model": {"inertia": "str", "arm_rotation": "str", "motor_offset": "str"},
}
_REQUIRED = {
    "body": ("mass", "inertia"),
    "arms": ("motor_distance", "cog_distance", "mass", "inertia"),
    "motors": ("mass", "inertia"),
    "rotors": ("thrust_coefficient", "torque_coefficient", "speed_max"),
    "servos": ("rate_max_deg",),
}
_DEFAULTS: dict[str, dict[str, Any]] = {
    "body": {"cog": [0.0, 0.0, 0.0]},
    "arms": {"heights": 0.0, "min_deg": 0.0, "max_deg": 90.0},
    "rotors": {
        "efficiency": 1.0,
        "spin": [1.0, -1.0, 1.0, -1.0],
        "speed_min": 0.0,
        "time_constant": 0.0,
    },
    "servos": {"time_constant": 0.0},
    "model": {"inertia": "full", "arm_rotation": "heading", "motor_offset": "l"},
}


def list_airframes() -> list[str]:
    """Names of the built-in airframe presets."""
    files = resources.files("morphquad") / "presets"
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml"))


def load_airframe(name_or_path: str | Path = "default") -> Airframe:
    """Load and validate an airframe preset by name (see :func:`list_airframes`) or TOML file.

    Raises:
        ConfigError: the file is missing, has an unknown or missing key, or an invalid value.
    """
    text, source = _read_preset(name_or_path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("file", source, "valid TOML", str(exc), source) from exc
    return airframe_from_dict(data, source=source)


def _read_preset(name_or_path: str | Path) -> tuple[str, str]:
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ConfigError(
                "airframe",
                str(name_or_path),
                "an existing TOML file or a built-in preset name",
                f"built-in presets: {', '.join(list_airframes())}",
            )
        return path.read_text(), str(path)
    name = str(name_or_path)
    if name not in list_airframes():
        import difflib

        close = difflib.get_close_matches(name, list_airframes(), n=1)
        hint = f"did you mean {close[0]!r}?" if close else ""
        raise ConfigError(
            "airframe",
            name,
            f"a built-in preset ({', '.join(list_airframes())}) or a .toml path",
            hint or None,
        )
    res = resources.files("morphquad") / "presets" / f"{name}.toml"
    return res.read_text(), f"preset {name!r}"


def _as_array(value: Any, kind: str, field: str, source: str | None) -> np.ndarray:
    shapes = {"scalar": (), "vec3": (3,), "vec4": (4,), "principal": (3,), "hinges": (4, 3)}
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(
            field, value, f"a number or list of numbers ({kind})", None, source
        ) from exc
    if kind == "inertia":
        if arr.shape == (3,):
            return np.diag(arr)
        if arr.shape == (3, 3):
            return arr
        raise ConfigError(
            field, value, "3 principal moments or a 3x3 matrix (kg m^2)", None, source
        )
    if kind == "principal" and arr.shape == (4, 3):
        return arr
    want = shapes[kind]
    if kind in ("vec4", "principal") and arr.shape == ():
        return np.broadcast_to(arr, (4,) if kind == "vec4" else (3,)).copy()
    if arr.shape != want:
        raise ConfigError(field, value, f"shape {want} ({kind})", None, source)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(field, value, "finite numbers", None, source)
    return arr


def _check_inertia(j: np.ndarray, field: str, source: str | None, strict: bool) -> None:
    if not np.allclose(j, j.T, rtol=1e-9, atol=1e-15):
        raise ConfigError(field, j.tolist(), "a symmetric inertia matrix", None, source)
    ev = np.linalg.eigvalsh(j)
    scale = max(abs(ev).max(), 1e-30)
    if (strict and ev.min() <= 0) or ev.min() < -1e-9 * scale:
        raise ConfigError(
            field,
            j.tolist(),
            "a positive-definite inertia (kg m^2)"
            if strict
            else "a positive semi-definite inertia",
            "check signs and units of the moments",
            source,
        )
    a, b, c = ev
    if a + b < c * (1 - 1e-9) or a + c < b * (1 - 1e-9) or b + c < a * (1 - 1e-9):
        raise ConfigError(
            field,
            ev.tolist(),
            "principal moments satisfying the triangle inequality (each <= sum of the others)",
            "no physical mass distribution has these moments",
            source,
        )


def airframe_from_dict(data: dict[str, Any], source: str | None = None) -> Airframe:
    """Build and validate an airframe from the TOML layout of ``presets/default.toml``.

    Raises:
        ConfigError: naming the field, the value and what was expected.
    """
    for section, value in data.items():
        if section in _SCHEMA[""]:
            continue
        if section not in _SCHEMA:
            raise unknown_key_error(
                section, [s for s in _SCHEMA if s] + list(_SCHEMA[""]), "", source
            )
        if not isinstance(value, dict):
            raise ConfigError(section, value, "a table [" + section + "]", None, source)
        for key in value:
            if key not in _SCHEMA[section]:
                raise unknown_key_error(key, _SCHEMA[section], section, source)
    cfg: dict[str, dict[str, Any]] = {}
    for section in _SCHEMA:
        if not section:
            continue
        cfg[section] = dict(_DEFAULTS.get(section, {}))
        cfg[section].update(data.get(section, {}))
        for key in _REQUIRED.get(section, ()):
            if key not in cfg[section]:
                raise ConfigError(
                    f"{section}.{key}",
                    None,
                    "a value (required field missing)",
                    f"add {key} = ... under [{section}]",
                    source,
                )
    arms = cfg["arms"]
    if "hinges" in arms and "hinge_offset" in arms:
        raise ConfigError(
            "arms.hinges",
            arms["hinges"],
            "either arms.hinges or arms.hinge_offset",
            "give only one",
            source,
        )
    if "hinges" not in arms and "hinge_offset" not in arms:
        raise ConfigError(
            "arms.hinge_offset",
            None,
            "a value (required field missing)",
            "add hinge_offset = h (m) or hinges = [[x, y, z], ...]",
            source,
        )

    def get(section: str, key: str) -> np.ndarray:
        return _as_array(cfg[section][key], _SCHEMA[section][key], f"{section}.{key}", source)

    def positive(section: str, key: str, arr: np.ndarray, allow_zero: bool = False) -> None:
        bad = arr < 0 if allow_zero else arr <= 0
        if np.any(bad):
            sign = "non-negative" if allow_zero else "positive"
            raise ConfigError(f"{section}.{key}", arr.tolist(), f"{sign} values", None, source)

    if "hinges" in arms:
        hinge = get("arms", "hinges")
    else:
        h = get("arms", "hinge_offset")
        positive("arms", "hinge_offset", h, allow_zero=True)
        heights = get("arms", "heights")
        hinge = np.concatenate([float(h) * HINGE_SIGNS, heights[:, None]], 1)
    values: dict[str, np.ndarray] = {}
    for section, key, zero_ok in [
        ("body", "mass", False),
        ("arms", "mass", False),
        ("motors", "mass", False),
        ("arms", "motor_distance", False),
        ("arms", "cog_distance", True),
        ("rotors", "thrust_coefficient", False),
        ("rotors", "torque_coefficient", False),
        ("rotors", "efficiency", False),
        ("rotors", "speed_min", True),
        ("rotors", "speed_max", False),
        ("rotors", "time_constant", True),
        ("servos", "rate_max_deg", False),
        ("servos", "time_constant", True),
    ]:
        arr = get(section, key)
        positive(section, key, arr, zero_ok)
        values[f"{section}.{key}"] = arr
    spin = get("rotors", "spin")
    if not np.all(np.abs(spin) == 1):
        raise ConfigError("rotors.spin", spin.tolist(), "+1 or -1 for each rotor", None, source)
    if values["rotors.speed_min"] >= values["rotors.speed_max"]:
        raise ConfigError(
            "rotors.speed_min",
            float(values["rotors.speed_min"]),
            f"less than rotors.speed_max = {float(values['rotors.speed_max'])}",
            "order the limits",
            source,
        )
    arm_min, arm_max = get("arms", "min_deg"), get("arms", "max_deg")
    if arm_min >= arm_max:
        raise ConfigError(
            "arms.min_deg",
            float(arm_min),
            f"less than arms.max_deg = {float(arm_max)}",
            "order the limits",
            source,
        )
    if arm_min < -180 or arm_max > 180:
        raise ConfigError(
            "arms.max_deg",
            [float(arm_min), float(arm_max)],
            "limits within [-180, 180] deg",
            None,
            source,
        )
    body_j = get("body", "inertia")
    _check_inertia(body_j, "body.inertia", source, strict=True)
    arm_j = get("arms", "inertia")
    motor_j = get("motors", "inertia")
    for name, part_j in (("arms.inertia", arm_j), ("motors.inertia", motor_j)):
        rows = part_j if part_j.ndim == 2 else np.broadcast_to(part_j, (4, 3))
        for row in rows:
            _check_inertia(np.diag(row), name, source, strict=False)
    model = cfg["model"]
    options = {
        "inertia_model": model["inertia"],
        "arm_rotation": model["arm_rotation"],
        "motor_offset": model["motor_offset"],
    }
    try:
        _check_options(options)
    except ConfigError as exc:
        key = {"inertia_model": "inertia"}.get(exc.field, exc.field)
        raise ConfigError(f"model.{key}", exc.value, exc.expected, None, source) from None
    f64 = jnp.float64

    def to_jax(x: Any) -> Array:
        return jnp.asarray(np.asarray(x, dtype=float), dtype=f64)

    af = Airframe(
        hinge_b=to_jax(hinge),
        motor_distance=to_jax(values["arms.motor_distance"]),
        arm_cog_distance=to_jax(values["arms.cog_distance"]),
        body_mass=to_jax(values["body.mass"]),
        body_cog_b=to_jax(get("body", "cog")),
        body_inertia=to_jax(body_j),
        arm_mass=to_jax(values["arms.mass"]),
        arm_inertia=to_jax(np.broadcast_to(arm_j, (4, 3))),
        motor_mass=to_jax(values["motors.mass"]),
        motor_inertia=to_jax(np.broadcast_to(motor_j, (4, 3))),
        thrust_coefficient=to_jax(values["rotors.thrust_coefficient"]),
        torque_coefficient=to_jax(values["rotors.torque_coefficient"]),
        thrust_efficiency=to_jax(values["rotors.efficiency"]),
        yaw_sign=to_jax(spin),
        rotor_speed_min=to_jax(values["rotors.speed_min"]),
        rotor_speed_max=to_jax(values["rotors.speed_max"]),
        rotor_time_constant=to_jax(values["rotors.time_constant"]),
        servo_rate_max=to_jax(np.deg2rad(values["servos.rate_max_deg"])),
        servo_time_constant=to_jax(values["servos.time_constant"]),
        arm_min=to_jax(np.deg2rad(arm_min)),
        arm_max=to_jax(np.deg2rad(arm_max)),
        name=str(data.get("name", "custom")),
        **options,
    )
    _check_reachable_shapes(af, source)
    return af


def _check_reachable_shapes(af: Airframe, source: str | None) -> None:
    """Check every reachable shape (grid over the arm range) is non-singular and has a PD inertia.

    The allocation matrix is singular iff the two same-spin diagonals are parallel:
    ``det M = -2 c_t^3 c_m (r1 - r3) x (r2 - r4)`` (NOTES.md section 4).
    """
    grid = np.linspace(float(af.arm_min), float(af.arm_max), 7)
    mesh = np.stack(np.meshgrid(grid, grid, grid, grid, indexing="ij"), -1).reshape(-1, 4)
    r = np.asarray(rotor_positions(af, jnp.asarray(mesh)))
    d13 = r[:, 0, :2] - r[:, 2, :2]
    d24 = r[:, 1, :2] - r[:, 3, :2]
    cross = np.abs(d13[:, 0] * d24[:, 1] - d13[:, 1] * d24[:, 0])
    span = float(af.span)
    worst = int(np.argmin(cross))
    if cross[worst] < 1e-3 * (2 * span) ** 2:
        raise ConfigError(
            "arms.hinge_offset",
            np.asarray(af.hinge_b)[:, :2].tolist(),
            "hinges that keep the allocation matrix non-singular over the arm range "
            f"(at arm angles {np.rad2deg(mesh[worst]).round(1).tolist()} deg the rotor diagonals "
            "(r1 - r3) and (r2 - r4) are parallel)",
            "move the hinges off the body centre (hinge_offset > 0) or narrow the arm limits",
            source,
        )
    j = np.asarray(mass_properties(af, jnp.asarray(mesh)).inertia)
    ev = np.linalg.eigvalsh(j)
    if np.any(ev[:, 0] <= 0):
        bad = int(np.argmin(ev[:, 0]))
        raise ConfigError(
            "inertia",
            ev[bad].tolist(),
            "a positive-definite total inertia",
            f"at arm angles {np.rad2deg(mesh[bad]).tolist()} deg",
            source,
        )
