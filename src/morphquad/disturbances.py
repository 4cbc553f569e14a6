"""Disturbance signals, channel and force/torque disturbances, wind (gust, Dryden turbulence), drag.

Scalar signals (:class:`AbstractSignal`) are equinox modules with float array parameters: pure, jit-
and vmap-able over ``t`` and over parameters (a field of shape ``(B,)`` gives values of shape ``(B,)``).
Contract for a new signal: ``__call__(t)`` maps a time in s (any shape) to values of shape
``broadcast(t.shape, parameter shapes)`` in the unit of the quantity, in pure jnp; ``__check_init__``
validates concrete parameters with :class:`~morphquad.errors.ConfigError` (tracers are skipped).
Channel disturbances are angular accelerations in rad/s^2 added to ``x'' = f + b u + d`` (docs/paper-notes.md §1).
"""

from __future__ import annotations

import abc
import functools
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Literal, cast

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from morphquad.errors import ConfigError, unknown_key_error


def _as_float(x: ArrayLike) -> Array:
    """Convert to a floating-point jnp array (float64 when x64 is enabled)."""
    x = jnp.asarray(x)
    return x if jnp.issubdtype(x.dtype, jnp.floating) else x.astype(float)


_RULES: dict[str, tuple[Callable[[np.ndarray], Any], str]] = {
    "finite": (np.isfinite, "finite values"),
    "pos": (lambda v: np.isfinite(v) & (v > 0), "finite values > 0"),
    "nonneg": (lambda v: np.isfinite(v) & (v >= 0), "finite values >= 0"),
    "fraction": (lambda v: (v >= 0) & (v <= 1), "values in [0, 1]"),
}


def _validate(obj: eqx.Module, vec3: Sequence[str] = (), **rules: Sequence[str]) -> None:
    """Check fields of ``obj``: ``rule=(names...)`` with the rules of ``_RULES``.

    ``vec3`` names must have shape ``(..., 3)``. Tracers are skipped (nothing to check while
    tracing).
    """
    cls = type(obj).__name__
    for name in vec3:
        if getattr(obj, name).shape[-1:] != (3,):
            raise ConfigError(f"{cls}.{name}", getattr(obj, name), "a 3-vector, shape (..., 3)")
    for rule, names in rules.items():
        ok, expected = _RULES[rule]
        for name in names:
            x = getattr(obj, name)
            if not isinstance(x, jax.core.Tracer) and not np.all(ok(np.asarray(x))):
                raise ConfigError(f"{cls}.{name}", np.asarray(x).tolist(), expected)


def _check_signal(field: str, s: Any) -> None:
    if not isinstance(s, AbstractSignal):
        raise ConfigError(field, s, "an AbstractSignal", "use Zero() for no disturbance")


class AbstractSignal(eqx.Module):
    """A scalar signal of time. See the module docstring for the contract."""

    @abc.abstractmethod
    def __call__(self, t: ArrayLike) -> Array:
        """Value at time ``t`` (s); shape ``broadcast(t.shape, parameter shapes)``."""


class Zero(AbstractSignal):
    """The zero signal."""

    def __call__(self, t: ArrayLike) -> Array:
        """Zero at every ``t``.

        Args:
            t: time (s), any shape.

        Returns:
            The value (unit of the quantity), shape of ``t``.
        """
        return jnp.zeros_like(_as_float(t))


class Constant(AbstractSignal):
    """A constant ``value`` (unit of the quantity)."""

    value: Array = eqx.field(converter=_as_float)

    def __check_init__(self) -> None:
        _validate(self, finite=("value",))

    def __call__(self, t: ArrayLike) -> Array:
        """``value`` at every ``t``.

        Args:
            t: time (s), any shape.

        Returns:
            The value (unit of the quantity), shape of ``t``.
        """
        return self.value + jnp.zeros_like(_as_float(t))


