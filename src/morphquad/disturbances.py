"""Disturbance signals, channel and force/torque disturbances, wind (gust, Dryden turbulence), drag.

Scalar signals (:class:`AbstractSignal`) are equinox modules whose parameters are float array fields, so
they are pure, ``jit``-able, ``vmap``-able over ``t`` and over their parameters (a batch of amplitudes
can be a field of shape ``(B,)``: the value broadcasts to ``(B,)``; or build the signal inside
``jax.vmap``). They are combined into the vector disturbances the simulator consumes:

- :class:`ChannelDisturbance`: angular accelerations ``d`` (rad/s^2) added to the channel models
  ``x'' = f + b u + d`` for roll, pitch, yaw (NOTES.md §1; the paper's ``8 sin(2t)`` is ``Sine(8, 2)``).
- :class:`ForceTorque`: an external force (N) and torque (N m) in the body (FRD) or world (NED) frame.
- :class:`Wind`: mean wind, 1-cosine gust and Dryden turbulence (NED world, m/s), with
  :func:`wind_series` to precompute a sampled turbulent wind and :func:`drag_force` for its effect.

Contract for a new signal (subclass :class:`AbstractSignal`): ``__call__(t)`` takes a time in s (any
shape) and returns the value, shape ``broadcast(t.shape, parameter shapes)``, in the unit of the
quantity it stands for; pure jnp, no Python control flow on ``t`` or on the parameters; validate
concrete parameters in ``__check_init__`` with :class:`~morphquad.errors.ConfigError`.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from morphquad.errors import ConfigError, unknown_key_error

__all__ = [
    "DEFAULT_DRAG_COEFFS",
    "AbstractSignal",
    "ChannelDisturbance",
    "Constant",
    "DrydenTurbulence",
    "ForceTorque",
    "Gust",
    "Ramp",
    "Sine",
    "Square",
    "Step",
    "Sum",
    "Wind",
    "Window",
    "Zero",
    "channel_disturbance_from_config",
    "drag_force",
    "dryden_series",
    "force_torque_from_config",
    "relative_air_velocity_b",
    "sample_series",
    "signal_from_config",
    "wind_from_config",
    "wind_series",
]


def _as_float(x: ArrayLike) -> Array:
    """Convert to a floating-point jnp array (float64 when x64 is enabled)."""
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(float)
    return x


def _concrete(x: Any) -> np.ndarray | None:
    """``x`` as a numpy array, or ``None`` for a JAX tracer (nothing to check at trace time)."""
    if isinstance(x, jax.core.Tracer):
        return None
    return np.asarray(x)


def _check(field: str, x: Array, ok: Any, expected: str, fix: str | None = None) -> None:
    """Raise ConfigError unless ``ok(value)`` holds for every element of a concrete ``x``."""
    v = _concrete(x)
    if v is not None and not bool(np.all(ok(v))):
        raise ConfigError(field, v.tolist(), expected, fix)


def _finite(v: np.ndarray) -> np.ndarray:
    return np.isfinite(v)


def _check_vec3(field: str, x: Array) -> None:
    if x.shape[-1:] != (3,):
        raise ConfigError(field, x, "a 3-vector, shape (..., 3)", "give x, y, z components")
    _check(field, x, _finite, "finite values")


# --- scalar signals ---------------------------------------------------------------------------------


class AbstractSignal(eqx.Module):
    """A scalar signal of time. See the module docstring for the contract."""

    @abc.abstractmethod
    def __call__(self, t: ArrayLike) -> Array:
        """Value at time ``t`` (s); shape ``broadcast(t.shape, parameter shapes)``."""


class Zero(AbstractSignal):
    """The zero signal."""

    def __call__(self, t: ArrayLike) -> Array:
        return jnp.zeros_like(_as_float(t))


class Constant(AbstractSignal):
    """A constant ``value`` (unit of the quantity)."""

    value: Array = eqx.field(converter=_as_float)

    def __check_init__(self) -> None:
        _check("Constant.value", self.value, _finite, "a finite value")

    def __call__(self, t: ArrayLike) -> Array:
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
        for name in ("amplitude", "frequency_rad_s", "phase", "offset"):
            _check(f"Sine.{name}", getattr(self, name), _finite, "a finite number")

    def __call__(self, t: ArrayLike) -> Array:
        return (
            self.amplitude * jnp.sin(self.frequency_rad_s * _as_float(t) + self.phase) + self.offset
        )


class Square(AbstractSignal):
    """Square wave between ``high = offset + amplitude`` and ``low = offset - amplitude``.

    Levels: by default the wave switches between ``+amplitude`` and ``-amplitude`` (zero mean at 50 %
    duty). For a 0/A pulse train use :meth:`from_levels` (``high=A, low=0``). The wave is high on
    ``[t0 + k period, t0 + (k + duty) period)`` and low for the rest of each period, for every integer
    ``k`` (it is periodic also before ``t0``; wrap it in :class:`Window` to start it at a time).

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
        _check("Square.amplitude", self.amplitude, _finite, "a finite number")
        _check("Square.offset", self.offset, _finite, "a finite number")
        _check("Square.t0", self.t0, _finite, "a finite time in s")
        _check(
            "Square.period",
            self.period,
            lambda v: np.isfinite(v) & (v > 0),
            "a period > 0 in s",
            "e.g. 4.0",
        )
        _check("Square.duty", self.duty, lambda v: (v >= 0) & (v <= 1), "a duty cycle in [0, 1]")

    @classmethod
    def from_levels(
        cls,
        high: ArrayLike,
        low: ArrayLike,
        period: ArrayLike,
        duty: ArrayLike = 0.5,
        t0: ArrayLike = 0.0,
    ) -> Square:
        """Square wave between explicit ``high`` and ``low`` levels (unit of the quantity)."""
        high, low = _as_float(high), _as_float(low)
        return cls((high - low) / 2, period, duty, t0, (high + low) / 2)

    @property
    def high(self) -> Array:
        """The high level, unit of the quantity."""
        return self.offset + self.amplitude

    @property
    def low(self) -> Array:
        """The low level, unit of the quantity."""
        return self.offset - self.amplitude

    def __call__(self, t: ArrayLike) -> Array:
        phase = jnp.mod(_as_float(t) - self.t0, self.period) / self.period
        return jnp.where(phase < self.duty, self.high, self.low)


