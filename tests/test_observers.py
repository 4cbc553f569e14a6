"""Tests of morphquad.observers.

Sources of the expected values:
- [P] He et al. 2023, Eq. 17-19: error dynamics e^(m+2) + l0 e^(m+1) + ... + l_{m+1} e = f^(m).
- [N] docs/paper-notes.md sections 2 (C1, C3), 4 and 5.
- [G] derivations in the comments below, from the error transfer function
  G(s) = (f - z1)/f = s^m (s^2 + l0 s + l1) / P(s),  P(s) = s^(m+2) + l0 s^(m+1) + ... + l_{m+1},
  which follows from [P]: e~(s) = s^m F(s)/P(s) and, from the second line of Eq. 18,
  f - z1 = e~'' + l0 e~' + l1 e~.
Truth signals are exact: x'' = f(t) + b u with u held over each sample is integrated analytically.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import control
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from morphquad.errors import ConfigError, ObserverDesignError
from morphquad.observers import (
    ESO,
    AbstractObserver,
    Estimate,
    GPIObserver,
    NonlinearESO,
    characteristic_polynomial,
    discrete_characteristic_polynomial,
    discrete_error_matrix,
    discrete_matrices,
    paper_gains,
)

W0 = 50.0  # rad/s, [N] section 3


# ------------------------------------------------------------------------------------ helpers


def sampled_truth(
    F2: Callable[[np.ndarray], np.ndarray],
    dt: float,
    n: int,
    bu: np.ndarray | None = None,
) -> np.ndarray:
    """Exact y_k = x(k dt), k = 0..n, of x'' = f + b u, x(0) = x'(0) = 0.

    F2 is the double integral of f from 0 (F2(0) = F2'(0) = 0); bu[k] is held on [t_k, t_k+1).
    """
    t = np.arange(n + 1) * dt
    y = F2(t)
    if bu is not None:
        v = np.concatenate([[0.0], np.cumsum(dt * bu)])
        y = y + np.concatenate([[0.0], np.cumsum(dt * v[:-1] + dt**2 / 2 * bu)])
    return y


@eqx.filter_jit
def run(obs: AbstractObserver, y: jax.Array, u: jax.Array, b: jax.Array) -> Estimate:
    """Estimates at t_0..t_n: init(y_0), then step(y_k, u_{k-1}, b_{k-1})."""
    s0 = obs.init(y[0])

    def body(s, inp):
        s = obs.step(s, *inp)
        return s, obs.estimate(s)

    _, est = jax.lax.scan(body, s0, (y[1:], u, b))
    e0 = obs.estimate(s0)
    return jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), e0, est)


def run_f(obs, y, bu=None, dtype=jnp.float64) -> np.ndarray:
    """z1 estimates (rad/s^2) for measurements y and inputs b u (b = 1)."""
    n = len(y) - 1
    u = np.zeros(n) if bu is None else bu
    return np.asarray(run(obs, jnp.asarray(y, dtype), jnp.asarray(u, dtype), jnp.ones(n, dtype)).f)


def error_tf(gains: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """[G] numerator and denominator of G(s) = s^m (s^2 + l0 s + l1) / P(s)."""
    num = np.concatenate([[1.0, gains[0], gains[1]], np.zeros(m)])
    return num, np.concatenate([[1.0], gains])


def sine_amplitude(t: np.ndarray, r: np.ndarray, omega: float) -> float:
    """Least-squares amplitude of the omega component of r (with an offset)."""
    basis = np.stack([np.sin(omega * t), np.cos(omega * t), np.ones_like(t)], axis=1)
    c = np.linalg.lstsq(basis, r, rcond=None)[0]
    return float(np.hypot(c[0], c[1]))


def noise_gain(obs: GPIObserver, n: int = 20000) -> float:
    """sqrt(sum h_k^2) of the impulse response from y to z1 (zoh), in (rad/s^2)/rad."""
    phi, _, L = discrete_matrices(obs)
    m_err = discrete_error_matrix(obs)
    # X_k = M X_{k-1} + L y_k, so h_k = row 2 of M^k L (the current observer form of [N] sec. 4).
    s = obs.scale ** np.arange(len(L))
    ms, x = m_err * s[None, :] / s[:, None], L / s
    total = 0.0
    for _ in range(n):
        total += x[2] ** 2
        x = ms @ x
    return math.sqrt(total) * obs.scale**2


# -------------------------------------------------------------------------------------- gains


@pytest.mark.parametrize("m", range(1, 7))
def test_default_gains_are_binomial(m):
    # [N] C1: lambda_i = C(m+2, i+1) w0^(i+1), the coefficients of (s + w0)^(m+2).
    n = m + 2
    obs = GPIObserver(m, W0)
    expected = np.poly(np.full(n, -W0))[1:]
    np.testing.assert_allclose(obs.gains, expected, rtol=1e-12)
    np.testing.assert_allclose(obs.gains, [math.comb(n, i + 1) * W0 ** (i + 1) for i in range(n)])
    np.testing.assert_allclose(characteristic_polynomial(obs), np.poly(np.full(n, -W0)))
    # Error dynamics matrix A - L C of Eq. 17 (A the chain, C = e1): its characteristic polynomial,
    # compared by coefficients, equals (s + w0)^(m+2) ([N] sec. 4). Built in scaled coordinates
    # X_i / w0^i (a similarity transform, same polynomial) to keep the eigen-solver well conditioned.
    s = W0 ** np.arange(n)
    a_lc = np.eye(n, k=1) - np.outer(obs.gains, np.eye(n)[0])
    poly = np.poly(a_lc * s[None, :] / s[:, None])
    np.testing.assert_allclose(poly, np.poly(np.full(n, -W0)), rtol=1e-9)
    # Independent pole placement: python-control's Ackermann on the dual pair (A^T, C^T).
    L = control.acker(np.eye(n, k=1).T, np.eye(n)[:1].T, np.full(n, -W0)).ravel()
    np.testing.assert_allclose(L, obs.gains, rtol=1e-9)


def test_eso_is_gpi_with_one_extended_state():
    # [N] C3: ESO gains 3 w0, 3 w0^2, w0^3.
    obs = ESO(W0)
    assert obs.extended_states == 1
    np.testing.assert_allclose(obs.gains, [3 * W0, 3 * W0**2, W0**3])


def test_paper_gains_refused_and_warn_when_allowed():
    # [N] C1: s^6 + 6w s^5 + 15w^2 s^4 + 13w^3 s^3 + 15w s^2 + 6w s + w has roots with Re > 0
    # (np.roots gives 0.0145 +- 0.0288j for w = 50).
    g = paper_gains(W0)
    np.testing.assert_allclose(g, [300, 37500, 1625000, 750, 300, 50])
    assert np.max(np.roots(np.concatenate([[1.0], g])).real) > 0
    with pytest.raises(ObserverDesignError, match=r"not Hurwitz.*root 0\.0145"):
        GPIObserver(4, W0, gains=g)
    with pytest.warns(UserWarning, match="unstable"):
        obs = GPIObserver(4, W0, gains=g, allow_unstable=True)
    np.testing.assert_array_equal(obs.gains, g)


def test_explicit_stable_gains_place_mapped_poles():
    # Explicit gains: discrete poles at exp(p_i dt) for the continuous roots p_i (brief).
    poles = np.array([-30.0, -40.0, -50.0, -60.0])
    g = np.poly(poles)[1:]
    obs = GPIObserver(2, gains=g, dt=1e-3)
    np.testing.assert_allclose(
        discrete_characteristic_polynomial(obs), np.poly(np.exp(poles * 1e-3)), atol=1e-12
    )


# ------------------------------------------------------------------------------ discretisation


def test_euler_stability_limit():
    # [N] sec. 4: eig(I + dt(A - LC)) = 1 - w0 dt (all), inside the unit circle iff w0 dt < 2.
    obs = GPIObserver(4, W0, dt=1.9 / W0, discretization="euler")
    assert np.max(np.abs(np.linalg.eigvals(discrete_error_matrix(obs)))) < 1
    np.testing.assert_allclose(
        discrete_characteristic_polynomial(obs), np.poly(np.full(6, 1 - 1.9)), atol=1e-9
    )
    with pytest.raises(
        ObserverDesignError, match=r"bandwidth\*dt = 2\.1 must be < 2.*below 0\.04 s"
    ):
        GPIObserver(4, W0, dt=2.1 / W0, discretization="euler")
    with pytest.warns(UserWarning, match="forward Euler"):
        GPIObserver(4, W0, dt=2.1 / W0, discretization="euler", allow_unstable=True)
    # Explicit gains: |1 + dt p| < 1 iff dt < -2 Re(p)/|p|^2; poles -50, -100 give dt < 0.02 s.
    g = np.poly([-50.0, -100.0, -100.0])[1:]
    GPIObserver(1, gains=g, dt=0.019, discretization="euler")
    with pytest.raises(ObserverDesignError, match=r"spectral radius 1\.2.*below 0\.02 s"):
        GPIObserver(1, gains=g, dt=0.022, discretization="euler")


@pytest.mark.parametrize("m", [1, 2, 4, 6])
@pytest.mark.parametrize("dt", [1e-4, 1e-3, 1e-2])
def test_zoh_discrete_characteristic_polynomial(m, dt):
    # [N] sec. 4: det(zI - (I - LC) Phi) = (z - exp(-w0 dt))^(m+2).
    n = m + 2
    obs = GPIObserver(m, W0, dt=dt)
    q = math.exp(-W0 * dt)
    expected = [math.comb(n, k) * (-q) ** k for k in range(n + 1)]
    np.testing.assert_allclose(discrete_characteristic_polynomial(obs), expected, atol=1e-11)
    # Same from the physical matrix (badly scaled, so a looser tolerance).
    np.testing.assert_allclose(np.poly(discrete_error_matrix(obs)), expected, atol=1e-6)
    # Independent placement: python-control's Ackermann on the pair (Phi, C Phi). Poles q close to
    # 1 make its expanded p(Phi) cancel catastrophically, so place the equivalent problem
    # F = (Phi - I)/(1 - q), poles -1 (eig(Phi - L H) = 1 + (1 - q) eig(F - L' H), L = (1 - q) L'),
    # in the scaled coordinates X_i / w0^i where F is of order one.
    phi, _, L = discrete_matrices(obs)
    s = W0 ** np.arange(n)
    phi_s = phi * s[None, :] / s[:, None]
    F = (phi_s - np.eye(n)) / (1 - q)
    L_ctrl = (1 - q) * control.acker(F.T, phi_s[:1].T, np.full(n, -1.0)).ravel() * s
    np.testing.assert_allclose(L_ctrl, L, rtol=1e-6)


@settings(max_examples=30, deadline=None)
@given(
    m=st.integers(1, 6),
    w0=st.floats(1.0, 500.0),
    dt=st.floats(1e-5, 1e-2),
)
def test_zoh_poles_property(m, w0, dt):
    # [N] sec. 4 for any bandwidth and sample time: all poles at exp(-w0 dt). Checked on the
    # normalised error matrix (M - q I)/(1 - q) (scaled coordinates), which must be nilpotent:
    # its characteristic polynomial is s^(m+2).
    obs = GPIObserver(m, w0, dt=dt)
    n, q = m + 2, math.exp(-w0 * dt)
    s = w0 ** np.arange(n)
    m_s = discrete_error_matrix(obs) * s[None, :] / s[:, None]
    poly = np.poly((m_s - q * np.eye(n)) / (1 - q))
    np.testing.assert_allclose(poly, np.eye(n + 1)[0], atol=1e-7)


# ------------------------------------------------------------------------- polynomial tracking


@pytest.mark.parametrize("m", [1, 2, 4])
def test_polynomial_of_degree_below_m_tracked_exactly(m):
    # [P]/[G]: f of degree < m gives f^(m) = 0, so the error decays to 0. The zoh model is exact for
    # such f (z_j are its Taylor coefficients), so it holds at dt = 1e-3 too: after 1.5 s the
    # transient has decayed like t^(m+1) exp(-w0 t) ~ 1e-25.
    dt, n = 1e-3, 1500
    coeffs = np.array([3.0, -2.0, 5.0, 1.0])[:m]  # f = 3 - 2t + 5t^2 + t^3 (truncated to deg < m)
    f = np.polynomial.Polynomial(coeffs)
    F2 = f.integ(2)
    z1 = run_f(GPIObserver(m, W0, dt=dt), sampled_truth(F2, dt, n))
    t = np.arange(n + 1) * dt
    np.testing.assert_allclose(z1[-200:], f(t[-200:]), atol=1e-8)


@pytest.mark.parametrize("m", [1, 2, 4])
def test_polynomial_of_degree_m_leaves_constant_error(m):
    # [G] f = c t^m / m!, F(s) = c / s^(m+1): final value theorem on (f - z1)(s) = G(s) F(s):
    #   lim_{s->0} s * s^m (s^2 + l0 s + l1) / P(s) * c / s^(m+1) = c l1 / l_{m+1}
    #   = c C(m+2, 2) w0^2 / w0^(m+2) = c (m+2)(m+1)/2 / w0^m.
    # Continuous result, so compare at dt = 1e-4 (w0 dt = 0.005): the discrete observer differs by
    # O(w0 dt) relative (measured: 0.08 %, 0.17 %, 0.33 % for m = 1, 2, 4); tolerance 2 %.
    dt, n, c = 1e-4, 12000, 100.0
    f = np.polynomial.Polynomial([0.0] * m + [c / math.factorial(m)])
    obs = GPIObserver(m, W0, dt=dt)
    z1 = run_f(obs, sampled_truth(f.integ(2), dt, n))
    t = np.arange(n + 1) * dt
    err = f(t) - z1
    expected = c * (m + 2) * (m + 1) / 2 / W0**m
    np.testing.assert_allclose(err[-2000:], expected, rtol=2e-2)
    np.testing.assert_allclose(err[-1], c * obs.gains[1] / obs.gains[-1], rtol=2e-2)


def test_eso_ramp_lag():
    # [N] sec. 4: ESO lag to f = slope * t is 3/w0 * slope (the m = 1 case of the formula above).
    dt, n, slope = 1e-4, 5000, 40.0
    z1 = run_f(ESO(W0, dt=dt), sampled_truth(lambda t: slope * t**3 / 6, dt, n))
    t = np.arange(n + 1) * dt
    np.testing.assert_allclose(slope * t[-500:] - z1[-500:], 3 / W0 * slope, rtol=1e-2)


# --------------------------------------------------------------------------------- sinusoid


def _sine_residual(obs, dt, t_end):
    n = round(t_end / dt)
    # f = 8 sin 2t ([N] sec. 2), F2 = 4t - 2 sin 2t.
    y = sampled_truth(lambda t: 4 * t - 2 * np.sin(2 * t), dt, n)
    t = np.arange(n + 1) * dt
    r = 8 * np.sin(2 * t) - run_f(obs, y)
    keep = t >= t_end - math.pi  # one period after a 1 s transient
    return sine_amplitude(t[keep], r[keep], 2.0)


@pytest.mark.parametrize("m", [1, 4])
def test_sine_residual_continuous_limit(m):
    # [G] steady amplitude of f - z1 = 8 |G(j2)|; at dt = 1e-4 the zoh observer matches to O(w0 dt)
    # (measured: 0.3049e-3 vs 0.3057e-3 rad/s^2 for m = 4, 0.9572 vs 0.9580 for m = 1); tolerance 2 %.
    obs = GPIObserver(m, W0, dt=1e-4)
    num, den = error_tf(obs.gains, m)
    expected = 8 * abs(np.polyval(num, 2j) / np.polyval(den, 2j))
    amp = _sine_residual(obs, 1e-4, 1.0 + math.pi)
    np.testing.assert_allclose(amp, expected, rtol=2e-2)


@pytest.mark.parametrize(
    ("m", "disc", "measured"),
    [(1, "zoh", 0.9502), (4, "zoh", 2.961e-4), (1, "euler", 0.9261), (4, "euler", 3.207e-2)],
)
def test_sine_residual_discrete(m, disc, measured):
    # Independent discrete figure at dt = 1e-3 ([N] sec. 5: derive the discrete value first).
    # With u = 0 both forms are X_k = M X_{k-1} + L y_k, M = (I - LC) Phi (zoh) or Phi - LC (euler,
    # Phi = I + dt A, L = dt lambda), built here from discrete_matrices. The truth
    # chi_k = [x1, x2, f, f', .., f^(m-1)](t_k) gives eps_k = chi_k - X_k = M eps_{k-1} +
    # (I - LC) chi_k - M chi_{k-1}. For f = Im(F e^{jwt}) the steady phasors are
    # chi^ = F [(jw)^-2, (jw)^-1, 1, jw, ..] and eps^ = (I - M/z)^-1 (I - LC - M/z) chi^,
    # z = exp(j w dt); the residual amplitude is |eps^_2|. Tolerance 0.1 % (least-squares fit over
    # one period after a 1 s transient; the transient is below 1e-15 there).
    # Figures: zoh is within 3 % of the continuous 8 |G(j2)| (0.958, 3.06e-4); forward Euler at
    # m = 4 is 100 x worse (0.032, an O(f' dt) discretisation residual, [N] sec. 5).
    dt, w = 1e-3, 2.0
    obs = GPIObserver(m, W0, dt=dt, discretization=disc)
    phi, _, L = discrete_matrices(obs)
    n = m + 2
    s = W0 ** np.arange(n)  # scaled coordinates (similarity) for conditioning
    phi_s, L_s = phi * s[None, :] / s[:, None], L / s
    ilc = np.eye(n) - np.outer(L_s, np.eye(n)[0])
    m_s = ilc @ phi_s if disc == "zoh" else phi_s - np.outer(L_s, np.eye(n)[0])
    chi = 8.0 * (1j * w) ** (np.arange(n) - 2.0) / s
    z = np.exp(1j * w * dt)
    eps = np.linalg.solve(np.eye(n) - m_s / z, (ilc - m_s / z) @ chi)
    expected = abs(eps[2]) * W0**2
    amp = _sine_residual(obs, dt, 1.0 + math.pi)
    np.testing.assert_allclose(amp, expected, rtol=1e-3)
    np.testing.assert_allclose(amp, measured, rtol=1e-3)


# ------------------------------------------------------------------------------ step and noise


def test_step_overshoot_matches_transfer_function():
    # [N] sec. 4-5: the GPI (m = 4) overshoots a step of f by roughly 3/4 of the step. Exact
    # continuous figure: step response of z1/f = 1 - G(s) = (P(s) - s^m (s^2 + l0 s + l1)) / P(s).
    # Simulated at dt = 1e-4 with the step on a sample instant; tolerance 1 % of the step
    # (discretisation O(w0 dt) = 0.5 %; measured max deviation 0.25 %, overshoot 0.777 vs 0.779).
    m, dt, n, k0, a = 4, 1e-4, 3000, 500, 2.0
    obs = GPIObserver(m, W0, dt=dt)
    num, den = error_tf(obs.gains, m)
    t0 = k0 * dt
    y = sampled_truth(lambda t: a * np.maximum(t - t0, 0) ** 2 / 2, dt, n)
    z1 = run_f(obs, y)
    t = np.arange(n + 1) * dt
    tr = t[k0:] - t0
    # P(s) - s^m (s^2 + l0 s + l1) = l2 s^(m-1) + ... + l_{m+1}.
    _, ref = scipy.signal.step((obs.gains[2:], den), T=tr)
    overshoot_ref = ref.max() - 1
    assert 0.6 < overshoot_ref < 0.9  # "roughly three quarters" ([N] sec. 5)
    np.testing.assert_allclose(z1[k0:] / a, ref, atol=1e-2)
    np.testing.assert_allclose(z1.max() / a - 1, overshoot_ref, atol=1e-2)
    # The ESO (m = 1): z1/f = w0^3/(s + w0)^3, a monotone step response, no overshoot, but slower
    # (90 % rise: 0.107 s against the GPI's 0.020 s, from the same transfer functions).
    eso = ESO(W0, dt=dt)
    assert run_f(eso, y).max() / a - 1 < 1e-3
    assert np.argmax(run_f(eso, y)[k0:] > 0.9 * a) > 4 * np.argmax(z1[k0:] > 0.9 * a)


def test_noise_gain_gpi_much_larger_than_eso():
    # [N] sec. 4: the GPI's much larger noise gain. Simulated std of z1 under white measurement noise
    # (sigma = 1e-3 rad, f = 0) vs the exact sqrt(sum h_k^2) sigma of the discrete impulse response.
    # 40000 samples with correlation times of tens of samples: the std estimate is within ~3 %;
    # tolerance 10 %.
    dt, n, sigma = 1e-3, 40000, 1e-3
    noise = np.random.default_rng(0).normal(0.0, sigma, n + 1)
    stds = {}
    for name, obs in [("gpi", GPIObserver(4, W0, dt=dt)), ("eso", ESO(W0, dt=dt))]:
        z1 = run_f(obs, noise)
        stds[name] = np.std(z1[2000:])
        np.testing.assert_allclose(stds[name], noise_gain(obs) * sigma, rtol=0.1)
    assert stds["gpi"] > 5 * stds["eso"]


# ------------------------------------------------------------------------ offsets, varying b


@pytest.mark.parametrize("m", [1, 4])
@pytest.mark.parametrize("at_rest", [True, False])
def test_zoh_zero_offset_constant_disturbance(m, at_rest):
    # [N] sec. 4: zoh leaves no steady offset under a constant f, whether the channel accelerates
    # (u = 0) or is held at rest (b u = -f); the discrete model is exact for constant f.
    dt, n, f0 = 1e-3, 1000, 5.0
    bu = np.full(n, -f0) if at_rest else None
    y = sampled_truth(lambda t: f0 * t**2 / 2, dt, n, bu) + 0.3
    z1 = run_f(GPIObserver(m, W0, dt=dt), y, bu)
    np.testing.assert_allclose(z1[-100:], f0, atol=1e-9)


def test_time_varying_b():
    # True b changes stepwise (1/Jxx-like values, 1/(kg m^2)); the observer gets the true b_k, so
    # b u is modelled exactly and z1 -> f exactly (zoh model exact for constant f).
    dt, n, f0 = 1e-3, 2000, -3.0
    k = np.arange(n)
    b = np.where(k < 1000, 1.0 / 6e-4, 1.0 / 1.0e-3)
    u = 1e-3 * np.sin(7.0 * k * dt)
    y = sampled_truth(lambda t: f0 * t**2 / 2, dt, n, b * u)
    obs = GPIObserver(4, W0, dt=dt)
    est = run(obs, jnp.asarray(y), jnp.asarray(u), jnp.asarray(b))
    np.testing.assert_allclose(np.asarray(est.f)[800:1001], f0, atol=1e-8)
    np.testing.assert_allclose(np.asarray(est.f)[-200:], f0, atol=1e-8)
    # With a constant nominal b0 the estimate absorbs (b - b0) u ([N] C15), a 0.67 rad/s^2 ripple.
    wrong = run(obs, jnp.asarray(y), jnp.asarray(u), jnp.full(n, 1.0 / 1.0e-3))
    assert np.max(np.abs(np.asarray(wrong.f)[500:1000] - f0)) > 0.3


# ------------------------------------------------------------------------------- numerics


def test_float32_close_to_float64():
    # m = 4, w0 = 50, f = 8 sin 2t, |y| <= 2 rad. Rounding y and the state to float32 acts like
    # measurement noise of std ~ ulp(2 rad)/sqrt(12) = 6.9e-8 rad; through the noise gain of the
    # observer (3.8e3 (rad/s^2)/rad, computed below) that is ~2.6e-4 rad/s^2 std. Tolerance:
    # max |f32 - f64| < 10 x this std (and well under 1 % of the amplitude 8). Measured: max 5.0e-4,
    # std 1.4e-4 rad/s^2 (6e-5 of the amplitude).
    dt, n = 1e-3, 3000
    y = sampled_truth(lambda t: -2 * np.sin(2 * t), dt, n)  # x(0) = 0, x'(0) = -4
    f64 = run_f(GPIObserver(4, W0, dt=dt), y)
    obs32 = GPIObserver(4, W0, dt=dt, dtype=jnp.float32)
    f32 = run_f(obs32, y, dtype=jnp.float32)
    assert f32.dtype == np.float32
    bound = 10 * noise_gain(obs32) * np.spacing(np.float32(2.0)) / math.sqrt(12)
    assert bound < 5e-3
    assert np.max(np.abs(f32[500:] - f64[500:])) < bound


def test_naive_float32_is_much_worse():
    # Optional contrast for the test above: the same zoh design run naively in float32, physical
    # coordinates and x1_hat stored as an absolute angle, loses a 2 rad angle's ulp (2.4e-7 rad) at
    # every step in the state itself; measured max error 0.013 rad/s^2 against 5e-4 for the library.
    dt, n = 1e-3, 3000
    y = sampled_truth(lambda t: -2 * np.sin(2 * t), dt, n)
    obs = GPIObserver(4, W0, dt=dt)
    f64 = run_f(obs, y)
    phi, _, L = (jnp.asarray(a, jnp.float32) for a in discrete_matrices(obs))

    def body(x, yk):
        p = phi @ x
        x = p + L * (yk - p[0])
        return x, x[2]

    y32 = jnp.asarray(y, jnp.float32)
    _, fn = jax.jit(lambda y: jax.lax.scan(body, jnp.zeros(6, jnp.float32).at[0].set(y[0]), y[1:]))(
        y32
    )
    f32 = run_f(GPIObserver(4, W0, dt=dt, dtype=jnp.float32), y, dtype=jnp.float32)
    naive_err = np.max(np.abs(np.asarray(fn)[500:] - f64[501:]))
    assert naive_err > 10 * np.max(np.abs(f32[500:] - f64[500:]))


def test_jit_equals_eager_and_vmap_equals_loop():
    obs = GPIObserver(4, W0, dt=1e-3)
    s = obs.init(0.1)
    eager = obs.step(s, 0.1001, 0.2, 1500.0)
    jitted = eqx.filter_jit(obs.step)(s, 0.1001, 0.2, 1500.0)
    np.testing.assert_allclose(jitted, eager, rtol=1e-14)
    jitted = jax.jit(lambda *a: obs.step(*a))(s, 0.1001, 0.2, 1500.0)
    np.testing.assert_allclose(jitted, eager, rtol=1e-14)
    rng = np.random.default_rng(1)
    batch, n = 5, 200
    y = jnp.asarray(np.cumsum(rng.normal(0, 1e-3, (batch, n + 1)), axis=1))
    u = jnp.asarray(rng.normal(0, 1.0, (batch, n)))
    b = jnp.asarray(rng.uniform(500, 2000, (batch, n)))
    vm = jax.vmap(run, in_axes=(None, 0, 0, 0))(obs, y, u, b)
    for i in range(batch):
        one = run(obs, y[i], u[i], b[i])
        np.testing.assert_allclose(vm.f[i], one.f, rtol=1e-12, atol=1e-9)
    # Leading batch axes also work directly.
    s = obs.step(obs.init(y[:, 0]), y[:, 1], u[:, 0], b[:, 0])
    np.testing.assert_allclose(obs.estimate(s).f, vm.f[:, 1], rtol=1e-12)


def test_init_avoids_peaking():
    # [N] sec. 4: x1_hat = y0 avoids the peaking of a zero start.
    obs = GPIObserver(4, W0, dt=1e-3)
    s = obs.init(1.0)
    est = obs.estimate(s)
    assert float(est.x1) == 1.0 and float(est.x2) == 0.0 and float(est.f) == 0.0
    y = np.full(300, 1.0)
    good = run_f(obs, y)
    zero = np.asarray(run(obs, jnp.asarray(np.r_[0.0, y[1:]]), jnp.zeros(299), jnp.ones(299)).f)
    assert np.max(np.abs(good)) < 1e-9 < 1e3 < np.max(np.abs(zero))


# ----------------------------------------------------------------------------- validation


@pytest.mark.parametrize("m", [0, -1, 2.5, True, "4"])
def test_bad_extended_states(m):
    with pytest.raises(ConfigError, match="extended_states.*integer >= 1"):
        GPIObserver(m)


@pytest.mark.parametrize("m", [12, 18])
def test_high_order_zoh_designs_decay(m):
    # independent check: the error map (I - K C) Phi iterated 60 (m + 2) / (w0 dt) samples must
    # have shrunk an initial error far below 1 (exact result for a stable design: the error
    # decays like exp(-w0 t) times a polynomial of degree m + 1)
    obs = GPIObserver(m, bandwidth=50.0, dt=1e-3)
    phi, gain = np.asarray(obs._phi), np.asarray(obs._gain)
    a = phi - np.outer(gain, phi[0])
    steps = int(60 * (m + 2) / (50.0 * 1e-3))
    assert np.max(np.abs(np.linalg.matrix_power(a, steps))) < 1e-100


@pytest.mark.parametrize("m", [20, 40])
def test_too_high_an_order_is_refused(m):
    # from m = 20 on, the float64 ZOH design's error grows (n = m + 2 >= 22: 22! > 2^63 too,
    # which used to crash the design with a numpy casting error)
    with pytest.raises(ObserverDesignError, match=r"extended_states: .*use extended_states <= 18"):
        GPIObserver(m, bandwidth=50.0, dt=1e-3)


@pytest.mark.parametrize("name", ["bandwidth", "dt"])
@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), float("inf")])
def test_non_positive_bandwidth_and_dt(name, value):
    with pytest.raises(ConfigError, match=f"{name}: got .*positive"):
        GPIObserver(**{name: value})


@pytest.mark.parametrize("gains", [[1.0, 2.0, 3.0], [1.0] * 7, ["a"] * 6, [1.0] * 5 + [np.nan]])
def test_wrong_gains_length(gains):
    with pytest.raises(ConfigError, match=r"gains: got .*expected 6 finite numbers"):
        GPIObserver(4, gains=gains)


def test_bad_discretization():
    with pytest.raises(ConfigError, match="discretization: got 'tustin'.*'zoh', 'euler'"):
        GPIObserver(discretization="tustin")


def test_bad_dtype():
    with pytest.raises(ConfigError, match="dtype.*floating"):
        GPIObserver(dtype=jnp.int32)


def test_nonlinear_eso_unstable_euler():
    # Linear core s^3 + 3w s^2 + 3w^2/sqrt(delta) s + w^3/delta^0.75 under forward Euler at dt = 0.02.
    with pytest.raises(ObserverDesignError, match="nonlinear ESO is unstable"):
        NonlinearESO(W0, dt=0.02)


def test_nonlinear_eso_bad_delta():
    with pytest.raises(ConfigError, match="delta: got 0.0"):
        NonlinearESO(delta=0.0)


# ----------------------------------------------------------------------------- nonlinear ESO


@pytest.mark.parametrize("at_rest", [True, False])
def test_nonlinear_eso_tracks_constant_disturbance(at_rest):
    # Han (2009), "From PID to active disturbance rejection control": the fal-ESO converges for a
    # bounded, slowly varying f. Sanity check: at rest (b u = -f) the equilibrium e = 0, z = f is
    # exact; accelerating (u = 0) the discrete fixed point is also z = f (measured error 1e-10).
    dt, n, f0 = 1e-3, 3000, 5.0
    bu = np.full(n, -f0) if at_rest else None
    y = sampled_truth(lambda t: f0 * t**2 / 2, dt, n, bu)
    z = run_f(NonlinearESO(W0, dt=dt), y, bu)
    np.testing.assert_allclose(z[-200:], f0, rtol=1e-6)


def test_plain_jax_jit_of_bound_methods():
    # Source: identity hashing of AbstractObserver; jax.jit(obs.step) must equal the eager step.
    obs = GPIObserver(extended_states=4, bandwidth=50.0, dt=1e-3)
    s0 = obs.init(0.1)
    eager = obs.step(s0, 0.12, 0.3, 250.0)
    jitted = jax.jit(obs.step)(s0, 0.12, 0.3, 250.0)
    np.testing.assert_array_equal(np.asarray(jitted), np.asarray(eager))
    np.testing.assert_array_equal(
        np.asarray(jax.jit(obs.estimate)(eager).f), np.asarray(obs.estimate(eager).f)
    )
