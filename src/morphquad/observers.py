"""Disturbance observers for one attitude channel.

Every observer here estimates the lumped disturbance ``f`` of the channel model

    x1' = x2,   x2' = f + b u,   y = x1

(x1 in rad, x2 in rad/s, f and b u in rad/s^2; He et al. 2023, Eq. 16). The observers are sampled: a
controller running at ``1/dt`` Hz calls :meth:`AbstractObserver.step` once per sample.

- :class:`GPIObserver`: the generalized proportional integral observer of Eq. 17 with ``m`` extended
  states ``z1..zm`` (``z1`` estimates ``f``, ``z_j`` its ``(j-1)``-th derivative). Default gains are the
  binomial coefficients of ``(s + w0)^(m+2)`` (docs/paper-notes.md C1); the paper's printed gains are available
  through :func:`paper_gains` only to show that they are unstable.
- :func:`ESO`: Gao's linear extended state observer, a GPI observer with ``m = 1`` (docs/paper-notes.md C3).
- :class:`NonlinearESO`: Han's nonlinear ESO with ``fal`` gains, the comparison option.

Internal state layout of the GPI observer (a jax array of shape ``(..., m + 3)``)::

    [y_last, x1_hat - y_last, x2_hat / w, z1 / w^2, ..., zm / w^(m+1)]

``w`` is the observer bandwidth in rad/s (or the geometric mean of the continuous pole magnitudes when
explicit gains are given). Scaling component ``i`` of ``X = [x1, x2, z1..zm]`` by ``w^-i`` makes every
stored component and every matrix entry of order one even when the gains reach ``w0^6 = 1.6e10``;
storing ``x1_hat`` as an offset from the last measurement keeps its rounding (the dominant float32
error: an ulp of a 2 rad angle seen through the observer's large noise gain) out of the estimates.
:meth:`GPIObserver.estimate` returns physical values.
"""

from __future__ import annotations

import abc
import copy
import math
import warnings
from collections.abc import Sequence
from typing import Any, Literal, cast

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from morphquad.errors import ConfigError, ObserverDesignError

Discretization = Literal["zoh", "euler"]
_DISCRETIZATIONS = ("zoh", "euler")


class Estimate(eqx.Module):
    """Physical estimates of one channel.

    Attributes:
        x1: angle estimate, rad.
        x2: angular rate estimate, rad/s.
        f: lumped disturbance estimate ``z1``, rad/s^2.
    """

    x1: jax.Array
    x2: jax.Array
    f: jax.Array


class AbstractObserver(eqx.Module):
    """Interface of a sampled disturbance observer for ``x'' = f + b u, y = x``.

    Subclass it and implement the three methods to plug in your own observer. The contract:

    1. ``init(y0)`` returns the initial state from the first measurement ``y0`` (rad). The state is a
       jax array or a pytree of jax arrays; its layout is private to the observer.
    2. ``step(state, y, u, b)`` advances the state by one sample of length ``dt`` (s). ``y`` is the
       measurement at the *new* sample time (rad), ``u`` the input held over the sample that just ended
       and ``b`` its gain (so ``b u`` is in rad/s^2). ``b`` may change at every step.
    3. ``estimate(state)`` returns an :class:`Estimate` in physical units.
    4. All three methods are pure functions of their arguments and of the observer's fields: no Python
       side effects, no data-dependent Python control flow, so they work under ``jax.jit``,
       ``jax.vmap`` and ``jax.lax.scan``; ``jax.jit(obs.step)`` works directly (observers hash
       and compare by identity, see below), as do ``equinox.filter_jit`` and closures.
    5. One call handles one channel; batches of channels are handled by ``jax.vmap`` over the state
       and the inputs (the built-in observers also accept leading batch axes directly).
    6. Construction validates the parameters: bad values raise :class:`~morphquad.errors.ConfigError`,
       an unstable design raises :class:`~morphquad.errors.ObserverDesignError`.
    """

    # Identity hashing: an observer holds arrays, so equinox's field-wise hash fails and
    # ``jax.jit(obs.step)`` would raise. Observers are immutable, so identity is a correct key.
    def __hash__(self) -> int:
        return id(self)

    def __eq__(self, other: object) -> bool:
        return self is other

    @abc.abstractmethod
    def init(self, y0: ArrayLike) -> Any:
        """Return the initial state from the first measurement ``y0`` (rad)."""

    @abc.abstractmethod
    def step(self, state: Any, y: ArrayLike, u: ArrayLike, b: ArrayLike) -> Any:
        """Advance ``state`` by one sample; see rule 2 of the class docstring."""

    @abc.abstractmethod
    def estimate(self, state: Any) -> Estimate:
        """Return the physical estimates held in ``state``."""