class Step(AbstractSignal):
    """``amplitude`` for ``t >= t0``, 0 before (unit of the quantity; ``t0`` in s)."""

    amplitude: Array = eqx.field(converter=_as_float)
    t0: Array = eqx.field(converter=_as_float, default=0.0)

    def __check_init__(self) -> None:
        _check("Step.amplitude", self.amplitude, _finite, "a finite number")
        _check("Step.t0", self.t0, _finite, "a finite time in s")

    def __call__(self, t: ArrayLike) -> Array:
        return jnp.where(_as_float(t) >= self.t0, self.amplitude, 0.0)


class Ramp(AbstractSignal):
    """``slope (t - t0)`` for ``t >= t0``, 0 before (slope in unit/s; ``t0`` in s)."""

    slope: Array = eqx.field(converter=_as_float)
    t0: Array = eqx.field(converter=_as_float, default=0.0)

    def __check_init__(self) -> None:
        _check("Ramp.slope", self.slope, _finite, "a finite number")
        _check("Ramp.t0", self.t0, _finite, "a finite time in s")

    def __call__(self, t: ArrayLike) -> Array:
        return self.slope * jnp.maximum(_as_float(t) - self.t0, 0.0)


class Window(AbstractSignal):
    """``signal(t)`` for ``t_start <= t < t_end``, 0 outside (``t_end`` may be ``inf``).

    Attributes:
        signal: the windowed signal.
        t_start: s.
        t_end: s, > ``t_start``.
    """

    signal: AbstractSignal
    t_start: Array = eqx.field(converter=_as_float)
    t_end: Array = eqx.field(converter=_as_float, default=math.inf)

    def __check_init__(self) -> None:
        if not isinstance(self.signal, AbstractSignal):
            raise ConfigError("Window.signal", self.signal, "an AbstractSignal")
        _check("Window.t_start", self.t_start, _finite, "a finite time in s")
        a, b = _concrete(self.t_start), _concrete(self.t_end)
        if a is not None and b is not None and not np.all(b > a):
            raise ConfigError(
                "Window.t_end", b.tolist(), f"a time > t_start = {a.tolist()} s", "swap or widen"
            )

    def __call__(self, t: ArrayLike) -> Array:
        t = _as_float(t)
        inside = (t >= self.t_start) & (t < self.t_end)
        return jnp.where(inside, self.signal(t), 0.0)


