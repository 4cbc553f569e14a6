"""Arm-angle schedules: exact values, derivatives, durations, configuration and validation."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import morphquad  # noqa: F401  (float64: tests/conftest.py)
from morphquad.errors import ConfigError
from morphquad.morphing import (
    Hold,
    LinearRamp,
    QuinticRamp,
    ServoStep,
    paper_schedule,
    schedule_from_config,
)

X_DEG = [45.0, 45.0, 45.0, 45.0]
H_DEG = [0.0, 90.0, 0.0, 90.0]
X = np.deg2rad(X_DEG)
H = np.deg2rad(H_DEG)


def schedules():
    return [
        Hold(X),
        LinearRamp(X, H, 7.0, 8.0),
        QuinticRamp(X, H, 7.0, 8.0),
        ServoStep(X, H, 7.0, np.deg2rad(45.0)),
    ]


@pytest.mark.parametrize("sched", schedules(), ids=lambda s: type(s).__name__)
def test_contract_shape_jit_vmap(sched):
    # contract: (4,) float angles; jit and vmap over t agree with the eager loop
    ts = jnp.array([0.0, 7.0, 7.5, 8.0, 9.0])
    out = jax.vmap(sched)(ts)
    assert out.shape == (5, 4) and out.dtype == jnp.float64
    looped = np.stack([sched(ti) for ti in ts])
    np.testing.assert_allclose(out, looped, rtol=0, atol=0)
    np.testing.assert_allclose(jax.jit(lambda s, ti: s(ti))(sched, 7.5), sched(7.5), atol=1e-15)
    assert jax.vmap(sched.rate)(ts).shape == (5, 4)


@pytest.mark.parametrize("sched", schedules(), ids=lambda s: type(s).__name__)
def test_rate_matches_central_differences(sched):
    # independent: central differences, h = 1e-6 s, away from corners; error O(h^2 theta''') ~ 1e-10
    h = 1e-6
    for ti in (3.0, 7.3, 7.5, 7.9, 8.7, 12.0):
        fd = (sched(ti + h) - sched(ti - h)) / (2 * h)
        np.testing.assert_allclose(sched.rate(ti), fd, atol=1e-7)


def test_hold():
    # exact: constant
    np.testing.assert_array_equal(Hold(X)(123.0), X)
    np.testing.assert_array_equal(Hold(X).rate(1.0), np.zeros(4))
    np.testing.assert_allclose(Hold.from_deg(X_DEG).angles, X, rtol=1e-15)


def test_linear_ramp_boundaries_and_midpoint():
    # exact: paper Fig. 3, 45 deg -> 0/90 deg between 7 and 8 s; midpoint = average
    s = paper_schedule()
    np.testing.assert_allclose(s(0.0), X, rtol=1e-15)
    np.testing.assert_allclose(s(7.0), X, rtol=1e-15)
    np.testing.assert_allclose(s(7.5), (X + H) / 2, rtol=1e-15)
    np.testing.assert_allclose(s(8.0), H, atol=1e-15)
    np.testing.assert_allclose(s(20.0), H, atol=1e-15)
    # exact: rate (end - start)/(t1 - t0) = -+pi/4 rad/s inside, 0 outside; right derivative at corners
    np.testing.assert_allclose(s.rate(7.5), (H - X) / 1.0, rtol=1e-15)
    np.testing.assert_allclose(s.rate(7.0), (H - X) / 1.0, rtol=1e-15)
    np.testing.assert_array_equal(s.rate(8.0), np.zeros(4))
    np.testing.assert_array_equal(s.rate(6.0), np.zeros(4))


def test_quintic_values():
    # exact: p(0) = 0, p(1/2) = 1/2 by symmetry, p(1) = 1; p(1/4) = 10/64 - 15/256 + 6/1024 = 0.103515625
    q = QuinticRamp(X, H, 7.0, 8.0)
    np.testing.assert_allclose(q(7.0), X, rtol=1e-15)
    np.testing.assert_allclose(q(7.5), (X + H) / 2, rtol=1e-15)
    np.testing.assert_allclose(q(8.0), H, atol=1e-15)
    np.testing.assert_allclose(q(7.25), X + (H - X) * 0.103515625, rtol=1e-14)
    # exact: peak rate 15/8 |delta| / (t1 - t0) at mid-motion
    np.testing.assert_allclose(q.rate(7.5), 1.875 * (H - X), rtol=1e-14)


@pytest.mark.parametrize("t_end", [7.0, 8.0])
def test_quintic_zero_velocity_and_acceleration_at_ends(t_end):
    # exact: p'(0) = p'(1) = p''(0) = p''(1) = 0, checked through autodiff (jax.grad of each arm)
    q = QuinticRamp(X, H, 7.0, 8.0)
    speed = jax.jit(jax.grad(lambda t: jnp.sum(q(t) * jnp.arange(1.0, 5.0))))
    assert speed(t_end) == pytest.approx(0.0, abs=1e-12)
    assert jax.jit(jax.grad(speed))(t_end) == pytest.approx(0.0, abs=1e-12)
    # and the same at the interior point: nonzero, so the check above is not vacuous
    assert abs(speed(7.5)) > 1.0


def test_servo_step_duration_and_profile():
    # exact: each arm needs |delta| / rate: 45 deg at 45 deg/s = 1 s; arm 4 moves 90 deg -> 2 s
    end = np.deg2rad([0.0, 90.0, 0.0, 135.0])
    s = ServoStep(X, end, 7.0, np.deg2rad(45.0))
    np.testing.assert_allclose(s.duration(), [1.0, 1.0, 1.0, 2.0], rtol=1e-15)
    np.testing.assert_allclose(s(7.0), X, rtol=1e-15)
    np.testing.assert_allclose(s(7.5), np.deg2rad([22.5, 67.5, 22.5, 67.5]), rtol=1e-14)
    np.testing.assert_allclose(s(8.0), np.deg2rad([0.0, 90.0, 0.0, 90.0]), atol=1e-15)
    np.testing.assert_allclose(s(8.5), np.deg2rad([0.0, 90.0, 0.0, 112.5]), atol=1e-14)
    np.testing.assert_allclose(s(30.0), end, atol=1e-15)
    rate = np.deg2rad(45.0)
    np.testing.assert_allclose(s.rate(8.5), [0.0, 0.0, 0.0, rate], atol=1e-15)


def test_servo_step_per_arm_rate():
    # exact: rates (10, 20, 30, 45) deg/s for 45 deg each -> 4.5, 2.25, 1.5, 1 s
    s = ServoStep.from_deg(X_DEG, H_DEG[:3] + [0.0], 0.0, np.array([10.0, 20.0, 30.0, 45.0]))
    np.testing.assert_allclose(s.duration(), [4.5, 2.25, 1.5, 1.0], rtol=1e-14)


def test_vmap_over_parameters():
    # batched against looped: a batch of end times
    t1s = jnp.array([8.0, 9.0, 11.0])
    batched = jax.vmap(lambda t1: LinearRamp(X, H, 7.0, t1)(7.5))(t1s)
    looped = np.stack([LinearRamp(X, H, 7.0, float(t1))(7.5) for t1 in t1s])
    np.testing.assert_allclose(batched, looped, rtol=1e-15)


# --- configuration ----------------------------------------------------------------------------------

BASE = {"kind": "linear", "start_deg": X_DEG, "end_deg": H_DEG, "t0": 7.0, "t1": 8.0}


@pytest.mark.parametrize(
    ("cfg", "cls"),
    [
        ({"kind": "hold", "angles_deg": X_DEG}, Hold),
        (BASE, LinearRamp),
        ({**BASE, "kind": "quintic"}, QuinticRamp),
        ({"kind": "servo_step", "start_deg": X_DEG, "end_deg": H_DEG, "t0": 7.0, "rate_deg_s": 45},
         ServoStep),
    ],
)  # fmt: skip
def test_schedule_from_config(cfg, cls):
    # exact: degrees converted to radians; the paper's schedule reaches H at 8 s
    s = schedule_from_config(cfg)
    assert type(s) is cls
    np.testing.assert_allclose(s(0.0), X, rtol=1e-15)
    if cls is not Hold:
        np.testing.assert_allclose(s(8.0), H, atol=1e-15)


def test_config_linear_equals_paper_schedule():
    # same construction through two paths
    s, p = schedule_from_config(BASE), paper_schedule()
    for ti in (6.0, 7.3, 9.0):
        np.testing.assert_array_equal(s(ti), p(ti))


@pytest.mark.parametrize(
    ("cfg", "match"),
    [
        ({**BASE, "t1s": 8.0}, r"morph\.t1s.*did you mean 't1'"),
        ({k: v for k, v in BASE.items() if k != "t1"}, r"morph\.t1.*required"),
        ({k: v for k, v in BASE.items() if k != "kind"}, r"morph\.kind.*add a 'kind' key"),
        ({**BASE, "kind": "cubic"}, r"morph\.kind: got 'cubic'"),
        ({**BASE, "t1": 7.0}, r"morph\.t1: got 7\.0, expected an end time > t0"),
        ({**BASE, "start_deg": [45, 45, 45]}, r"morph\.start_deg.*list of 4"),
        ({**BASE, "end_deg": [0, 90, 0, "a"]}, r"morph\.end_deg.*list of 4"),
        ({**BASE, "t0": "seven"}, r"morph\.t0: got 'seven', expected a finite number"),
        ({"kind": "servo_step", "start_deg": X_DEG, "end_deg": H_DEG, "t0": 7.0, "rate_deg_s": 0},
         r"morph\.rate_deg_s: got 0\.0, expected a rate > 0"),
        ([1, 2], r"morph: got \[1, 2\], expected a table"),
    ],
)  # fmt: skip
def test_config_errors(cfg, match):
    with pytest.raises(ConfigError, match=match):
        schedule_from_config(cfg)


def test_config_error_names_source_file():
    with pytest.raises(ConfigError, match=r"morph\.t1 in scen\.toml"):
        schedule_from_config({**BASE, "t1": 1.0}, source="scen.toml")


# --- validation at construction ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: Hold(np.zeros(3)), r"Hold\.angles.*shape \(4,\)"),
        (lambda: Hold([0.0, 0.0, np.nan, 0.0]), r"Hold\.angles.*finite"),
        (lambda: LinearRamp(X, H, 8.0, 7.0), r"LinearRamp\.t1: got 7\.0.*t0 = 8\.0"),
        (lambda: QuinticRamp(X, H, 7.0, 7.0), r"QuinticRamp\.t1: got 7\.0"),
        (lambda: LinearRamp(X, H[:2], 7.0, 8.0), r"LinearRamp\.end.*shape \(4,\)"),
        (lambda: LinearRamp(X, H, np.array([7.0, 7.0]), 8.0), r"LinearRamp\.t0.*scalar"),
        (lambda: LinearRamp(X, H, np.inf, 8.0), r"LinearRamp\.t0.*finite"),
        (lambda: ServoStep(X, H, 7.0, 0.0), r"ServoStep\.rate_limit.*> 0"),
        (lambda: ServoStep(X, H, 7.0, -1.0), r"ServoStep\.rate_limit.*> 0"),
        (lambda: ServoStep(X, H, 7.0, np.ones(3)), r"ServoStep\.rate_limit.*shape \(\) or \(4,\)"),
    ],
)
def test_construction_errors(build, match):
    with pytest.raises(ConfigError, match=match):
        build()


def test_servo_step_gradient_in_end_for_an_arm_that_stays_put():
    # exact: once travel has begun, a nearby end is reached, so d theta / d end = 1 for every
    # arm, including one whose end equals its start (sign(delta) * min(...) gave 0 there)
    s = ServoStep(jnp.full(4, 0.5), jnp.array([0.7, 0.3, 0.5, 0.5]), 0.0, 1.0)
    g = eqx.filter_grad(lambda m: m(1.0).sum())(s)
    np.testing.assert_allclose(np.asarray(g.end), np.ones(4), rtol=0, atol=0)
