"""Metrics against hand-computed signals and an independent step-response computation (scipy)."""

import jax
import numpy as np
import pytest
import scipy.signal

import morphquad  # noqa: F401  (float64: tests/conftest.py)
from morphquad import metrics as mt

T_END = 10.0
t = np.linspace(0.0, T_END, 10001)  # dt = 1 ms
DT = t[1] - t[0]


def test_rmse_of_constant_is_the_constant():
    # exact: sqrt(int 2^2 dt / T) = 2; the trapezoid rule is exact for constants
    assert mt.rmse(t, np.full_like(t, 2.0)) == pytest.approx(2.0, rel=1e-14)


def test_rmse_of_sine_over_full_periods():
    # exact: mean of sin^2 over whole periods is 1/2; the uniform trapezoid rule of a trigonometric
    # polynomial over whole periods is exact (discrete orthogonality), so only rounding remains
    err = np.sin(2 * np.pi * t)  # 10 full periods
    assert mt.rmse(t, err) == pytest.approx(1 / np.sqrt(2), rel=1e-12)


def test_rmse_t_from_and_nonuniform_time():
    # exact: e = 0 before 5 s, 3 after; RMS over [5, 10] is 3. Non-uniform grid, same answer
    tn = np.sort(np.concatenate([[0.0, 10.0], np.random.default_rng(0).uniform(0, 10, 500)]))
    err = np.where(tn >= 5.0, 3.0, 0.0)
    assert mt.rmse(tn, err, t_from=5.0) == pytest.approx(3.0, rel=1e-14)


def test_rmse_batched_over_leading_axes():
    # exact: rows are constants 1, 2, 3
    err = np.arange(1.0, 4.0)[:, None] * np.ones_like(t)
    np.testing.assert_allclose(mt.rmse(t, err), [1.0, 2.0, 3.0], rtol=1e-14)
    assert mt.rmse(t, err[None]).shape == (1, 3)


def test_iae_of_abs_t():
    # exact: int_{-1}^{1} |t| dt = 1; grid contains 0, so the trapezoid rule is exact (piecewise linear)
    ts = np.linspace(-1.0, 1.0, 2001)
    assert mt.iae(ts, ts) == pytest.approx(1.0, rel=1e-12)


def test_iae_of_exponential():
    # exact: int_0^10 exp(-t) dt = 1 - exp(-10); trapezoid error ~ dt^2/12 * (1 - e^-10) ~ 1e-7
    assert mt.iae(t, np.exp(-t)) == pytest.approx(1 - np.exp(-10.0), rel=1e-6)


def test_peak_error_and_window():
    # exact: |err| peaks at 3 at t = 2; after t = 5 the peak is 1
    err = np.where(t < 5.0, -3.0 * np.exp(-((t - 2.0) ** 2)), 0.0) + np.where(t >= 5, 1.0, 0.0)
    assert mt.peak_error(t, err) == pytest.approx(3.0, rel=1e-12)
    assert mt.peak_error(t, err, t_from=5.0) == pytest.approx(1.0)
    assert np.isnan(mt.peak_error(t, err, t_from=11.0))


def test_settling_time_first_order():
    # exact: |1 - exp(-t/tau) - 1| <= 0.02 for t >= tau ln 50; the crossing is interpolated linearly
    # between samples, so the error is second order in dt: allow a tenth of a sample
    tau = 0.5
    y = 1.0 - np.exp(-t / tau)
    ts = mt.settling_time(t, y, final=1.0)
    assert ts == pytest.approx(tau * np.log(50.0), abs=0.1 * DT)


def test_settling_time_absolute_band_ref_change_and_batch():
    tau = np.array([0.5, 1.0])[:, None]
    y = 1.0 - np.exp(-t / tau)
    # exact: absolute band 0.05 -> exp(-t/tau) = 0.05 -> t = tau ln 20
    np.testing.assert_allclose(
        mt.settling_time(t, y, final=1.0, abs_band=0.05), tau[:, 0] * np.log(20.0), atol=0.1 * DT
    )
    # exact: step size given as 2 -> band 0.04 -> t = tau ln 25
    np.testing.assert_allclose(
        mt.settling_time(t, y, final=1.0, ref_change=2.0), tau[:, 0] * np.log(25.0), atol=0.1 * DT
    )