class Sine(AbstractSignal):
    """``amplitude sin(frequency_rad_s t + phase) + offset``; ``Sine(8, 2)`` is the paper's 8 sin(2t).

    Attributes:
        amplitude: unit of the quantity.
        frequency_rad_s: angular frequency, rad/s.
        phase: rad.
        offset: unit of the quantity.
    """

    amplitude: Array = eqx.field(converter=_as_float)
    frequency_rad_s: Array = eqx.field(converter=_as_float)
    phase: Array = eqx.field(converter=_as_float, default=0.0)
    offset: Array = eqx.field(converter=_as_float, default=0.0)

    def __check_init__(self) -> None:
        _validate(self, finite=("amplitude", "frequency_rad_s", "phase", "offset"))

    def __call__(self, t: ArrayLike) -> Array:
        """``amplitude sin(frequency_rad_s t + phase) + offset``.

        Args:
            t: time (s), any shape.

        Returns:
            The value (unit of the quantity), shape of ``t``.
        """
        phase = self.frequency_rad_s * _as_float(t) + self.phase
        return self.amplitude * jnp.sin(phase) + self.offset


class Square(AbstractSignal):
    """Square wave between ``high = offset + amplitude`` and ``low = offset - amplitude``.

    Levels: ``+amplitude`` and ``-amplitude`` about ``offset`` (zero mean at 50 % duty); for a 0/A
    pulse train set ``amplitude = offset = A/2``. High on ``[t0 + k period, t0 + (k + duty)
    period)`` for every integer ``k``, low otherwise; periodic also before ``t0`` (wrap in
    :class:`Window` to switch it on at a time).

    Attributes:
        amplitude: half the peak-to-peak value, unit of the quantity.
        period: s, > 0.
        duty: fraction of the period spent high, in [0, 1].
        t0: time of a rising edge, s.
        offset: mean of the two levels, unit of the quantity.
    """

    amplitude: Array = eqx.field(converter=_as_float)
    period: Array = eqx.field(converter=_as_float)
    duty: Array = eqx.field(converter=_as_float, default=0.5)
    t0: Array = eqx.field(converter=_as_float, default=0.0)
    offset: Array = eqx.field(converter=_as_float, default=0.0)

    def __check_init__(self) -> None:
        _validate(self, finite=("amplitude", "t0", "offset"), pos=("period",), fraction=("duty",))

    def __call__(self, t: ArrayLike) -> Array:
        """``high`` for the first ``duty`` of each period from ``t0``, else ``low``.

        Args:
            t: time (s), any shape.

        Returns:
            The value (unit of the quantity), shape of ``t``.
        """
        phase = jnp.mod(_as_float(t) - self.t0, self.period) / self.period
        return self.offset + jnp.where(phase < self.duty, self.amplitude, -self.amplitude)


class Step(AbstractSignal):
    """``amplitude`` for ``t >= t0``, 0 before (unit of the quantity; ``t0`` in s)."""

    amplitude: Array = eqx.field(converter=_as_float)
    t0: Array = eqx.field(converter=_as_float, default=0.0)

    def __check_init__(self) -> None:
        _validate(self, finite=("amplitude", "t0"))

    def __call__(self, t: ArrayLike) -> Array:
        """``amplitude`` from ``t0`` on, 0 before.

        Args:
            t: time (s), any shape.

        Returns:
            The value (unit of the quantity), shape of ``t``.
        """
        return jnp.where(_as_float(t) >= self.t0, self.amplitude, 0.0)


class Ramp(AbstractSignal):
    """``slope (t - t0)`` for ``t >= t0``, 0 before (slope in unit/s; ``t0`` in s)."""

    slope: Array = eqx.field(converter=_as_float)
    t0: Array = eqx.field(converter=_as_float, default=0.0)

    def __check_init__(self) -> None:
        _validate(self, finite=("slope", "t0"))

    def __call__(self, t: ArrayLike) -> Array:
        """``slope (t - t0)`` from ``t0`` on, 0 before.

        Args:
            t: time (s), any shape.

        Returns:
            The value (unit of the quantity), shape of ``t``.
        """
        return self.slope * jnp.maximum(_as_float(t) - self.t0, 0.0)


class Window(AbstractSignal):
    """``signal(t)`` for ``t_start <= t < t_end``, 0 outside (``t_end`` s, may be ``inf``)."""

    signal: AbstractSignal
    t_start: Array = eqx.field(converter=_as_float)
    t_end: Array = eqx.field(converter=_as_float, default=math.inf)

    def __check_init__(self) -> None:
        _check_signal("Window.signal", self.signal)
        _validate(self, finite=("t_start",))
        a, b = self.t_start, self.t_end
        if not isinstance(a - b, jax.core.Tracer) and not np.all(np.asarray(b > a)):
            raise ConfigError("Window.t_end", np.asarray(b).tolist(), f"a time > t_start = {a}")

    def __call__(self, t: ArrayLike) -> Array:
        """``signal(t)`` inside ``[t_start, t_end)``, 0 outside.

        Args:
            t: time (s), any shape.

        Returns:
            The value (unit of the quantity), shape of ``t``.
        """
        t = _as_float(t)
        return jnp.where((t >= self.t_start) & (t < self.t_end), self.signal(t), 0.0)