class Sum(AbstractSignal):
    """The sum of a tuple of signals."""

    signals: tuple[AbstractSignal, ...] = eqx.field(converter=tuple)

    def __check_init__(self) -> None:
        if len(self.signals) == 0:
            raise ConfigError("Sum.signals", self.signals, "at least one signal", "use Zero()")
        for i, s in enumerate(self.signals):
            if not isinstance(s, AbstractSignal):
                raise ConfigError(f"Sum.signals[{i}]", s, "an AbstractSignal")

    def __call__(self, t: ArrayLike) -> Array:
        total = self.signals[0](t)
        for s in self.signals[1:]:
            total = total + s(t)
        return total


# --- vector disturbances ----------------------------------------------------------------------------


def _check_signals(field: str, signals: tuple[Any, ...]) -> None:
    if len(signals) != 3:
        raise ConfigError(field, signals, "a tuple of 3 signals (x, y, z)")
    for i, s in enumerate(signals):
        if not isinstance(s, AbstractSignal):
            raise ConfigError(f"{field}[{i}]", s, "an AbstractSignal", "use Zero() for none")


class ChannelDisturbance(eqx.Module):
    """External angular accelerations on the roll, pitch, yaw channels, rad/s^2.

    Added to the channel models ``x'' = f + b u + d`` (NOTES.md §1).

    Attributes:
        roll, pitch, yaw: signals in rad/s^2 (default :class:`Zero`).
    """

    roll: AbstractSignal = Zero()
    pitch: AbstractSignal = Zero()
    yaw: AbstractSignal = Zero()

    def __check_init__(self) -> None:
        _check_signals("ChannelDisturbance", (self.roll, self.pitch, self.yaw))

    def __call__(self, t: ArrayLike) -> Array:
        """``d(t)``, rad/s^2, shape ``(..., 3)`` (roll, pitch, yaw)."""
        return jnp.stack(jnp.broadcast_arrays(self.roll(t), self.pitch(t), self.yaw(t)), axis=-1)


class ForceTorque(eqx.Module):
    """External force (N) and torque (N m) at the centre of gravity.

    Attributes:
        force: 3 signals (x, y, z), N.
        torque: 3 signals (x, y, z), N m.
        frame: ``"body"`` (FRD) or ``"world"`` (NED) for both vectors.
    """

    force: tuple[AbstractSignal, ...] = eqx.field(converter=tuple, default=(Zero(),) * 3)
    torque: tuple[AbstractSignal, ...] = eqx.field(converter=tuple, default=(Zero(),) * 3)
    frame: Literal["body", "world"] = eqx.field(static=True, default="body")

    def __check_init__(self) -> None:
        _check_signals("ForceTorque.force", self.force)
        _check_signals("ForceTorque.torque", self.torque)
        if self.frame not in ("body", "world"):
            raise ConfigError("ForceTorque.frame", self.frame, "'body' or 'world'")

    def __call__(self, t: ArrayLike) -> tuple[Array, Array]:
        """``(force, torque)``, N and N m, each shape ``(..., 3)`` in :attr:`frame`."""

        def vec(sigs: tuple[AbstractSignal, ...]) -> Array:
            return jnp.stack(jnp.broadcast_arrays(*(s(t) for s in sigs)), axis=-1)

        return vec(self.force), vec(self.torque)


# --- wind -------------------------------------------------------------------------------------------


