"""Metrics of sampled signals: errors, step-response figures, estimation lag, effort, saturation.

Conventions shared by every function:

- Signals have time on the last axis, shape ``(..., T)``; leading axes (channels, batch) are kept, so
  a result has shape ``(...)``. Times ``t`` have shape ``(T,)``, increasing, uniform or not.
- Integrals use the trapezoid rule over the samples; "RMS" is the time-weighted root mean square
  ``sqrt(int e^2 dt / duration)`` (equal to the sample RMS for uniform sampling up to the half weights
  of the end samples), so results do not depend on the sample spacing.
- ``t_from`` (s) restricts a metric to the samples with ``t >= t_from`` (for integrals, to the sample
  intervals that start at or after ``t_from``); ``None`` means all samples.
- Results carry the unit of the signal (e.g. rad for an attitude error), s for times; NaN where the
  metric is undefined (no sample after ``t_from``, a response that never settles).
- Inputs may be numpy or jnp arrays; every function is pure jnp and compiled with ``jax.jit``
  (``band``, ``t_from``, ``max_lag`` may be traced; ``num_lags`` is static).
"""

from __future__ import annotations

import functools
from typing import cast

import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

__all__ = [
    "control_effort",
    "estimation_error",
    "estimation_lag",
    "iae",
    "oscillation_amplitude",
    "overshoot",
    "peak_error",
    "rmse",
    "settling_time",
    "time_in_saturation",
]


def _f(x: ArrayLike) -> Array:
    x = jnp.asarray(x)
    return x if jnp.issubdtype(x.dtype, jnp.floating) else x.astype(float)


def _segment_weights(t: Array, t_from: ArrayLike | None) -> Array:
    """Trapezoid interval lengths ``t[k+1] - t[k]``, zero for intervals starting before ``t_from``."""
    dt = jnp.diff(t)
    return dt if t_from is None else jnp.where(t[:-1] >= t_from, dt, 0.0)


def _integral(t: Array, f: Array, t_from: ArrayLike | None) -> tuple[Array, Array]:
    """Trapezoid integral of ``f`` (``(..., T)``) over time and the duration it covers."""
    w = _segment_weights(t, t_from)
    return jnp.sum(w * 0.5 * (f[..., 1:] + f[..., :-1]), axis=-1), jnp.sum(w)


def _mask(t: Array, t_from: ArrayLike | None) -> Array:
    return jnp.ones(t.shape, bool) if t_from is None else t >= t_from


@jax.jit
def rmse(t: ArrayLike, err: ArrayLike, t_from: ArrayLike | None = None) -> Array:
    """Time-weighted root mean square ``sqrt(int err^2 dt / duration)`` over ``t >= t_from``.

    Args:
        t: sample times, s, shape ``(T,)``.
        err: error signal, shape ``(..., T)``, any unit.
        t_from: start of the evaluation window, s (``None``: all samples).

    Returns:
        RMS error, unit of ``err``, shape ``(...)``; NaN with fewer than two samples in the window.
    """
    t, err = _f(t), _f(err)
    integral, duration = _integral(t, err**2, t_from)
    return jnp.sqrt(integral / jnp.where(duration > 0, duration, jnp.nan))


@jax.jit
def iae(t: ArrayLike, err: ArrayLike, t_from: ArrayLike | None = None) -> Array:
    """Integral of the absolute error ``int |err| dt`` (trapezoid) over ``t >= t_from``.

    Args:
        t: sample times, s, shape ``(T,)``.
        err: error, shape ``(..., T)``.
        t_from: start of the window, s.

    Returns:
        IAE, unit of ``err`` times s, shape ``(...)``.
    """
    t, err = _f(t), _f(err)
    return _integral(t, jnp.abs(err), t_from)[0]


@jax.jit
def peak_error(t: ArrayLike, err: ArrayLike, t_from: ArrayLike | None = None) -> Array:
    """Largest ``|err|`` over the samples with ``t >= t_from``.

    Returns:
        Peak absolute error, unit of ``err``, shape ``(...)``; NaN if no sample is in the window.
    """
    t, err = _f(t), _f(err)
    m = _mask(t, t_from)
    peak = jnp.max(jnp.where(m, jnp.abs(err), -jnp.inf), axis=-1)
    return jnp.where(jnp.any(m), peak, jnp.nan)