class Sum(AbstractSignal):
    """The sum of a non-empty tuple of signals."""

    signals: tuple[AbstractSignal, ...] = eqx.field(converter=tuple)

    def __check_init__(self) -> None:
        if len(self.signals) == 0:
            raise ConfigError("Sum.signals", self.signals, "at least one signal", "use Zero()")
        for i, s in enumerate(self.signals):
            _check_signal(f"Sum.signals[{i}]", s)

    def __call__(self, t: ArrayLike) -> Array:
        """The sum of the signals at ``t``.

        Args:
            t: time (s), any shape.

        Returns:
            The value (unit of the quantity), shape of ``t``.
        """
        total = self.signals[0](t)
        for s in self.signals[1:]:
            total = total + s(t)
        return total


def _stack(signals: Sequence[AbstractSignal], t: ArrayLike) -> Array:
    return jnp.stack(jnp.broadcast_arrays(*(s(t) for s in signals)), axis=-1)


class ChannelDisturbance(eqx.Module):
    """External angular accelerations on the roll, pitch, yaw channels, rad/s^2 (docs/paper-notes.md §1).

    Attributes:
        roll, pitch, yaw: signals in rad/s^2 (default :class:`Zero`).
    """

    roll: AbstractSignal = Zero()
    pitch: AbstractSignal = Zero()
    yaw: AbstractSignal = Zero()

    def __check_init__(self) -> None:
        for name in ("roll", "pitch", "yaw"):
            _check_signal(f"ChannelDisturbance.{name}", getattr(self, name))

    def __call__(self, t: ArrayLike) -> Array:
        """``d(t)``, rad/s^2, shape ``(..., 3)`` (roll, pitch, yaw)."""
        return _stack((self.roll, self.pitch, self.yaw), t)


class ForceTorque(eqx.Module):
    """External force (N) and torque (N m) at the centre of gravity.

    Attributes:
        force: 3 signals (x, y, z), N.
        torque: 3 signals (x, y, z), N m.
        frame: ``"body"`` (FRD) or ``"world"`` (NED), for both vectors.
    """

    force: tuple[AbstractSignal, ...] = eqx.field(converter=tuple, default=(Zero(),) * 3)
    torque: tuple[AbstractSignal, ...] = eqx.field(converter=tuple, default=(Zero(),) * 3)
    frame: Literal["body", "world"] = eqx.field(static=True, default="body")

    def __check_init__(self) -> None:
        for name in ("force", "torque"):
            sigs = getattr(self, name)
            if len(sigs) != 3:
                raise ConfigError(f"ForceTorque.{name}", sigs, "a tuple of 3 signals (x, y, z)")
            for i, s in enumerate(sigs):
                _check_signal(f"ForceTorque.{name}[{i}]", s)
        if self.frame not in ("body", "world"):
            raise ConfigError("ForceTorque.frame", self.frame, "'body' or 'world'")

    def __call__(self, t: ArrayLike) -> tuple[Array, Array]:
        """``(force, torque)``, N and N m, each of shape ``(..., 3)`` in :attr:`frame`."""
        return _stack(self.force, t), _stack(self.torque, t)


class Gust(eqx.Module):
    """1-cosine gust ``v = A/2 (1 - cos(2 pi (t - t0) / T))`` on ``[t0, t0 + T)``, 0 outside.

    The peak ``A`` is reached at mid-window ``t0 + T/2``.

    Attributes:
        amplitude_w: peak gust velocity A, NED world, m/s, shape ``(3,)``.
        t0: start, s.
        duration: T, s, > 0.
    """

    amplitude_w: Array = eqx.field(converter=_as_float)
    t0: Array = eqx.field(converter=_as_float)
    duration: Array = eqx.field(converter=_as_float)

    def __check_init__(self) -> None:
        _validate(self, vec3=("amplitude_w",), finite=("amplitude_w", "t0"), pos=("duration",))

    def __call__(self, t: ArrayLike) -> Array:
        """Gust velocity, NED world, m/s, shape ``(..., 3)``."""
        s = (_as_float(t) - self.t0) / self.duration
        shape = jnp.where((s >= 0) & (s < 1), 0.5 * (1.0 - jnp.cos(2.0 * jnp.pi * s)), 0.0)
        return shape[..., None] * self.amplitude_w