def test_settling_time_never_settles_is_nan_and_always_settled_is_t0():
    # by definition: a sine about 0 never stays within 2 % of the unit step; a constant is settled
    assert np.isnan(mt.settling_time(t, np.sin(t) + 1.0, final=1.0, ref_change=1.0))
    assert mt.settling_time(t, np.ones_like(t), final=1.0, ref_change=1.0) == t[0]


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
def test_overshoot_second_order(zeta):
    # independent computation: scipy's step response of wn^2 / (s^2 + 2 zeta wn s + wn^2); analytic
    # overshoot exp(-zeta pi / sqrt(1 - zeta^2)). The sampled peak is within O(dt^2) of the true peak
    wn = 2.0
    ts = np.linspace(0, 10, 20001)
    _, y = scipy.signal.step(([wn**2], [1.0, 2 * zeta * wn, wn**2]), T=ts)
    expected = np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2))
    assert mt.overshoot(ts, y, 0.0, 1.0) == pytest.approx(expected, rel=1e-5)
    # step down: mirrored response has the same overshoot
    assert mt.overshoot(ts, 1.0 - y, 1.0, 0.0) == pytest.approx(expected, rel=1e-5)


def test_overshoot_monotone_response_is_zero():
    # exact: 1 - exp(-t) never exceeds 1
    assert mt.overshoot(t, 1 - np.exp(-t), 0.0, 1.0) == 0.0


def test_oscillation_amplitude():
    # exact: 0.3 sin(5 t) + 2 over many periods has half peak-to-peak 0.3 (sampled to O(dt^2))
    err = 0.3 * np.sin(5.0 * t) + 2.0 + np.where(t < 1.0, 10.0, 0.0)
    assert mt.oscillation_amplitude(t, err, t_from=1.0) == pytest.approx(0.3, rel=1e-5)


def test_estimation_lag_recovers_a_shift():
    # exact: est(t) = true(t - 0.1); grid resolution 0.5/250 = 2 ms
    true = np.sin(1.3 * t) + 0.5 * np.sin(3.1 * t + 0.4)
    est = np.sin(1.3 * (t - 0.1)) + 0.5 * np.sin(3.1 * (t - 0.1) + 0.4)
    lag = mt.estimation_lag(t, true, est, max_lag=0.5, num_lags=251)
    assert lag == pytest.approx(0.1, abs=0.5 * 0.5 / 250)


def test_estimation_lag_batched_and_lead_jitted():
    true = np.sin(2.0 * t)
    est = np.stack([np.sin(2.0 * (t - 0.05)), np.sin(2.0 * (t + 0.08))])
    f = jax.jit(lambda a, b: mt.estimation_lag(t, a, b, max_lag=0.2, num_lags=401, min_lag=-0.2))
    np.testing.assert_allclose(f(true[None], est), [0.05, -0.08], atol=0.5 * 0.4 / 400)


def test_estimation_error_is_rmse_of_difference():
    # exact: constant offset 0.25 between estimate and truth
    true = np.sin(t)
    assert mt.estimation_error(t, true, true + 0.25) == pytest.approx(0.25, rel=1e-13)


def test_control_effort():
    # exact: int_0^10 (3)^2 dt = 90 and int_0^10 t^2 dt = 1000/3 (trapezoid error dt^2 T / 6 ~ 2e-6)
    assert mt.control_effort(t, np.full_like(t, 3.0)) == pytest.approx(90.0, rel=1e-13)
    assert mt.control_effort(t, t) == pytest.approx(1000 / 3, rel=1e-8)


def test_time_in_saturation():
    # exact: flags true on [2, 5) and [7, 8) -> 4 s (each flag held until the next sample)
    flags = ((t >= 2.0 - DT / 2) & (t < 5.0 - DT / 2)) | ((t >= 7.0 - DT / 2) & (t < 8.0 - DT / 2))
    assert mt.time_in_saturation(t, flags) == pytest.approx(4.0, rel=1e-9)
    # non-uniform: flags [T, F, T, T] on t = [0, 1, 3, 6] -> 1 + 3 = 4 (last sample counts nothing)
    assert mt.time_in_saturation(np.array([0.0, 1.0, 3.0, 6.0]), [1, 0, 1, 1]) == 4.0