@jax.jit
def settling_time(
    t: ArrayLike,
    y: ArrayLike,
    final: ArrayLike | None = None,
    band: ArrayLike = 0.02,
    ref_change: ArrayLike | None = None,
    abs_band: ArrayLike | None = None,
) -> Array:
    """Time after which ``|y - final|`` stays within the band for good.

    The band half-width is ``abs_band`` if given, else ``band * |ref_change|`` if given, else
    ``band * |final - y[..., 0]|`` (2 % of the step size by default). The entry into the band is
    linearly interpolated between the last sample outside and the first sample inside, so the result
    is accurate to much better than the sample spacing for smooth responses.

    Args:
        t: sample times, s, shape ``(T,)``.
        y: response, shape ``(..., T)``.
        final: final value, shape ``(...)`` (default: the last sample ``y[..., -1]``).
        band: relative band (fraction of the step size).
        ref_change: step size to which ``band`` refers, shape ``(...)`` (default
            ``final - y[..., 0]``; give it when the response does not start at the initial value).
        abs_band: absolute band half-width, unit of ``y``, overrides ``band``.

    Returns:
        Settling instant, s, on the same clock as ``t`` (subtract the step time if the step is not at
        ``t[0]``), shape ``(...)``; ``t[0]`` if ``y`` is never outside the band; NaN if the last
        sample is outside it (never settles within the record).
    """
    t, y = _f(t), _f(y)
    final = y[..., -1] if final is None else jnp.broadcast_to(_f(final), y.shape[:-1])
    if abs_band is not None:
        tol = jnp.abs(_f(abs_band))
    else:
        step = final - y[..., 0] if ref_change is None else _f(ref_change)
        tol = _f(band) * jnp.abs(step)
    tol = jnp.broadcast_to(tol, y.shape[:-1])[..., None]
    excess = jnp.abs(y - final[..., None]) - tol  # > 0 outside the band
    n = t.shape[0]
    idx = jnp.arange(n)
    last_out = jnp.max(jnp.where(excess > 0, idx, -1), axis=-1)
    k = jnp.clip(last_out, 0, n - 2)
    e0 = jnp.take_along_axis(excess, k[..., None], axis=-1)[..., 0]
    e1 = jnp.take_along_axis(excess, k[..., None] + 1, axis=-1)[..., 0]
    frac = jnp.clip(e0 / jnp.where(e0 - e1 > 0, e0 - e1, 1.0), 0.0, 1.0)
    ts = t[k] + frac * (t[k + 1] - t[k])
    ts = jnp.where(last_out < 0, t[0], ts)
    return jnp.where(last_out == n - 1, jnp.nan, ts)


@jax.jit
def overshoot(t: ArrayLike, y: ArrayLike, initial: ArrayLike, final: ArrayLike) -> Array:
    """Overshoot as a fraction of the step: ``max(0, max_t s (y - final)) / |final - initial|``.

    ``s = sign(final - initial)``, so an overshoot beyond the final value in the direction of the
    step counts, for steps up and down alike.

    Args:
        t: sample times, s, shape ``(T,)`` (unused except for the shape check; kept for a uniform API).
        y: response, shape ``(..., T)``.
        initial: value before the step, shape ``(...)``.
        final: value after the step, shape ``(...)``.

    Returns:
        Overshoot, dimensionless (0.1 = 10 %), shape ``(...)``; NaN for a zero step.
    """
    t, y = _f(t), _f(y)
    initial, final = _f(initial), _f(final)
    step = final - initial
    beyond = jnp.max(jnp.sign(step)[..., None] * (y - final[..., None]), axis=-1)
    return jnp.maximum(beyond, 0.0) / jnp.where(step != 0, jnp.abs(step), jnp.nan)


@jax.jit
def oscillation_amplitude(t: ArrayLike, err: ArrayLike, t_from: ArrayLike | None = None) -> Array:
    """Half the peak-to-peak value of ``err`` over ``t >= t_from``: ``(max - min) / 2``.

    Returns:
        Amplitude, unit of ``err``, shape ``(...)``; NaN if no sample is in the window.
    """
    t, err = _f(t), _f(err)
    m = _mask(t, t_from)
    hi = jnp.max(jnp.where(m, err, -jnp.inf), axis=-1)
    lo = jnp.min(jnp.where(m, err, jnp.inf), axis=-1)
    return jnp.where(jnp.any(m), 0.5 * (hi - lo), jnp.nan)