class DrydenTurbulence(eqx.Module):
    """Dryden turbulence (MIL-F-8785C), frozen field advected at airspeed ``V``.

    Time constants ``T_i = L_i / V``; ``u`` along the horizontal mean wind, ``v`` horizontal to its
    right, ``w`` down. Shaping filters and autocorrelations (``tau`` lag, s):

    - ``H_u(s) ~ 1 / (1 + T_u s)``: ``R_u = sigma_u^2 exp(-tau / T_u)``;
    - ``H_v(s) ~ (1 + sqrt(3) T_v s) / (1 + T_v s)^2``:
      ``R_v = sigma_v^2 (1 - tau / (2 T_v)) exp(-tau / T_v)``; the same for ``w``.

    Gains make the stationary standard deviations exactly ``sigma``.

    Attributes:
        sigma: intensities (sigma_u, sigma_v, sigma_w), m/s, >= 0, shape ``(3,)``.
        length_scale: (L_u, L_v, L_w), m, > 0, shape ``(3,)``.
        airspeed: V, m/s, > 0 (for a hovering vehicle, the mean wind speed).
    """

    sigma: Array = eqx.field(converter=_as_float)
    length_scale: Array = eqx.field(converter=_as_float)
    airspeed: Array = eqx.field(converter=_as_float)

    def __check_init__(self) -> None:
        _validate(
            self, ("sigma", "length_scale"), nonneg=("sigma",), pos=("length_scale", "airspeed")
        )


class Wind(eqx.Module):
    """Wind velocity in the NED world frame, m/s: mean + optional gust + optional turbulence.

    ``__call__`` gives the deterministic part (mean + gust); the random turbulent part is
    precomputed with :func:`wind_series`.

    Attributes:
        mean_w: mean wind (velocity of the air), NED world, m/s, shape ``(3,)``.
        gust: optional :class:`Gust`.
        turbulence: optional :class:`DrydenTurbulence`.
    """

    mean_w: Array = eqx.field(converter=_as_float, default=(0.0, 0.0, 0.0))
    gust: Gust | None = None
    turbulence: DrydenTurbulence | None = None

    def __check_init__(self) -> None:
        _validate(self, vec3=("mean_w",), finite=("mean_w",))
        if not isinstance(self.gust, Gust | None):
            raise ConfigError("Wind.gust", self.gust, "a Gust or None")
        if not isinstance(self.turbulence, DrydenTurbulence | None):
            raise ConfigError("Wind.turbulence", self.turbulence, "a DrydenTurbulence or None")

    def __call__(self, t: ArrayLike) -> Array:
        """Mean + gust wind velocity, NED world, m/s, shape ``(..., 3)``."""
        t = _as_float(t)
        v = jnp.broadcast_to(self.mean_w, (*t.shape, 3))
        return v if self.gust is None else v + self.gust(t)


_GL_X, _GL_W = np.polynomial.legendre.leggauss(10)
_Carry = tuple[Array, Array, Array]


def _second_order_discretisation(T: Array, dt: Array) -> tuple[Array, Array, Array, Array]:
    """Exact discretisation of the unit-variance Dryden v/w filter ``(1 + sqrt3 T s)/(1 + T s)^2``.

    Controllable form ``x1' = x2``, ``x2' = -x1/T^2 - 2 x2/T + n``, ``y = x1/T^2 + sqrt(3) x2/T``,
    white noise of intensity ``q = T`` so that ``var y = 1`` (stationary ``P = diag(qT^3/4, qT/4)``).

    Returns:
        ``(Ad, L, P_sqrt, C)``: transition matrix (2, 2), Cholesky factor of the discrete noise
        covariance (2, 2), square root of the diagonal stationary covariance (2,), output row (2,).
    """
    r = dt / T
    Ad = jnp.exp(-r) * jnp.array([[1.0 + r, dt], [-r / T, 1.0 - r]])  # exp(A dt), double pole
    q = T
    P = jnp.array([q * T**3 / 4, q * T / 4])
    # Qd = q int_0^dt g g^T ds, g(s) = exp(A s) B = exp(-s/T) (s, 1 - s/T). 10-node Gauss-Legendre is
    # exact to rounding for dt/T <= 0.5; above that, P - Ad P Ad^T has no harmful cancellation.
    s = 0.5 * dt * (jnp.asarray(_GL_X) + 1.0)
    g = jnp.exp(-s / T) * jnp.stack([s, 1.0 - s / T])
    Q_gauss = q * (g * (0.5 * dt * jnp.asarray(_GL_W))) @ g.T
    Qd = jnp.where(r > 0.5, jnp.diag(P) - Ad @ jnp.diag(P) @ Ad.T, Q_gauss)
    # Cholesky by hand: Q22 - Q12^2/Q11 = det/Q11 is about Q22/4 for small dt, no cancellation.
    l11 = jnp.sqrt(Qd[0, 0])
    l21 = Qd[1, 0] / l11
    L = jnp.array([[l11, 0.0], [l21, jnp.sqrt(jnp.maximum(Qd[1, 1] - l21**2, 0.0))]])
    return Ad, L, jnp.sqrt(P), jnp.array([1.0 / T**2, jnp.sqrt(3.0) / T])


