"""Position and yaw references: set points, smooth waypoints, circles.

A reference maps time ``t`` (s) to a :class:`~morphquad.types.Reference`: position,
velocity and acceleration in the NED world frame (m, m/s, m/s^2) and a yaw set point (rad).
"""

from __future__ import annotations

import abc
from collections.abc import Sequence

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from .errors import ConfigError
from .types import Reference


class AbstractReference(eqx.Module):
    """Interface: ``__call__(t) -> Reference``; pure, jit/vmap-able in ``t``."""

    @abc.abstractmethod
    def __call__(self, t: ArrayLike) -> Reference:
        """Reference at time ``t`` (s)."""


def _check_times(field: str, times: np.ndarray) -> None:
    if times.ndim != 1 or times.size == 0 or np.any(np.diff(times) <= 0):
        raise ConfigError(field, times.tolist(), "strictly increasing times (s)")


class Setpoints(AbstractReference):
    """Piecewise-constant set points: ``positions[i]`` holds from ``times[i]`` on (steps).

    Attributes:
        times: switch times (s), shape (K,); before ``times[0]`` the first set point holds.
        positions: NED positions (m), shape (K, 3).
        yaw: yaw set points (rad), shape (K,).
    """

    times: Array
    positions: Array
    yaw: Array

    def __init__(
        self,
        times: Sequence[float] | ArrayLike,
        positions: Sequence[Sequence[float]] | ArrayLike,
        yaw: Sequence[float] | ArrayLike | None = None,
    ) -> None:
        t = np.atleast_1d(np.asarray(times, dtype=float))
        p = np.atleast_2d(np.asarray(positions, dtype=float))
        _check_times("reference.times", t)
        if p.shape != (t.size, 3):
            raise ConfigError(
                "reference.positions", p.tolist(), f"shape ({t.size}, 3): one NED position per time"
            )
        y = np.zeros(t.size) if yaw is None else np.atleast_1d(np.asarray(yaw, dtype=float))
        if y.shape != t.shape:
            raise ConfigError("reference.yaw_deg", y.tolist(), f"{t.size} values, one per time")
        self.times, self.positions, self.yaw = jnp.asarray(t), jnp.asarray(p), jnp.asarray(y)

    def __call__(self, t: ArrayLike) -> Reference:
        """The last set point whose time has come (held; zero velocity and acceleration).

        Args:
            t: time (s), scalar.

        Returns:
            The desired position (m), velocity (m/s) and acceleration (m/s^2), each ``(3,)``
            in the NED world frame, and yaw (rad).
        """
        k = jnp.clip(jnp.searchsorted(self.times, jnp.asarray(t), side="right") - 1, 0, None)
        z = jnp.zeros(3)
        return Reference(self.positions[k], z, z, self.yaw[k])


class Waypoints(AbstractReference):
    """Smooth waypoints: quintic (minimum-jerk) moves from one waypoint to the next.

    The vehicle rests at ``positions[i]`` at ``times[i]``; between two waypoints the reference
    follows ``p_i + (p_{i+1} - p_i) s(tau)`` with ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``, so
    velocity and acceleration are continuous and zero at each waypoint.
    """

    times: Array
    positions: Array
    yaw: Array

    def __init__(
        self,
        times: Sequence[float] | ArrayLike,
        positions: Sequence[Sequence[float]] | ArrayLike,
        yaw: Sequence[float] | ArrayLike | None = None,
    ) -> None:
        sp = Setpoints(times, positions, yaw)
        self.times, self.positions, self.yaw = sp.times, sp.positions, sp.yaw

    def __call__(self, t: ArrayLike) -> Reference:
        """Linear interpolation between the waypoints around ``t``.

        Args:
            t: time (s), scalar.

        Returns:
            The desired position (m), velocity (m/s) and acceleration (m/s^2), each ``(3,)``
            in the NED world frame, and yaw (rad).
        """
        t = jnp.asarray(t, self.times.dtype)
        n = self.times.shape[0]
        k = jnp.clip(jnp.searchsorted(self.times, t, side="right") - 1, 0, n - 1)
        k1 = jnp.minimum(k + 1, n - 1)
        span = jnp.where(k1 > k, self.times[k1] - self.times[k], 1.0)
        tau = jnp.clip((t - self.times[k]) / span, 0.0, 1.0)
        tau = jnp.where(k1 > k, tau, 0.0)
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = 30 * tau**2 * (1 - tau) ** 2 / span
        dds = 60 * tau * (1 - tau) * (1 - 2 * tau) / span**2
        d = self.positions[k1] - self.positions[k]
        yaw = self.yaw[k] + (self.yaw[k1] - self.yaw[k]) * s
        return Reference(self.positions[k] + d * s, d * ds, d * dds, yaw)


class Circle(AbstractReference):
    """Horizontal circle at constant altitude: centre (m, NED), radius (m), period (s), yaw (rad)."""

    center: Array
    radius: Array
    period: Array
    yaw0: Array

    def __init__(self, center: ArrayLike, radius: float, period: float, yaw: float = 0.0) -> None:
        if not radius > 0:
            raise ConfigError("reference.radius", radius, "a radius > 0 m")
        if not period > 0:
            raise ConfigError("reference.period", period, "a period > 0 s")
        self.center = jnp.asarray(center, dtype=float)
        self.radius, self.period = jnp.asarray(float(radius)), jnp.asarray(float(period))
        self.yaw0 = jnp.asarray(float(yaw))

    def __call__(self, t: ArrayLike) -> Reference:
        """The point of the circle at ``t``.

        Args:
            t: time (s), scalar.

        Returns:
            The desired position (m), velocity (m/s) and acceleration (m/s^2), each ``(3,)``
            in the NED world frame, and yaw (rad).
        """
        w = 2 * jnp.pi / self.period
        a = w * jnp.asarray(t)
        c, s = jnp.cos(a), jnp.sin(a)
        r = self.radius
        pos = self.center + r * jnp.stack([c - 1.0, s, jnp.zeros_like(a)])
        vel = r * w * jnp.stack([-s, c, jnp.zeros_like(a)])
        acc = -r * w**2 * jnp.stack([c, s, jnp.zeros_like(a)])
        return Reference(pos, vel, acc, self.yaw0)