class Gust(eqx.Module):
    """1-cosine gust: ``v = A/2 (1 - cos(2 pi (t - t0) / T))`` on ``[t0, t0 + T)``, 0 outside.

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
        _check_vec3("Gust.amplitude_w", self.amplitude_w)
        _check("Gust.t0", self.t0, _finite, "a finite time in s")
        _check("Gust.duration", self.duration, lambda v: np.isfinite(v) & (v > 0), "a time > 0 s")

    def __call__(self, t: ArrayLike) -> Array:
        """Gust velocity, NED world, m/s, shape ``(..., 3)``."""
        s = (_as_float(t) - self.t0) / self.duration
        shape = jnp.where((s >= 0) & (s < 1), 0.5 * (1.0 - jnp.cos(2.0 * jnp.pi * s)), 0.0)
        return shape[..., None] * self.amplitude_w


_FT = 0.3048  # m per ft


class DrydenTurbulence(eqx.Module):
    """Dryden turbulence (MIL-F-8785C) with frozen-field airspeed ``V``.

    Shaping filters (time constants ``T_i = L_i / V``), ``u`` along the horizontal mean wind, ``v``
    horizontal to its right, ``w`` down:

    - ``H_u(s) ~ 1 / (1 + T_u s)``, autocorrelation ``sigma_u^2 exp(-tau / T_u)``;
    - ``H_v(s) ~ (1 + sqrt(3) T_v s) / (1 + T_v s)^2``, autocorrelation
      ``sigma_v^2 (1 - tau / (2 T_v)) exp(-tau / T_v)``; same for ``w``.

    The gains are set so that the stationary standard deviations are exactly ``sigma``.

    Attributes:
        sigma: intensities (sigma_u, sigma_v, sigma_w), m/s, >= 0, shape ``(3,)``.
        length_scale: (L_u, L_v, L_w), m, > 0, shape ``(3,)``.
        airspeed: V, m/s, > 0 (for a hovering vehicle, the mean wind speed).
    """

    sigma: Array = eqx.field(converter=_as_float)
    length_scale: Array = eqx.field(converter=_as_float)
    airspeed: Array = eqx.field(converter=_as_float)

    def __check_init__(self) -> None:
        _check_vec3("DrydenTurbulence.sigma", self.sigma)
        _check_vec3("DrydenTurbulence.length_scale", self.length_scale)
        _check("DrydenTurbulence.sigma", self.sigma, lambda v: v >= 0, "intensities >= 0 m/s")
        _check(
            "DrydenTurbulence.length_scale",
            self.length_scale,
            lambda v: v > 0,
            "length scales > 0 m",
        )
        _check(
            "DrydenTurbulence.airspeed",
            self.airspeed,
            lambda v: np.isfinite(v) & (v > 0),
            "an airspeed > 0 m/s",
            "for hover use the mean wind speed (the frozen-field model needs V > 0)",
        )

    @classmethod
    def low_altitude(
        cls, altitude: float, wind_speed_20ft: float, airspeed: float
    ) -> DrydenTurbulence:
        """MIL-F-8785C low-altitude (below 1000 ft) intensities and length scales.

        In feet: ``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2``, ``sigma_w = 0.1 W20``,
        ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``.

        Args:
            altitude: height above ground h, m, in (0, 304.8].
            wind_speed_20ft: mean wind speed at 20 ft (6.1 m), W20, m/s, >= 0.
            airspeed: V, m/s, > 0.
        """
        if not (0 < altitude <= 1000 * _FT):
            raise ConfigError(
                "DrydenTurbulence.altitude", altitude, "a height in (0, 304.8] m (low altitude)"
            )
        if not wind_speed_20ft >= 0:
            raise ConfigError("DrydenTurbulence.wind_speed_20ft", wind_speed_20ft, "a speed >= 0")
        h = altitude / _FT
        d = 0.177 + 0.000823 * h
        L_uv = h / d**1.2 * _FT
        sigma_w = 0.1 * wind_speed_20ft
        sigma_uv = sigma_w / d**0.4
        return cls(
            jnp.array([sigma_uv, sigma_uv, sigma_w]), jnp.array([L_uv, L_uv, altitude]), airspeed
        )


class Wind(eqx.Module):
    """Wind velocity in the NED world frame, m/s: mean + optional gust + optional turbulence.

    ``__call__`` gives the deterministic part (mean + gust); the turbulent part is random and is
    precomputed with :func:`wind_series`.

    Attributes:
        mean_w: mean wind, NED world, m/s, shape ``(3,)`` (the velocity of the air, not its origin).
        gust: optional :class:`Gust`.
        turbulence: optional :class:`DrydenTurbulence`.
    """

    mean_w: Array = eqx.field(converter=_as_float, default=(0.0, 0.0, 0.0))
    gust: Gust | None = None
    turbulence: DrydenTurbulence | None = None

    def __check_init__(self) -> None:
        _check_vec3("Wind.mean_w", self.mean_w)
        if self.gust is not None and not isinstance(self.gust, Gust):
            raise ConfigError("Wind.gust", self.gust, "a Gust or None")
        if self.turbulence is not None and not isinstance(self.turbulence, DrydenTurbulence):
            raise ConfigError("Wind.turbulence", self.turbulence, "a DrydenTurbulence or None")

    def __call__(self, t: ArrayLike) -> Array:
        """Mean + gust wind velocity, NED world, m/s, shape ``(..., 3)``."""
        t = _as_float(t)
        v = jnp.broadcast_to(self.mean_w, (*t.shape, 3))
        return v if self.gust is None else v + self.gust(t)


_GL_X, _GL_W = np.polynomial.legendre.leggauss(10)


def _second_order_discretisation(T: Array, dt: Array) -> tuple[Array, Array, Array, Array]:
    """Exact discretisation of the unit-variance Dryden v/w filter ``(1 + sqrt3 T s)/(1 + T s)^2``.

    State space (controllable form): ``x1' = x2``, ``x2' = -x1/T^2 - 2 x2/T + n``,
    ``y = x1/T^2 + sqrt(3) x2/T``, with white noise of intensity ``q = T`` so that ``var y = 1``
    (stationary covariance ``P = diag(q T^3/4, q T/4)``).

    Returns:
        ``(Ad, L, P_sqrt, C)``: transition matrix (2, 2), Cholesky factor of the discrete noise
        covariance (2, 2), square root of the diagonal stationary covariance (2,), output row (2,).
    """
    r = dt / T
    e = jnp.exp(-r)
    Ad = e * jnp.array([[1.0 + r, dt], [-r / T, 1.0 - r]])
    q = T
    P = jnp.array([q * T**3 / 4, q * T / 4])
    # Qd = q int_0^dt g g^T ds with g(s) = exp(A s) B = exp(-s/T) (s, 1 - s/T). Gauss-Legendre (10
    # nodes) is exact to rounding for dt/T <= 0.5; above it, P - Ad P Ad^T has no cancellation.
    s = 0.5 * dt * (jnp.asarray(_GL_X) + 1.0)
    w = 0.5 * dt * jnp.asarray(_GL_W)
    g = jnp.exp(-s / T) * jnp.stack([s, 1.0 - s / T])
    Q_gauss = q * (g * w) @ g.T
    Q_lyap = jnp.diag(P) - Ad @ jnp.diag(P) @ Ad.T
    Qd = jnp.where(r > 0.5, Q_lyap, Q_gauss)
    # Cholesky by hand: Q22 - Q12^2/Q11 = det/Q11 is about Q22/4, no cancellation.
    l11 = jnp.sqrt(Qd[0, 0])
    l21 = Qd[1, 0] / l11
    l22 = jnp.sqrt(jnp.maximum(Qd[1, 1] - l21**2, 0.0))
    L = jnp.array([[l11, 0.0], [l21, l22]])
    C = jnp.array([1.0 / T**2, jnp.sqrt(3.0) / T])
    return Ad, L, jnp.sqrt(P), C


def dryden_series(
    turbulence: DrydenTurbulence, key: Array, dt: float | Array, n_steps: int
) -> Array:
    """Sampled Dryden turbulence in its own axes (u, v, w), m/s, shape ``(n_steps, 3)``.

    Exact discretisation: the filter states are propagated with their exact transition matrices and
    driven by Gaussian increments with the exact discrete covariance, and the initial state is drawn
    from the stationary distribution. The samples ``y_k = y(k dt)`` therefore have exactly the
    continuous Dryden autocorrelation at the sample times (no small-``dt`` approximation).

    Args:
        turbulence: intensities, length scales, airspeed.
        key: ``jax.random`` key.
        dt: sample time, s, > 0.
        n_steps: number of samples (static int).
    """
    if not isinstance(n_steps, int | np.integer) or n_steps < 1:
        raise ConfigError("n_steps", n_steps, "an int >= 1 (number of samples)")
    _check("dt", _as_float(dt), lambda v: np.isfinite(v) & (v > 0), "a sample time > 0 s")
    dt = _as_float(dt)
    T = turbulence.length_scale / turbulence.airspeed
    a_u = jnp.exp(-dt / T[0])
    b_u = jnp.sqrt(-jnp.expm1(-2.0 * dt / T[0]))
    Av, Lv, Pv, Cv = _second_order_discretisation(T[1], dt)
    Aw, Lw, Pw, Cw = _second_order_discretisation(T[2], dt)

    k0, k1 = jax.random.split(key)
    n0 = jax.random.normal(k0, (5,), dtype=dt.dtype)
    noise = jax.random.normal(k1, (n_steps, 5), dtype=dt.dtype)
    carry0 = (n0[0], Pv * n0[1:3], Pw * n0[3:5])

    def step(
        carry: tuple[Array, Array, Array], n: Array
    ) -> tuple[tuple[Array, Array, Array], Array]:
        u, xv, xw = carry
        y = jnp.stack([u, Cv @ xv, Cw @ xw])
        new = (a_u * u + b_u * n[0], Av @ xv + Lv @ n[1:3], Aw @ xw + Lw @ n[3:5])
        return new, y

    _, ys = jax.lax.scan(step, carry0, noise)
    return ys * turbulence.sigma


def wind_series(wind: Wind, key: Array, dt: float | Array, n_steps: int) -> Array:
    """Total wind at ``t_k = k dt``, NED world, m/s, shape ``(n_steps, 3)``.

    Mean + gust + turbulence; the turbulence axes are rotated so that ``u`` lies along the horizontal
    mean wind (north when there is none) and ``w`` is down. Look samples up with :func:`sample_series`.

    Args:
        wind: the wind model.
        key: ``jax.random`` key (unused without turbulence).
        dt: sample time, s.
        n_steps: number of samples (static int).
    """
    t = jnp.arange(n_steps) * _as_float(dt)
    v = wind(t)
    if wind.turbulence is None:
        return v
    uvw = dryden_series(wind.turbulence, key, dt, n_steps)
    psi = jnp.arctan2(wind.mean_w[1], wind.mean_w[0])
    c, s = jnp.cos(psi), jnp.sin(psi)
    R = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return v + uvw @ R.T


def sample_series(series: Array, dt: float | Array, t: ArrayLike) -> Array:
    """Zero-order-hold lookup of a series sampled at ``k dt``: ``series[floor(t / dt)]`` (clipped).

    Args:
        series: shape ``(n_steps, ...)``.
        dt: sample time, s.
        t: time, s, scalar.
    """
    k = jnp.floor(_as_float(t) / dt).astype(int)
    return series[jnp.clip(k, 0, series.shape[0] - 1)]


DEFAULT_DRAG_COEFFS: tuple[float, float, float] = (0.2, 0.2, 0.05)
"""Rotor-drag coefficients (k_x, k_y, k_z), N s/m, for the 0.54 kg reference vehicle: an assumed
order of magnitude (about 0.4 1/s per unit mass in-plane, as measured for small quadrotors by Faessler
et al., RA-L 2018; much less along the thrust axis)."""


def drag_force(
    rel_air_velocity_b: ArrayLike, drag_coeffs: ArrayLike = DEFAULT_DRAG_COEFFS
) -> Array:
    """Linear rotor-drag force ``F_b = -diag(k_x, k_y, k_z) v_rel_b``.

    Args:
        rel_air_velocity_b: vehicle velocity minus wind velocity, body FRD, m/s, shape ``(..., 3)``
            (see :func:`relative_air_velocity_b`).
        drag_coeffs: (k_x, k_y, k_z), N s/m, >= 0, shape ``(3,)`` or ``(..., 3)``.

    Returns:
        Drag force, body FRD, N, shape ``(..., 3)``; opposes the relative velocity on every axis.
    """
    k = _as_float(drag_coeffs)
    _check("drag_coeffs", k, lambda v: np.isfinite(v) & (v >= 0), "coefficients >= 0 N s/m")
    return -k * _as_float(rel_air_velocity_b)


def relative_air_velocity_b(vel_w: ArrayLike, wind_w: ArrayLike, R_wb: ArrayLike) -> Array:
    """Vehicle velocity relative to the air in the body frame, ``R_wb^T (vel_w - wind_w)``, m/s.

    Args:
        vel_w: vehicle velocity, NED world, m/s, shape ``(..., 3)``.
        wind_w: wind velocity, NED world, m/s, shape ``(..., 3)``.
        R_wb: rotation body FRD to world NED (``v_w = R_wb v_b``), shape ``(..., 3, 3)``.
    """
    dv = _as_float(vel_w) - _as_float(wind_w)
    return jnp.einsum("...ji,...j->...i", _as_float(R_wb), dv)


# --- configuration ----------------------------------------------------------------------------------


def _num(cfg: Mapping[str, Any], key: str, section: str, source: str | None) -> float:
    v = cfg[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or math.isnan(v):
        raise ConfigError(f"{section}.{key}", v, "a number", None, source)
    return float(v)


def _vec(cfg: Mapping[str, Any], key: str, section: str, source: str | None, n: int = 3) -> list:
    v = cfg[key]
    ok = isinstance(v, list | tuple) and len(v) == n
    ok = ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
    if not ok or not all(math.isfinite(x) for x in v):
        raise ConfigError(f"{section}.{key}", v, f"a list of {n} finite numbers", None, source)
    return [float(x) for x in v]


def _keys(
    cfg: Any,
    required: Sequence[str],
    optional: Sequence[str],
    section: str,
    source: str | None,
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
            raise ConfigError(
                f"{section}.{key}", None, "a value (required)", f"add {key!r}", source
            )


_SIGNAL_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "sine": (("amplitude",), ("frequency", "frequency_rad_s", "frequency_hz", "phase", "offset")),
    "square": (("amplitude", "period"), ("duty", "t0", "offset")),
    "step": (("amplitude",), ("t0",)),
    "ramp": (("slope",), ("t0",)),
    "constant": (("value",), ()),
    "zero": ((), ()),
    "sum": (("terms",), ()),
}
_FREQ_KEYS = ("frequency", "frequency_rad_s", "frequency_hz")
_CLASS_NAMES = ("Sine", "Square", "Step", "Ramp", "Constant")


def signal_from_config(
    cfg: Mapping[str, Any], section: str = "disturbance", source: str | None = None
) -> AbstractSignal:
    """Build a signal from a configuration table (scenario TOML).

    Kinds and keys (SI units; frequencies in rad/s unless ``_hz``; phase in rad):

    - ``sine``: ``amplitude``, exactly one of ``frequency`` (rad/s), ``frequency_rad_s``,
      ``frequency_hz``; optional ``phase``, ``offset``.
    - ``square``: ``amplitude``, ``period``; optional ``duty`` (0.5), ``t0`` (0), ``offset`` (0).
      Levels ``offset +- amplitude``.
    - ``step``: ``amplitude``, optional ``t0``; ``ramp``: ``slope``, optional ``t0``;
      ``constant``: ``value``; ``zero``: nothing; ``sum``: ``terms`` (a list of signal tables).
    - every kind: optional ``window = [t_start, t_end]`` (s; ``t_end`` may be ``inf``).

    Example: ``{"kind": "sine", "amplitude": 8.0, "frequency": 2.0}`` is ``8 sin(2 t)``.

    Raises:
        ConfigError: not a table, missing or unknown ``kind``, a missing or unknown key, a wrong type,
            or a value rejected by the signal's own validation.
    """
    if not isinstance(cfg, Mapping):
        raise ConfigError(section, cfg, "a table (dict) with a 'kind' key", None, source)
    kind = cfg.get("kind")
    if kind not in _SIGNAL_KEYS:
        raise ConfigError(
            f"{section}.kind",
            kind,
            f"one of {', '.join(_SIGNAL_KEYS)}",
            "add a 'kind' key" if kind is None else "use a known kind",
            source,
        )
    required, optional = _SIGNAL_KEYS[kind]
    _keys(cfg, ("kind", *required), (*optional, "window"), section, source)

    def num(key: str, default: float | None = None) -> float:
        return _num(cfg, key, section, source) if key in cfg or default is None else default

    def build() -> AbstractSignal:
        if kind == "sine":
            given = [k for k in _FREQ_KEYS if k in cfg]
            if len(given) != 1:
                raise ConfigError(
                    f"{section}.frequency",
                    given or None,
                    f"exactly one of {', '.join(_FREQ_KEYS)}",
                    "give the frequency once (frequency is in rad/s)",
                    source,
                )
            w = num(given[0]) * (2 * math.pi if given[0] == "frequency_hz" else 1.0)
            return Sine(num("amplitude"), w, num("phase", 0.0), num("offset", 0.0))
        if kind == "square":
            return Square(
                num("amplitude"), num("period"), num("duty", 0.5), num("t0", 0.0),
                num("offset", 0.0),
            )  # fmt: skip
        if kind == "step":
            return Step(num("amplitude"), num("t0", 0.0))
        if kind == "ramp":
            return Ramp(num("slope"), num("t0", 0.0))
        if kind == "constant":
            return Constant(num("value"))
        if kind == "zero":
            return Zero()
        terms = cfg["terms"]
        if not isinstance(terms, list | tuple) or len(terms) == 0:
            raise ConfigError(f"{section}.terms", terms, "a non-empty list of signal tables")
        return Sum(
            tuple(
                signal_from_config(c, f"{section}.terms[{i}]", source) for i, c in enumerate(terms)
            )
        )

    try:
        sig = build()
    except ConfigError as err:
        if err.field.split(".")[0] in _CLASS_NAMES:
            # A class validator (e.g. "Square.period"): name the config key instead.
            key = err.field.split(".")[-1]
            key = {"frequency_rad_s": "frequency"}.get(key, key)
            raise ConfigError(f"{section}.{key}", err.value, err.expected, err.fix, source) from err
        raise
    if "window" in cfg:
        w = cfg["window"]
        ok = isinstance(w, list | tuple) and len(w) == 2
        ok = ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in w)
        if not ok or not w[1] > w[0] or not math.isfinite(w[0]):
            raise ConfigError(
                f"{section}.window", w, "[t_start, t_end] in s with t_end > t_start", None, source
            )
        sig = Window(sig, float(w[0]), float(w[1]))
    return sig


def channel_disturbance_from_config(
    cfg: Mapping[str, Any], section: str = "disturbance", source: str | None = None
) -> ChannelDisturbance:
    """Build a :class:`ChannelDisturbance` from a table with optional ``roll``, ``pitch``, ``yaw``
    signal tables (rad/s^2); a missing channel is :class:`Zero`."""
    _keys(cfg, (), ("roll", "pitch", "yaw"), section, source)
    return ChannelDisturbance(
        **{k: signal_from_config(v, f"{section}.{k}", source) for k, v in cfg.items()}
    )


def force_torque_from_config(
    cfg: Mapping[str, Any], section: str = "force_torque", source: str | None = None
) -> ForceTorque:
    """Build a :class:`ForceTorque` from a table with optional ``frame`` (``"body"``/``"world"``),
    ``force`` and ``torque`` (each a list of 3 signal tables, N and N m)."""
    _keys(cfg, (), ("frame", "force", "torque"), section, source)
    frame = cfg.get("frame", "body")
    if frame not in ("body", "world"):
        raise ConfigError(f"{section}.frame", frame, "'body' or 'world'", None, source)
    parts: dict[str, tuple[AbstractSignal, ...]] = {}
    for name in ("force", "torque"):
        if name in cfg:
            lst = cfg[name]
            if not isinstance(lst, list | tuple) or len(lst) != 3:
                raise ConfigError(
                    f"{section}.{name}", lst, "a list of 3 signal tables", None, source
                )
            parts[name] = tuple(
                signal_from_config(c, f"{section}.{name}[{i}]", source) for i, c in enumerate(lst)
            )
    return ForceTorque(frame=frame, **parts)


def wind_from_config(
    cfg: Mapping[str, Any], section: str = "wind", source: str | None = None
) -> Wind:
    """Build a :class:`Wind` from a table (SI units, NED world).

    Keys (all optional): ``mean_w = [n, e, d]`` (m/s); ``gust = {amplitude_w = [3], t0, duration}``;
    ``turbulence`` with ``airspeed`` (m/s) and either ``sigma = [3]`` (m/s) and
    ``length_scale = [3]`` (m), or ``altitude`` (m) and ``wind_speed_20ft`` (m/s) for the
    MIL-F-8785C low-altitude values (:meth:`DrydenTurbulence.low_altitude`).
    """
    _keys(cfg, (), ("mean_w", "gust", "turbulence"), section, source)
    mean = _vec(cfg, "mean_w", section, source) if "mean_w" in cfg else [0.0, 0.0, 0.0]
    gust = None
    if "gust" in cfg:
        g, sec = cfg["gust"], f"{section}.gust"
        _keys(g, ("amplitude_w", "t0", "duration"), (), sec, source)
        dur = _num(g, "duration", sec, source)
        if not dur > 0:
            raise ConfigError(f"{sec}.duration", dur, "a duration > 0 s", None, source)
        gust = Gust(_vec(g, "amplitude_w", sec, source), _num(g, "t0", sec, source), dur)
    turb = None
    if "turbulence" in cfg:
        c, sec = cfg["turbulence"], f"{section}.turbulence"
        low_alt = isinstance(c, Mapping) and ("altitude" in c or "wind_speed_20ft" in c)
        req = (
            ("airspeed", "altitude", "wind_speed_20ft")
            if low_alt
            else ("airspeed", "sigma", "length_scale")
        )
        _keys(c, req, (), sec, source)
        V = _num(c, "airspeed", sec, source)
        if not V > 0:
            raise ConfigError(f"{sec}.airspeed", V, "an airspeed > 0 m/s", None, source)
        if low_alt:
            h, w20 = _num(c, "altitude", sec, source), _num(c, "wind_speed_20ft", sec, source)
            if not 0 < h <= 1000 * _FT:
                raise ConfigError(f"{sec}.altitude", h, "a height in (0, 304.8] m", None, source)
            if not w20 >= 0:
                raise ConfigError(f"{sec}.wind_speed_20ft", w20, "a speed >= 0 m/s", None, source)
            turb = DrydenTurbulence.low_altitude(h, w20, V)
        else:
            sig, L = _vec(c, "sigma", sec, source), _vec(c, "length_scale", sec, source)
            if min(sig) < 0:
                raise ConfigError(f"{sec}.sigma", sig, "intensities >= 0 m/s", None, source)
            if min(L) <= 0:
                raise ConfigError(f"{sec}.length_scale", L, "length scales > 0 m", None, source)
            turb = DrydenTurbulence(sig, L, V)
    return Wind(mean, gust, turb)