def dryden_series(
    turbulence: DrydenTurbulence, key: Array, dt: float | Array, n_steps: int
) -> Array:
    """Sampled Dryden turbulence in its own axes (u, v, w), m/s, shape ``(n_steps, 3)``.

    Exact discretisation: the filter states are propagated with their exact transition matrices
    (``u``: ``u_{k+1} = a u_k + sigma_u sqrt(1 - a^2) n_k``, ``a = exp(-dt/T_u)``), driven by Gaussian
    increments with the exact discrete covariance, from an initial state drawn from the stationary
    distribution. The samples ``y_k = y(k dt)`` thus have exactly the continuous Dryden
    autocorrelation at the sample times for any ``dt`` (no small-``dt`` approximation).

    Args:
        turbulence: intensities, length scales, airspeed.
        key: ``jax.random`` key.
        dt: sample time, s, > 0.
        n_steps: number of samples (static int >= 1).
    """
    return cast("Array", _dryden(turbulence, key, _check_series(dt, n_steps), int(n_steps)))


def _check_series(dt: float | Array, n_steps: int) -> Array:
    if not isinstance(n_steps, int | np.integer) or n_steps < 1:
        raise ConfigError("n_steps", n_steps, "an int >= 1 (number of samples)")
    dt = _as_float(dt)
    if not isinstance(dt, jax.core.Tracer) and not float(dt) > 0:
        raise ConfigError("dt", float(dt), "a sample time > 0 s")
    return dt


@functools.partial(jax.jit, static_argnums=3)
def _dryden(turbulence: DrydenTurbulence, key: Array, dt: Array, n_steps: int) -> Array:
    T = turbulence.length_scale / turbulence.airspeed
    a_u, b_u = jnp.exp(-dt / T[0]), jnp.sqrt(-jnp.expm1(-2.0 * dt / T[0]))
    Av, Lv, Pv, Cv = _second_order_discretisation(T[1], dt)
    Aw, Lw, Pw, Cw = _second_order_discretisation(T[2], dt)
    k0, k1 = jax.random.split(key)
    n0 = jax.random.normal(k0, (5,), dtype=dt.dtype)
    noise = jax.random.normal(k1, (n_steps, 5), dtype=dt.dtype)

    def step(carry: _Carry, n: Array) -> tuple[_Carry, Array]:
        u, xv, xw = carry
        y = jnp.stack([u, Cv @ xv, Cw @ xw])
        return (a_u * u + b_u * n[0], Av @ xv + Lv @ n[1:3], Aw @ xw + Lw @ n[3:5]), y

    _, ys = jax.lax.scan(step, (n0[0], Pv * n0[1:3], Pw * n0[3:5]), noise)
    return ys * turbulence.sigma


def wind_series(wind: Wind, key: Array, dt: float | Array, n_steps: int) -> Array:
    """Total wind at ``t_k = k dt``, NED world, m/s, shape ``(n_steps, 3)``.

    Mean + gust + turbulence; the turbulence axes are turned so that ``u`` lies along the horizontal
    mean wind (north when there is none) and ``w`` is down. Index it as ``series[floor(t / dt)]``.

    Args:
        wind: the wind model.
        key: ``jax.random`` key (unused without turbulence).
        dt: sample time, s, > 0.
        n_steps: number of samples (static int).
    """
    return cast("Array", _wind_series(wind, key, _check_series(dt, n_steps), int(n_steps)))