@functools.partial(jax.jit, static_argnames="num_lags")
def estimation_lag(
    t: ArrayLike,
    true: ArrayLike,
    est: ArrayLike,
    max_lag: ArrayLike,
    num_lags: int = 201,
    min_lag: ArrayLike = 0.0,
) -> Array:
    """Delay of an estimate behind the true signal: the lag minimising ``RMS(est(t) - true(t - lag))``.

    The lag is searched on the uniform grid ``linspace(min_lag, max_lag, num_lags)`` (resolution
    ``(max_lag - min_lag) / (num_lags - 1)``); ``true(t - lag)`` is linearly interpolated between
    samples (``true`` is first resampled linearly onto a uniform grid with as many samples as ``t``,
    the identity for uniform ``t``, so that the shifted look-ups are cheap). Every lag is scored on the same samples, those with ``t - lag`` inside the record for all
    lags of the grid (``t >= t[0] + max_lag`` and ``t <= t[-1] + min_lag``). A least-squares fit rather
    than the cross-correlation peak, because it is not biased by the signal's mean or by a gain error
    of the estimate's shape. Positive lag: the estimate is late; give ``min_lag < 0`` to allow a lead.

    Args:
        t: sample times, s, shape ``(T,)``.
        true: true signal, shape ``(..., T)``.
        est: estimate, shape ``(..., T)``.
        max_lag: largest lag tried, s.
        num_lags: number of grid points (static int >= 2).
        min_lag: smallest lag tried, s.

    Returns:
        Best lag, s, shape ``(...)``.
    """
    t, true, est = _f(t), _f(true), _f(est)
    true, est = jnp.broadcast_arrays(true, est)
    lags = jnp.linspace(min_lag, max_lag, num_lags)
    keep = (t >= t[0] + max_lag) & (t <= t[-1] + jnp.minimum(min_lag, 0.0))
    batch = true.shape[:-1]
    true2, est2 = true.reshape(-1, t.shape[0]), est.reshape(-1, t.shape[0])

    n = t.shape[0]
    h = (t[-1] - t[0]) / (n - 1)
    tu = t[0] + h * jnp.arange(n)

    def mse_row(tr: Array, es: Array) -> Array:
        tr_u = jnp.interp(tu, t, tr)  # uniform resampling: identity for uniform t

        def mse(lag: Array) -> Array:
            s = jnp.clip((t - lag - t[0]) / h, 0.0, n - 1.0)
            i = jnp.clip(jnp.floor(s).astype(int), 0, n - 2)
            shifted = tr_u[i] + (s - i) * (tr_u[i + 1] - tr_u[i])
            return jnp.sum(jnp.where(keep, (es - shifted) ** 2, 0.0))

        return jax.vmap(mse)(lags)

    scores = jax.vmap(mse_row)(true2, est2)  # (B, num_lags)
    return lags[jnp.argmin(scores, axis=-1)].reshape(batch)


@jax.jit
def estimation_error(
    t: ArrayLike, true: ArrayLike, est: ArrayLike, t_from: ArrayLike | None = None
) -> Array:
    """RMS estimation error ``rmse(t, est - true, t_from)``, unit of the signal, shape ``(...)``."""
    return cast("Array", rmse(t, _f(est) - _f(true), t_from))


@jax.jit
def control_effort(t: ArrayLike, u: ArrayLike, t_from: ArrayLike | None = None) -> Array:
    """Control effort ``int u^2 dt`` (trapezoid) over ``t >= t_from``.

    Args:
        t: sample times, s, shape ``(T,)``.
        u: control signal, shape ``(..., T)``.
        t_from: start of the window, s.

    Returns:
        Effort, unit of ``u`` squared times s, shape ``(...)``.
    """
    t, u = _f(t), _f(u)
    return _integral(t, u**2, t_from)[0]


@jax.jit
def time_in_saturation(t: ArrayLike, flags: ArrayLike) -> Array:
    """Total time during which ``flags`` is true.

    Each flag is held over the interval to the next sample (zero-order hold, as a controller's output
    is), so ``flags[..., k]`` counts ``t[k+1] - t[k]`` and the last sample counts nothing.

    Args:
        t: sample times, s, shape ``(T,)``.
        flags: boolean (or 0/1) saturation flags, shape ``(..., T)``.

    Returns:
        Time in saturation, s, shape ``(...)``.
    """
    t = _f(t)
    return jnp.sum(jnp.where(jnp.asarray(flags)[..., :-1], jnp.diff(t), 0.0), axis=-1)
