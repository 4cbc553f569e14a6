"""Arm-angle schedules: the servo *command* for the four arm angles as a function of time.

A schedule maps a time ``t`` (s, scalar) to the four arm angles ``theta`` (rad, shape ``(4,)``), motor
order 1..4 as in ``docs/conventions.md`` (front-left, front-right, back-right, back-left). 45 deg on
every arm is the X shape; ``(0, 90, 0, 90)`` deg is the H shape (paper Fig. 3).

The simulator passes the schedule value to the servo model as its command; the servo's own rate limit is
applied there, not here. :class:`ServoStep` merely *describes* a rate-limited profile, for example to
compare with the servo model or to command an ideal servo.

Every schedule is an equinox module, so it is a pytree: it is pure, ``jit``-able, and ``vmap``-able
over ``t`` (``jax.vmap(schedule)(ts)`` gives shape ``(N, 4)``) and over its array parameters.

Contract for a new schedule (subclass :class:`AbstractMorphSchedule`):

1. ``__call__(t)`` takes a scalar time in s and returns a float array of shape ``(4,)`` in rad.
2. It is a pure jnp function of ``t`` and of the module's fields (no Python control flow on ``t``).
3. ``rate(t)`` returns the time derivative in rad/s, shape ``(4,)``. The default differentiates
   ``__call__`` with forward-mode autodiff; override it where the schedule has corners, so that the value
   at a corner is the right derivative (the rate that holds just after ``t``).
4. Validate arguments in ``__check_init__`` and raise :class:`~morphquad.errors.ConfigError`; skip checks
   on values that are not concrete (JAX tracers), so that schedules can be built inside ``jit``/``vmap``.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Mapping, Sequence
from typing import Any, Self, cast

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from morphquad.errors import ConfigError, unknown_key_error

__all__ = [
    "AbstractMorphSchedule",
    "Hold",
    "LinearRamp",
    "QuinticRamp",
    "ServoStep",
    "paper_schedule",
    "schedule_from_config",
]

N_ARMS = 4


def _as_float(x: ArrayLike) -> Array:
    """Convert to a floating-point jnp array (float64 when x64 is enabled)."""
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(float)
    return x


_Angles = ArrayLike | Sequence[float]


def _deg(x: _Angles) -> Array:
    """Degrees to radians, as a float array."""
    return jnp.deg2rad(_as_float(jnp.asarray(x)))


def _concrete(x: Any) -> np.ndarray | None:
    """Return ``x`` as a numpy array, or ``None`` when it is a JAX tracer (no value to check)."""
    if isinstance(x, jax.core.Tracer):
        return None
    return np.asarray(x)


def _check_angles(field: str, value: Array) -> None:
    if value.shape != (N_ARMS,):
        raise ConfigError(
            field,
            value,
            f"an array of {N_ARMS} arm angles, shape (4,)",
            "give one angle per arm, motor order 1..4",
        )
    v = _concrete(value)
    if v is not None and not np.all(np.isfinite(v)):
        raise ConfigError(field, v, "finite arm angles", "replace NaN or infinite entries")


def _check_scalar_time(field: str, value: Array) -> None:
    if value.shape != ():
        raise ConfigError(field, value, "a scalar time in s", "give one number")
    v = _concrete(value)
    if v is not None and not np.isfinite(v):
        raise ConfigError(field, float(v), "a finite time in s", "give a finite number")


def _check_order(field_t1: str, t0: Array, t1: Array) -> None:
    a, b = _concrete(t0), _concrete(t1)
    if a is not None and b is not None and not b > a:
        raise ConfigError(
            field_t1,
            float(b),
            f"an end time greater than the start time t0 = {float(a)} s",
            "make t1 > t0 (use Hold for no motion, ServoStep for a step)",
        )


def _check_rate(field: str, value: Array) -> None:
    if value.shape not in ((), (N_ARMS,)):
        raise ConfigError(field, value, "a scalar rate or one per arm, shape () or (4,)", None)
    v = _concrete(value)
    if v is not None and not (np.all(np.isfinite(v)) and np.all(v > 0)):
        raise ConfigError(
            field, v.tolist(), "a finite rate limit > 0 in rad/s", "give a positive rate"
        )


class AbstractMorphSchedule(eqx.Module):
    """Interface of an arm-angle schedule. See the module docstring for the contract."""

    @abc.abstractmethod
    def __call__(self, t: ArrayLike) -> Array:
        """Arm angles at time ``t``.

        Args:
            t: time, s, scalar.

        Returns:
            Arm angles, rad, shape ``(4,)``.
        """

    def rate(self, t: ArrayLike) -> Array:
        """Arm angular rates at time ``t`` (forward-mode derivative of ``__call__``).

        Args:
            t: time, s, scalar.

        Returns:
            d theta / dt, rad/s, shape ``(4,)``.
        """
        t = _as_float(t)
        return cast("Array", jax.jvp(self.__call__, (t,), (jnp.ones_like(t),))[1])


class Hold(AbstractMorphSchedule):
    """Constant arm angles.

    Attributes:
        angles: arm angles, rad, shape ``(4,)``.
    """

    angles: Array = eqx.field(converter=_as_float)

    def __check_init__(self) -> None:
        _check_angles("Hold.angles", self.angles)

    @classmethod
    def from_deg(cls, angles_deg: _Angles) -> Hold:
        """Build from angles in degrees, shape ``(4,)``."""
        return cls(_deg(angles_deg))

    def __call__(self, t: ArrayLike) -> Array:
        """The fixed ``angles`` at every ``t``.

        Args:
            t: time (s), scalar.

        Returns:
            Arm angles (rad), shape ``(4,)``.
        """
        return self.angles + jnp.zeros_like(_as_float(t))

    def rate(self, t: ArrayLike) -> Array:
        """Zero: the arms do not move (rad/s, shape ``(4,)``)."""
        return jnp.zeros_like(self.angles) + jnp.zeros_like(_as_float(t))


class _Ramp(AbstractMorphSchedule):
    """Shared fields and checks of the ramps from ``start`` at ``t0`` to ``end`` at ``t1``."""

    start: eqx.AbstractVar[Array]
    end: eqx.AbstractVar[Array]
    t0: eqx.AbstractVar[Array]
    t1: eqx.AbstractVar[Array]

    def __check_init__(self) -> None:
        name = type(self).__name__
        _check_angles(f"{name}.start", self.start)
        _check_angles(f"{name}.end", self.end)
        _check_scalar_time(f"{name}.t0", self.t0)
        _check_scalar_time(f"{name}.t1", self.t1)
        _check_order(f"{name}.t1", self.t0, self.t1)

    @classmethod
    def from_deg(cls, start_deg: _Angles, end_deg: _Angles, t0: float, t1: float) -> Self:
        """Build from angles in degrees (shape ``(4,)``) and times in s."""
        return cls(_deg(start_deg), _deg(end_deg), _as_float(t0), _as_float(t1))

    def _phase(self, t: ArrayLike) -> Array:
        """Normalised time s in [0, 1] (clipped), scalar."""
        return jnp.clip((_as_float(t) - self.t0) / (self.t1 - self.t0), 0.0, 1.0)


class LinearRamp(_Ramp):
    """Linear motion from ``start`` at ``t0`` to ``end`` at ``t1``, constant outside (paper Fig. 3).

    The velocity jumps at ``t0`` and ``t1`` (docs/paper-notes.md C16: a GPI observer sees impulsive f'''' there).

    Attributes:
        start: arm angles before ``t0``, rad, shape ``(4,)``.
        end: arm angles after ``t1``, rad, shape ``(4,)``.
        t0: start of the motion, s.
        t1: end of the motion, s, ``t1 > t0``.
    """

    start: Array = eqx.field(converter=_as_float)
    end: Array = eqx.field(converter=_as_float)
    t0: Array = eqx.field(converter=_as_float)
    t1: Array = eqx.field(converter=_as_float)

    def __call__(self, t: ArrayLike) -> Array:
        """``start`` until ``t0``, then linear to ``end`` at ``t1``, held after.

        Args:
            t: time (s), scalar.

        Returns:
            Arm angles (rad), shape ``(4,)``.
        """
        return self.start + (self.end - self.start) * self._phase(t)

    def rate(self, t: ArrayLike) -> Array:
        """Right derivative: the ramp rate on ``[t0, t1)``, zero elsewhere, rad/s, shape ``(4,)``."""
        t = _as_float(t)
        moving = (t >= self.t0) & (t < self.t1)
        return jnp.where(moving, (self.end - self.start) / (self.t1 - self.t0), 0.0)


class QuinticRamp(_Ramp):
    """Smooth motion with zero velocity and acceleration at both ends.

    ``theta(t) = start + (end - start) p(s)``, ``s = (t - t0) / (t1 - t0)`` clipped to [0, 1],
    ``p(s) = 10 s^3 - 15 s^4 + 6 s^5`` (minimum-jerk profile). Peak rate ``1.875 |end - start| / (t1 - t0)``
    at mid-motion.

    Attributes:
        start: arm angles before ``t0``, rad, shape ``(4,)``.
        end: arm angles after ``t1``, rad, shape ``(4,)``.
        t0: start of the motion, s.
        t1: end of the motion, s, ``t1 > t0``.
    """

    start: Array = eqx.field(converter=_as_float)
    end: Array = eqx.field(converter=_as_float)
    t0: Array = eqx.field(converter=_as_float)
    t1: Array = eqx.field(converter=_as_float)

    def __call__(self, t: ArrayLike) -> Array:
        """``start`` until ``t0``, then a minimum-jerk quintic to ``end`` at ``t1``, held after.

        Args:
            t: time (s), scalar.

        Returns:
            Arm angles (rad), shape ``(4,)``.
        """
        s = self._phase(t)
        p = s**3 * (10.0 + s * (-15.0 + 6.0 * s))
        return self.start + (self.end - self.start) * p


class ServoStep(AbstractMorphSchedule):
    """A step command at ``t0`` followed at the servo rate limit.

    Each arm moves linearly at ``rate_limit`` towards its end angle and stops there, so arm ``i`` takes
    ``|end_i - start_i| / rate_limit_i`` seconds (see :meth:`duration`).

    Attributes:
        start: arm angles before ``t0``, rad, shape ``(4,)``.
        end: target arm angles, rad, shape ``(4,)``.
        t0: time of the step, s.
        rate_limit: servo rate limit, rad/s, > 0, scalar or shape ``(4,)``.
    """

    start: Array = eqx.field(converter=_as_float)
    end: Array = eqx.field(converter=_as_float)
    t0: Array = eqx.field(converter=_as_float)
    rate_limit: Array = eqx.field(converter=_as_float)

    def __check_init__(self) -> None:
        _check_angles("ServoStep.start", self.start)
        _check_angles("ServoStep.end", self.end)
        _check_scalar_time("ServoStep.t0", self.t0)
        _check_rate("ServoStep.rate_limit", self.rate_limit)

    @classmethod
    def from_deg(
        cls, start_deg: _Angles, end_deg: _Angles, t0: float, rate_deg_s: _Angles
    ) -> ServoStep:
        """Build from angles in degrees (shape ``(4,)``), ``t0`` in s and a rate in deg/s."""
        return cls(_deg(start_deg), _deg(end_deg), _as_float(t0), _deg(rate_deg_s))

    def duration(self) -> Array:
        """Time each arm takes to reach its end angle, s, shape ``(4,)``."""
        return jnp.abs(self.end - self.start) / self.rate_limit

    def __call__(self, t: ArrayLike) -> Array:
        """Each arm from ``start`` towards ``end`` at ``rate_limit`` from ``t0``, held on arrival.

        Args:
            t: time (s), scalar.

        Returns:
            Arm angles (rad), shape ``(4,)``.
        """
        delta = self.end - self.start
        travelled = self.rate_limit * jnp.maximum(_as_float(t) - self.t0, 0.0)
        # clip, not sign(delta) * min(travelled, |delta|): same values, and the derivative with
        # respect to ``end`` stays 1 for an arm that does not move (sign' = 0 at delta = 0)
        return self.start + jnp.clip(delta, -travelled, travelled)

    def rate(self, t: ArrayLike) -> Array:
        """Right derivative: ``sign(delta) rate_limit`` while an arm moves, else 0, rad/s, ``(4,)``."""
        t = _as_float(t)
        moving = (t >= self.t0) & (t < self.t0 + self.duration())
        return jnp.where(moving, jnp.sign(self.end - self.start) * self.rate_limit, 0.0)


def paper_schedule() -> LinearRamp:
    """The paper's morph (Fig. 3): all arms 45 deg, linearly to (0, 90, 0, 90) deg between 7 and 8 s."""
    return LinearRamp.from_deg([45.0] * 4, [0.0, 90.0, 0.0, 90.0], 7.0, 8.0)


# --- configuration ----------------------------------------------------------------------------------

_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    # kind: (required keys, optional keys), "kind" itself excluded
    "hold": (("angles_deg",), ()),
    "linear": (("start_deg", "end_deg", "t0", "t1"), ()),
    "quintic": (("start_deg", "end_deg", "t0", "t1"), ()),
    "servo_step": (("start_deg", "end_deg", "t0", "rate_deg_s"), ()),
}


def _cfg_number(cfg: Mapping[str, Any], key: str, section: str, source: str | None) -> float:
    value = cfg[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{section}.{key}", value, "a finite number", None, source)
    return float(value)


def _cfg_angles(cfg: Mapping[str, Any], key: str, section: str, source: str | None) -> list[float]:
    value = cfg[key]
    ok = (
        isinstance(value, list | tuple)
        and len(value) == N_ARMS
        and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in value
        )
    )
    if not ok:
        raise ConfigError(
            f"{section}.{key}",
            value,
            "a list of 4 finite arm angles in degrees",
            "write e.g. [45, 45, 45, 45] (motor order 1..4)",
            source,
        )
    return [float(v) for v in value]


def schedule_from_config(
    cfg: Mapping[str, Any], section: str = "morph", source: str | None = None
) -> AbstractMorphSchedule:
    """Build a schedule from a configuration table (e.g. the ``[morph]`` table of a scenario TOML).

    Keys by ``kind`` (angles in degrees, times in s, rates in deg/s):

    - ``hold``: ``angles_deg``
    - ``linear``, ``quintic``: ``start_deg``, ``end_deg``, ``t0``, ``t1``
    - ``servo_step``: ``start_deg``, ``end_deg``, ``t0``, ``rate_deg_s``

    Example: ``{"kind": "linear", "start_deg": [45]*4, "end_deg": [0, 90, 0, 90], "t0": 7.0, "t1": 8.0}``.

    Args:
        cfg: the table.
        section: dotted name of the table, used in error messages.
        source: file the table came from, used in error messages.

    Returns:
        The schedule.

    Raises:
        ConfigError: missing ``kind`` or unknown kind, a missing or unknown key, a wrong type or
            length, ``t1 <= t0``, ``rate_deg_s <= 0``.
    """
    if not isinstance(cfg, Mapping):
        raise ConfigError(section, cfg, "a table (dict) with a 'kind' key", None, source)
    if "kind" not in cfg:
        raise ConfigError(
            f"{section}.kind", None, f"one of {', '.join(_KEYS)}", "add a 'kind' key", source
        )
    kind = cfg["kind"]
    if kind not in _KEYS:
        raise ConfigError(
            f"{section}.kind", kind, f"one of {', '.join(_KEYS)}", "use a known kind", source
        )
    required, optional = _KEYS[kind]
    valid = {"kind", *required, *optional}
    for key in cfg:
        if key not in valid:
            raise unknown_key_error(key, valid, section, source)
    for key in required:
        if key not in cfg:
            raise ConfigError(
                f"{section}.{key}",
                None,
                f"a value (required for kind {kind!r})",
                f"add {key!r}",
                source,
            )

    if kind == "hold":
        return Hold.from_deg(_cfg_angles(cfg, "angles_deg", section, source))
    start = _cfg_angles(cfg, "start_deg", section, source)
    end = _cfg_angles(cfg, "end_deg", section, source)
    t0 = _cfg_number(cfg, "t0", section, source)
    if kind == "servo_step":
        rate = _cfg_number(cfg, "rate_deg_s", section, source)
        if rate <= 0:
            raise ConfigError(
                f"{section}.rate_deg_s",
                rate,
                "a rate > 0 in deg/s",
                "e.g. 45 (docs/paper-notes.md §3)",
                source,
            )
        return ServoStep.from_deg(start, end, t0, rate)
    t1 = _cfg_number(cfg, "t1", section, source)
    if not t1 > t0:
        raise ConfigError(
            f"{section}.t1", t1, f"an end time > t0 = {t0} s", "make t1 greater than t0", source
        )
    cls = LinearRamp if kind == "linear" else QuinticRamp
    return cls.from_deg(start, end, t0, t1)