@functools.partial(jax.jit, static_argnums=3)
def _wind_series(wind: Wind, key: Array, dt: Array, n_steps: int) -> Array:
    v = wind(jnp.arange(n_steps) * dt)
    if wind.turbulence is None:
        return v
    uvw = _dryden(wind.turbulence, key, dt, n_steps)
    psi = jnp.arctan2(wind.mean_w[1], wind.mean_w[0])
    c, s = jnp.cos(psi), jnp.sin(psi)
    return cast("Array", v + uvw @ jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T)


DEFAULT_DRAG_COEFFS: tuple[float, float, float] = (0.2, 0.2, 0.05)
"""Rotor-drag coefficients (k_x, k_y, k_z), N s/m, for the 0.54 kg reference vehicle. An assumed
order of magnitude: in-plane about 0.4 1/s times the mass, as measured on small quadrotors (Faessler
et al., RA-L 2018); much smaller along the thrust axis."""


def drag_force(
    rel_air_velocity_b: ArrayLike, drag_coeffs: ArrayLike | Sequence[float] = DEFAULT_DRAG_COEFFS
) -> Array:
    """Linear rotor-drag force ``F_b = -diag(k_x, k_y, k_z) v_rel_b``.

    Args:
        rel_air_velocity_b: vehicle velocity minus wind velocity, body FRD, m/s, shape ``(..., 3)``
        drag_coeffs: (k_x, k_y, k_z), N s/m, >= 0, shape ``(3,)`` or ``(..., 3)``.

    Returns:
        Drag force, body FRD, N, shape ``(..., 3)``; opposes the relative velocity on every axis.
    """
    k = _as_float(jnp.asarray(drag_coeffs))
    if not isinstance(k, jax.core.Tracer) and not np.all(np.asarray(k) >= 0):
        raise ConfigError("drag_coeffs", np.asarray(k).tolist(), "coefficients >= 0 N s/m")
    return -k * _as_float(rel_air_velocity_b)


def _table(
    cfg: Any, required: Sequence[str], optional: Sequence[str], section: str, source: str | None
) -> None:
    """Check that ``cfg`` is a table with every required key and no unknown key."""
    if not isinstance(cfg, Mapping):
        raise ConfigError(section, cfg, "a table (dict)", None, source)
    valid = {*required, *optional}
    for key in cfg:
        if key not in valid:
            raise unknown_key_error(key, valid, section, source)
    for key in required:
        if key not in cfg:
            raise ConfigError(f"{section}.{key}", None, "a value", f"add {key!r}", source)


def _value(cfg: Mapping[str, Any], key: str, section: str, source: str | None) -> Any:
    """A number or a list of numbers from ``cfg[key]`` (values are checked by the classes)."""
    v = cfg[key]
    items = v if isinstance(v, list | tuple) else [v]
    if not items or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in items):
        raise ConfigError(f"{section}.{key}", v, "a number (or a list of numbers)", None, source)
    return [float(x) for x in v] if isinstance(v, list | tuple) else float(v)


def _values(cfg: Mapping[str, Any], section: str, source: str | None) -> dict[str, Any]:
    return {k: _value(cfg, k, section, source) for k in cfg if k not in ("kind", "window")}


def _build(factory: Callable[..., Any], section: str, source: str | None,
           rename: Mapping[str, str], **kwargs: Any) -> Any:  # fmt: skip
    """Call ``factory``; re-raise a class validation error under the configuration key's name."""
    try:
        return factory(**kwargs)
    except ConfigError as err:
        key = err.field.split(".")[-1]
        field = f"{section}.{rename.get(key, key)}"
        raise ConfigError(field, err.value, err.expected, err.fix, source) from err


# kind: (class, required keys, optional keys); keys are the class's field names except frequency.
_SIGNALS: dict[str, tuple[type[AbstractSignal], tuple[str, ...], tuple[str, ...]]] = {
    "sine": (Sine, ("amplitude",), ("frequency", "frequency_hz", "phase", "offset")),
    "square": (Square, ("amplitude", "period"), ("duty", "t0", "offset")),
    "step": (Step, ("amplitude",), ("t0",)),
    "ramp": (Ramp, ("slope",), ("t0",)),
    "constant": (Constant, ("value",), ()),
    "zero": (Zero, (), ()),
    "sum": (Sum, ("terms",), ()),
}
_FREQ_KEYS = ("frequency", "frequency_hz")