# ----------------------------------------------------------------------------------------- checks


def _positive(name: str, value: object, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ConfigError(name, value, f"a positive number ({unit})")
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(name, value, f"a positive finite number ({unit})", f"set {name} > 0")
    return v


def _float_dtype(dtype: Any) -> np.dtype:
    if dtype is None:
        return np.dtype(jax.dtypes.canonicalize_dtype(jnp.float64))
    try:
        dt = np.dtype(dtype)
    except TypeError:
        raise ConfigError("dtype", dtype, "a floating dtype such as float32 or float64") from None
    if not np.issubdtype(dt, np.floating):
        raise ConfigError("dtype", dtype, "a floating dtype such as float32 or float64")
    return cast("np.dtype", dt)


def binomial_gains(extended_states: int, bandwidth: float) -> np.ndarray:
    """Gains ``lambda_i = C(m+2, i+1) w0^(i+1)``, i.e. the coefficients of ``(s + w0)^(m+2)``.

    Args:
        extended_states: number ``m`` of extended states.
        bandwidth: observer bandwidth ``w0``, rad/s.

    Returns:
        ``lambda_0..lambda_{m+1}`` (float64, length ``m + 2``; units 1/s^(i+1)).
    """
    n = extended_states + 2
    return np.array([math.comb(n, i + 1) * bandwidth ** (i + 1) for i in range(n)], dtype=float)


def paper_gains(bandwidth: float = 50.0) -> np.ndarray:
    """The gains printed in He et al. 2023 (section 4): ``6w0, 15w0^2, 13w0^3, 15w0, 6w0, w0``.

    They are **unstable**: ``s^6 + 6w0 s^5 + 15w0^2 s^4 + 13w0^3 s^3 + 15w0 s^2 + 6w0 s + w0`` has roots
    with positive real part (docs/paper-notes.md C1). ``GPIObserver(gains=paper_gains())`` raises
    :class:`~morphquad.errors.ObserverDesignError`; pass ``allow_unstable=True`` to reproduce the paper.

    Args:
        bandwidth: ``w0``, rad/s (50 in the paper).
    """
    w = bandwidth
    return np.array([6 * w, 15 * w**2, 13 * w**3, 15 * w, 6 * w, w], dtype=float)


# ---------------------------------------------------------------------------------------- design


def _shift(n: int) -> np.ndarray:
    return np.eye(n, k=1)


def _zoh_design(
    n: int, scale: float, dt: float, poles: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scaled ``Phi``, ``Gamma`` and current-observer gain ``K`` placing ``eig((I - K C) Phi)``."""
    idx = np.arange(n)
    k = idx[None, :] - idx[:, None]
    # float: from n = 21 on, j! exceeds int64 and an integer array would be of dtype object
    fact = np.array([float(math.factorial(max(int(j), 0))) for j in k.ravel()]).reshape(n, n)
    # Ackermann on the pair (Phi, C Phi) in dt-scaled coordinates X_i dt^i, where Phi has the entries
    # 1/(j-i)!: well conditioned for any dt. p(Phi) is the product of (Phi - q I) with 1 - q from expm1,
    # which avoids the cancellation of the expanded polynomial when the poles q sit close to 1.
    phi_d = np.where(k >= 0, 1.0 / fact, 0.0)
    nil = phi_d - np.eye(n)
    p_phi = np.eye(n, dtype=complex)
    for one_minus_q in -np.expm1(poles * dt):
        p_phi = p_phi @ (nil + one_minus_q * np.eye(n))
    h = phi_d[0]
    obs = np.vstack([h @ np.linalg.matrix_power(phi_d, i) for i in range(n)])
    gain_d = np.real(p_phi @ np.linalg.solve(obs, np.eye(n)[-1]))
    a = scale * dt
    phi_s = np.where(k >= 0, a ** np.maximum(k, 0) / fact, 0.0)
    gamma_s = np.zeros(n)
    gamma_s[0], gamma_s[1] = dt**2 / 2, dt / scale
    return phi_s, gamma_s, gain_d / a**idx


def _euler_design(
    n: int, scale: float, dt: float, gains: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scaled matrices of forward Euler: ``X+ = (I + dt A) X + dt B b u + dt L e``."""
    phi_s = np.eye(n) + scale * dt * _shift(n)
    gamma_s = np.zeros(n)
    gamma_s[1] = dt / scale
    return phi_s, gamma_s, dt * gains / scale ** np.arange(n)


class GPIObserver(AbstractObserver):
    """Generalized proportional integral observer (He et al. 2023, Eq. 17), sampled.

    Continuous form, with ``e = y - x1_hat`` (rad)::

        x1' = x2 + l0 e;  x2' = z1 + b u + l1 e;  z_j' = z_{j+1} + l_{j+1} e;  z_m' = l_{m+1} e

    Discrete forms (``dt`` the sample time, s):

    - ``"zoh"`` (default): exact zero-order-hold model ``Phi = expm(A dt)`` (a polynomial in ``dt``,
      ``A`` being the nilpotent chain) and ``Gamma`` for ``b u`` into ``x2``, used as a current
      observer: ``Xp = Phi X + Gamma b u``, ``X = Xp + L (y - Xp[0])``. ``L`` places the eigenvalues of
      ``(I - L C) Phi`` at ``exp(p_i dt)`` for the continuous poles ``p_i`` (all ``exp(-w0 dt)`` for
      the binomial gains). A polynomial disturbance of degree ``< m`` and a constant one in particular
      are then tracked with no steady offset, at any ``dt``.
    - ``"euler"``: forward Euler of the continuous observer, using the newest measurement in ``e``;
      stable iff every continuous pole ``p`` has ``|1 + dt p| < 1`` (``w0 dt < 2`` for binomial gains).

    Args:
        extended_states: number ``m >= 1`` of extended states (4 in the paper, docs/paper-notes.md C2).
        bandwidth: ``w0``, rad/s; ignored for the poles when ``gains`` is given.
        dt: sample time, s.
        discretization: ``"zoh"`` or ``"euler"``.
        gains: explicit continuous gains ``lambda_0..lambda_{m+1}`` (length ``m + 2``), overriding the
            binomial gains of ``(s + w0)^(m+2)``.
        allow_unstable: build an unstable design with a ``UserWarning`` instead of raising
            :class:`~morphquad.errors.ObserverDesignError`.
        dtype: floating dtype of the state and matrices (``None``: float64 when x64 is enabled).

    Attributes:
        gains: continuous gains ``lambda_0..lambda_{m+1}`` (numpy float64).
        scale: state scaling ``w`` in rad/s (``X_i`` stored as ``X_i / w^i``; see the module
            docstring for the state layout).
        binomial: whether the gains are the default binomial ones.
    """

    extended_states: int = eqx.field(static=True)
    bandwidth: float = eqx.field(static=True)
    dt: float = eqx.field(static=True)
    discretization: str = eqx.field(static=True)
    scale: float = eqx.field(static=True)
    dtype: np.dtype = eqx.field(static=True)
    binomial: bool = eqx.field(static=True)
    gains: np.ndarray
    _phi: jax.Array
    _gamma: jax.Array
    _gain: jax.Array

    def __init__(
        self,
        extended_states: int = 4,
        bandwidth: float = 50.0,
        dt: float = 1e-3,
        discretization: Discretization = "zoh",
        gains: Sequence[float] | ArrayLike | None = None,
        allow_unstable: bool = False,
        dtype: Any = None,
    ) -> None:
        m = extended_states
        if isinstance(m, bool) or not isinstance(m, int | np.integer) or m < 1:
            raise ConfigError(
                "extended_states", m, "an integer >= 1", "use 4 for the paper's GPI, 1 for an ESO"
            )
        m = int(m)
        n = m + 2
        w0 = _positive("bandwidth", bandwidth, "rad/s")
        h = _positive("dt", dt, "s")
        if discretization not in _DISCRETIZATIONS:
            raise ConfigError("discretization", discretization, "one of 'zoh', 'euler'")
        self.dtype = _float_dtype(dtype)
        if gains is None:
            lam = binomial_gains(m, w0)
            poles = np.full(n, -w0, dtype=complex)
            scale = w0
        else:
            try:
                lam = np.asarray(gains, dtype=float).ravel()
            except (TypeError, ValueError):
                lam = np.full(0, np.nan)
            if lam.shape != (n,) or not np.all(np.isfinite(lam)):
                raise ConfigError(
                    "gains",
                    gains,
                    f"{n} finite numbers lambda_0..lambda_{n - 1} (extended_states + 2)",
                    "pass gains=None for the binomial gains of (s + bandwidth)^(m+2)",
                )
            poles = np.roots(np.concatenate([[1.0], lam])).astype(complex)
            bad = poles[np.real(poles) >= 0]
            if bad.size:
                root = bad[np.argmax(np.real(bad))]
                _unstable(
                    f"gains: the characteristic polynomial s^{n} + l0 s^{n - 1} + ... + l{n - 1} is "
                    f"not Hurwitz, it has the root {root:.6g} (Re >= 0); use gains=None for the "
                    f"binomial gains of (s + w0)^{n}",
                    allow_unstable,
                )
            scale = abs(lam[-1]) ** (1.0 / n) if lam[-1] != 0 else w0
        if discretization == "euler":
            radius = float(np.max(np.abs(1.0 + h * poles)))
            stable = poles[np.real(poles) < 0]
            if radius >= 1.0 and stable.size == n:
                dt_max = float(np.min(-2.0 * np.real(poles) / np.abs(poles) ** 2))
                _unstable(
                    f"dt: bandwidth*dt = {scale * h:.4g} must be < 2 for forward Euler (binomial "
                    f"gains); reduce dt below {dt_max:.4g} s or use discretization='zoh'"
                    if gains is None
                    else f"dt: forward Euler is unstable (spectral radius {radius:.4g}); reduce dt "
                    f"below {dt_max:.4g} s or use discretization='zoh'",
                    allow_unstable,
                )
            phi, gam, k = _euler_design(n, scale, h, lam)
        else:
            phi, gam, k = _zoh_design(n, scale, h, poles)
            stable_poles = bool(np.all(np.real(poles) < 0))  # else reported above
            if stable_poles and not _error_decays(phi, k, n, float(np.min(-np.real(poles))) * h):
                _unstable(
                    f"extended_states: the exact (ZOH) design of order {n} (m = {m}) is not "
                    "stable in float64 (its estimation error grows: the repeated pole cannot be "
                    "placed this accurately); use extended_states <= 18",
                    allow_unstable,
                )
        self.extended_states, self.bandwidth, self.dt = m, w0, h
        self.discretization, self.scale, self.gains = discretization, float(scale), lam
        self.binomial = gains is None
        self._phi = jnp.asarray(phi, self.dtype)
        self._gamma = jnp.asarray(gam, self.dtype)
        self._gain = jnp.asarray(k, self.dtype)

    def rescaled(self, scale: float) -> GPIObserver:
        """The same observer with its state stored as ``X_i / scale^i`` (``scale`` in rad/s).

        With ``T = diag((self.scale / scale)^i)`` the matrices become ``Phi' = T Phi T^-1``,
        ``Gamma' = T Gamma``, ``L' = T L`` (exact up to rounding; ``T_00 = 1`` keeps the x1 offset
        and the innovation unchanged), so the estimates are those of ``self``.
        """
        s = _positive("scale", scale, "rad/s")
        t = (self.scale / s) ** np.arange(self.extended_states + 2)
        phi = np.asarray(self._phi, np.float64)
        out = copy.copy(self)
        object.__setattr__(out, "scale", s)
        object.__setattr__(out, "_phi", jnp.asarray(t[:, None] * phi / t[None, :], self.dtype))
        object.__setattr__(
            out, "_gamma", jnp.asarray(t * np.asarray(self._gamma, np.float64), self.dtype)
        )
        object.__setattr__(
            out, "_gain", jnp.asarray(t * np.asarray(self._gain, np.float64), self.dtype)
        )
        return out

    def with_bandwidth(
        self, bandwidth: float, gains: ArrayLike | None = None, allow_unstable: bool = False
    ) -> GPIObserver:
        """This observer redesigned for another ``bandwidth`` (rad/s), in this one's state scaling.

        The order, sample time, discretisation and dtype are kept, and so is :attr:`scale`: every
        static field but ``bandwidth`` equals this observer's, so the array leaves of observers
        of different bandwidths stack along a run axis (a Monte-Carlo batch varies the bandwidth
        this way). ``gains``: explicit gains at the new bandwidth (None: binomial).
        """
        new = GPIObserver(
            self.extended_states,
            bandwidth,
            self.dt,
            self.discretization,  # type: ignore[arg-type]
            gains=gains,
            allow_unstable=allow_unstable,
            dtype=self.dtype,
        )
        return new.rescaled(self.scale)

    def init(self, y0: ArrayLike) -> jax.Array:
        """Initial state: ``x1_hat = y0`` (rad), all else zero (avoids peaking)."""
        y0 = jnp.asarray(y0, self.dtype)
        x = jnp.zeros((*y0.shape, self.extended_states + 3), self.dtype)
        return x.at[..., 0].set(y0)

    def step(self, state: jax.Array, y: ArrayLike, u: ArrayLike, b: ArrayLike) -> jax.Array:
        """One sample; ``y`` in rad at the new time, ``b u`` in rad/s^2 held over the last sample."""
        y = jnp.asarray(y, self.dtype)
        bu = jnp.asarray(b, self.dtype) * jnp.asarray(u, self.dtype)
        y_last, x = state[..., 0], state[..., 1:]  # x[0] = x1_hat - y_last
        dy = y - y_last
        pred = x @ self._phi.T + bu[..., None] * self._gamma  # pred[0] = x1_pred - y_last
        innov = dy - (pred[..., 0] if self.discretization == "zoh" else x[..., 0])
        new = pred + innov[..., None] * self._gain
        # re-reference x1_hat to the new measurement
        return jnp.concatenate([y[..., None], new[..., :1] - dy[..., None], new[..., 1:]], -1)

    def estimate(self, state: jax.Array) -> Estimate:
        """Physical ``x1`` (rad), ``x2`` (rad/s) and ``f = z1`` (rad/s^2)."""
        w = self.scale
        return Estimate(
            x1=state[..., 0] + state[..., 1], x2=state[..., 2] * w, f=state[..., 3] * w**2
        )


def _error_decays(phi: np.ndarray, gain: np.ndarray, n: int, decay_per_sample: float) -> bool:
    """Whether the discrete estimation error ``e+ = (I - K C) Phi e`` decays.

    Eigenvalues of a repeated pole of order ``n`` are computed only to ``eps^(1/n)``, so the test
    is the error map itself raised to a power that a stable design has shrunk far below 1:
    ``N = 60 n / min(w0 dt, 1)`` samples (the slowest pole's ``exp(-w0 dt N)`` is ``exp(-60 n)``;
    the polynomial transient ``N^(n-1)/(n-1)!`` of a Jordan block stays far below that).
    With ZOH the design decays for m <= 18 and its error grows from m = 19 or 20 on.
    """
    a = phi - np.outer(gain, phi[0])
    # at least 60 n samples: with w0 dt >> 1 the error map is nearly nilpotent, not contracting
    steps = int(min(60 * n / min(max(decay_per_sample, 1e-12), 1.0), 1e12))
    with np.errstate(all="ignore"):
        big = np.linalg.matrix_power(a, max(steps, 1))
    return bool(np.all(np.isfinite(big)) and np.max(np.abs(big)) < 1.0)


def _unstable(message: str, allow: bool) -> None:
    if not allow:
        raise ObserverDesignError(message)
    warnings.warn(f"building an unstable observer (allow_unstable=True): {message}", stacklevel=3)


def ESO(
    bandwidth: float = 50.0,
    dt: float = 1e-3,
    discretization: Discretization = "zoh",
    dtype: Any = None,
) -> GPIObserver:
    """Gao's linear extended state observer: a :class:`GPIObserver` with one extended state.

    Gains are the coefficients of ``(s + w0)^3``: ``3 w0, 3 w0^2, w0^3`` (docs/paper-notes.md C3).

    Args:
        bandwidth: ``w0``, rad/s.
        dt: sample time, s.
        discretization: ``"zoh"`` or ``"euler"``.
        dtype: floating dtype (``None``: float64 when x64 is enabled).
    """
    return GPIObserver(1, bandwidth, dt, discretization, dtype=dtype)


# --------------------------------------------------------------------------------- nonlinear ESO


def fal(e: jax.Array, alpha: float, delta: float) -> jax.Array:
    """Han's ``fal``: ``|e|^alpha sign(e)`` for ``|e| > delta``, ``e / delta^(1 - alpha)`` inside."""
    big = jnp.sign(e) * jnp.maximum(jnp.abs(e), delta) ** alpha
    return jnp.where(jnp.abs(e) > delta, big, e / delta ** (1.0 - alpha))


class NonlinearESO(AbstractObserver):
    """Han's nonlinear third-order ESO (comparison option), forward Euler with the newest ``y``.

    The update::

        e = y - x1_hat
        x1' = x2 + beta1 e;  x2' = z + b u + beta2 fal(e, 0.5, delta);  z' = beta3 fal(e, 0.25, delta)

    with ``beta1 = 3 w0``, ``beta2 = 3 w0^2``, ``beta3 = w0^3``. Inside ``|e| < delta`` it is linear with
    gains ``3 w0, 3 w0^2 / delta^0.5, w0^3 / delta^0.75``; construction checks that this linear core is
    Hurwitz and stable under forward Euler. The state ``[x1, x2 / w0, z / w0^2]`` is scaled like the GPI.

    Args:
        bandwidth: ``w0``, rad/s.
        dt: sample time, s.
        delta: width of the linear zone of ``fal``, rad.
        dtype: floating dtype (``None``: float64 when x64 is enabled).
    """

    bandwidth: float = eqx.field(static=True)
    dt: float = eqx.field(static=True)
    delta: float = eqx.field(static=True)
    dtype: np.dtype = eqx.field(static=True)

    def __init__(
        self, bandwidth: float = 50.0, dt: float = 1e-3, delta: float = 0.01, dtype: Any = None
    ) -> None:
        self.bandwidth = _positive("bandwidth", bandwidth, "rad/s")
        self.dt = _positive("dt", dt, "s")
        self.delta = _positive("delta", delta, "rad")
        self.dtype = _float_dtype(dtype)
        w, d = self.bandwidth, self.delta
        poles = np.roots([1.0, 3 * w, 3 * w**2 / d**0.5, w**3 / d**0.75])
        radius = float(np.max(np.abs(1.0 + self.dt * poles)))
        if radius >= 1.0:
            raise ObserverDesignError(
                f"dt: forward Euler of the linear core of the nonlinear ESO is unstable (spectral "
                f"radius {radius:.4g}); reduce dt, bandwidth or increase delta"
            )

    def init(self, y0: ArrayLike) -> jax.Array:
        """Initial scaled state ``[y0, 0, 0]``."""
        y0 = jnp.asarray(y0, self.dtype)
        return jnp.stack([y0, jnp.zeros_like(y0), jnp.zeros_like(y0)], axis=-1)

    def step(self, state: jax.Array, y: ArrayLike, u: ArrayLike, b: ArrayLike) -> jax.Array:
        """One forward-Euler sample; ``y`` rad, ``b u`` rad/s^2."""
        w, h, d = self.bandwidth, self.dt, self.delta
        y = jnp.asarray(y, self.dtype)
        bu = jnp.asarray(b, self.dtype) * jnp.asarray(u, self.dtype)
        x1, x2, z = state[..., 0], state[..., 1], state[..., 2]
        e = y - x1
        return jnp.stack(
            [
                x1 + h * (w * x2 + 3 * w * e),
                x2 + h * (w * z + bu / w + 3 * w * fal(e, 0.5, d)),
                z + h * w * fal(e, 0.25, d),
            ],
            axis=-1,
        )

    def estimate(self, state: jax.Array) -> Estimate:
        """Physical ``x1`` (rad), ``x2`` (rad/s) and ``f = z`` (rad/s^2)."""
        w = self.bandwidth
        return Estimate(x1=state[..., 0], x2=state[..., 1] * w, f=state[..., 2] * w**2)


# ------------------------------------------------------------------------------------ analysis


def characteristic_polynomial(obs: GPIObserver) -> np.ndarray:
    """Continuous ``[1, l0, ..., l_{m+1}]`` of ``det(sI - (A - L C))``, highest power first."""
    return np.concatenate([[1.0], obs.gains])


def _scaled_error_matrix(obs: GPIObserver) -> np.ndarray:
    phi, _, k = _design64(obs)
    c = np.eye(len(k))[0]
    if obs.discretization == "zoh":
        return cast("np.ndarray", (np.eye(len(k)) - np.outer(k, c)) @ phi)
    return phi - np.outer(k, c)


def _design64(obs: GPIObserver) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = obs.extended_states + 2
    if obs.discretization == "euler":
        return _euler_design(n, obs.scale, obs.dt, obs.gains)
    poles = (
        np.full(n, -obs.bandwidth, dtype=complex)
        if obs.binomial
        else np.roots(characteristic_polynomial(obs)).astype(complex)
    )
    return _zoh_design(n, obs.scale, obs.dt, poles)


def discrete_matrices(obs: GPIObserver) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Physical float64 ``(Phi, Gamma, L)`` of one step.

    ``"zoh"``: ``X = (I - L C)(Phi X + Gamma b u) + L y``. ``"euler"``: ``X = Phi X + Gamma b u +
    L (y - X[0])`` with ``Phi = I + dt A`` and ``L = dt * gains``.
    """
    phi, gam, k = _design64(obs)
    s = obs.scale ** np.arange(len(k))
    return s[:, None] * phi / s[None, :], s * gam, s * k


def discrete_error_matrix(obs: GPIObserver) -> np.ndarray:
    """Physical homogeneous error matrix: ``(I - L C) Phi`` (zoh) or ``I + dt (A - L C)`` (euler)."""
    s = obs.scale ** np.arange(obs.extended_states + 2)
    return cast("np.ndarray", s[:, None] * _scaled_error_matrix(obs) / s[None, :])


def discrete_characteristic_polynomial(obs: GPIObserver) -> np.ndarray:
    """Coefficients of ``det(zI - M)`` for :func:`discrete_error_matrix` ``M``, highest power first.

    Computed from the well-scaled internal form of ``M`` (a similarity transform of it).
    """
    return np.real(np.poly(_scaled_error_matrix(obs)))