def signal_from_config(
    cfg: Mapping[str, Any], section: str = "disturbance", source: str | None = None
) -> AbstractSignal:
    """Build a signal from a configuration table (scenario TOML).

    Kinds and keys (SI units; phase in rad):

    - ``sine``: ``amplitude``, one of ``frequency`` (rad/s) or ``frequency_hz``; optional ``phase``,
      ``offset``.
    - ``square``: ``amplitude``, ``period``; optional ``duty`` (0.5), ``t0`` (0), ``offset`` (0);
      levels ``offset +- amplitude``.
    - ``step``: ``amplitude``, optional ``t0``; ``ramp``: ``slope``, optional ``t0``;
      ``constant``: ``value``; ``zero``: no key; ``sum``: ``terms`` (a list of signal tables).
    - every kind: optional ``window = [t_start, t_end]`` (s; ``t_end`` may be ``inf``).

    Example: ``{"kind": "sine", "amplitude": 8.0, "frequency": 2.0}`` is ``8 sin(2 t)``.

    Raises:
        ConfigError: not a table, missing or unknown ``kind``, a missing or unknown key, a wrong type,
            or a value the signal's own validation rejects (named by its configuration key).
    """
    kind = cfg.get("kind") if isinstance(cfg, Mapping) else None
    if kind not in _SIGNALS:
        fix = "add a 'kind' key" if kind is None else "use a known kind"
        raise ConfigError(f"{section}.kind", kind, f"one of {', '.join(_SIGNALS)}", fix, source)
    cls, required, optional = _SIGNALS[kind]
    _table(cfg, ("kind", *required), (*optional, "window"), section, source)
    if kind == "sum":
        terms = cfg["terms"]
        if not isinstance(terms, list | tuple) or not terms:
            raise ConfigError(f"{section}.terms", terms, "a non-empty list of tables", None, source)
        sig: AbstractSignal = Sum(
            tuple(
                signal_from_config(c, f"{section}.terms[{i}]", source) for i, c in enumerate(terms)
            )
        )
    else:
        kw = _values(cfg, section, source)
        if kind == "sine":
            given = [k for k in _FREQ_KEYS if k in kw]
            if len(given) != 1:
                fix = "give 'frequency' (rad/s) or 'frequency_hz', once"
                raise ConfigError(f"{section}.frequency", given, "one frequency", fix, source)
            scale = 2 * math.pi if given[0] == "frequency_hz" else 1.0
            kw["frequency_rad_s"] = kw.pop(given[0]) * scale
        sig = _build(cls, section, source, {"frequency_rad_s": "frequency"}, **kw)
    if "window" in cfg:
        w = _value(cfg, "window", section, source)
        if not isinstance(w, list) or len(w) != 2:
            raise ConfigError(f"{section}.window", w, "[t_start, t_end] in s", None, source)
        names = {"t_start": "window", "t_end": "window"}
        sig = _build(Window, section, source, names, signal=sig, t_start=w[0], t_end=w[1])
    return sig


def wind_from_config(
    cfg: Mapping[str, Any], section: str = "wind", source: str | None = None
) -> Wind:
    """Build a :class:`Wind` from a table (SI units, NED world).

    Keys (all optional): ``mean_w = [n, e, d]`` (m/s); ``gust = {amplitude_w = [3], t0, duration}``;
    ``turbulence = {airspeed, sigma = [3], length_scale = [3]}`` (m/s, m/s, m).
    """
    _table(cfg, (), ("mean_w", "gust", "turbulence"), section, source)
    kw: dict[str, Any] = {}
    if "mean_w" in cfg:
        kw["mean_w"] = _value(cfg, "mean_w", section, source)
    if "gust" in cfg:
        g, sec = cfg["gust"], f"{section}.gust"
        _table(g, ("amplitude_w", "t0", "duration"), (), sec, source)
        kw["gust"] = _build(Gust, sec, source, {}, **_values(g, sec, source))
    if "turbulence" in cfg:
        c, sec = cfg["turbulence"], f"{section}.turbulence"
        _table(c, ("airspeed", "sigma", "length_scale"), (), sec, source)
        kw["turbulence"] = _build(DrydenTurbulence, sec, source, {}, **_values(c, sec, source))
    return cast("Wind", _build(Wind, section, source, {}, **kw))
