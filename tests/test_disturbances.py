"""Disturbance signals, vector disturbances, wind (gust, Dryden), drag, configuration, validation."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import morphquad  # noqa: F401  (float64: tests/conftest.py)
from morphquad.disturbances import (
    ChannelDisturbance,
    Constant,
    DrydenTurbulence,
    ForceTorque,
    Gust,
    Ramp,
    Sine,
    Square,
    Step,
    Sum,
    Wind,
    Window,
    Zero,
    drag_force,
    dryden_series,
    signal_from_config,
    wind_from_config,
    wind_series,
)
from morphquad.errors import ConfigError


def test_sine_hand_values():
    # exact: 8 sin(2 pi/4) = 8 sin(pi/2) = 8 (the paper's 8 sin(2t))
    assert Sine(8.0, 2.0)(jnp.pi / 4) == pytest.approx(8.0, rel=1e-15)
    # exact: 2 sin(pi/2 + pi/2) + 1 = 2 cos(pi/2) + 1 = 1
    assert Sine(2.0, 1.0, phase=jnp.pi / 2, offset=1.0)(jnp.pi / 2) == pytest.approx(1.0, abs=1e-15)


def test_square_levels_and_period():
    # by definition (docstring): +A on [t0 + k P, t0 + (k + duty) P), -A otherwise
    sq = Square(2.0, 4.0)
    ts = jnp.array([0.0, 1.0, 1.999, 2.0, 3.999, 4.0, 6.5, -1.0])
    np.testing.assert_array_equal(sq(ts), [2, 2, 2, -2, -2, 2, -2, -2])
    # duty 0.25, shifted by t0 = 1, levels offset +- amplitude = 3 / -1
    sq = Square(2.0, 4.0, duty=0.25, t0=1.0, offset=1.0)
    np.testing.assert_array_equal(sq(jnp.array([1.0, 1.99, 2.0, 4.99, 5.0])), [3, 3, -1, -1, 3])
    # exact: mean over one period = offset + A (2 duty - 1) = 1 + 2 (-0.5) = 0
    ts = jnp.arange(4000) * 1e-3
    assert jnp.mean(sq(ts)) == pytest.approx(0.0, abs=1e-12)


def test_step_ramp_constant_zero():
    # exact, by definition
    np.testing.assert_array_equal(Step(3.0, 1.0)(jnp.array([0.0, 0.999, 1.0, 5.0])), [0, 0, 3, 3])
    np.testing.assert_allclose(Ramp(2.0, 1.0)(jnp.array([0.0, 1.0, 2.5])), [0.0, 0.0, 3.0])
    np.testing.assert_array_equal(Constant(-1.5)(jnp.array([0.0, 9.0])), [-1.5, -1.5])
    np.testing.assert_array_equal(Zero()(jnp.array([0.0, 9.0])), [0.0, 0.0])


def test_window_is_half_open_and_sum_adds():
    # exact: window [1, 3) of a constant 2; sum with a step of 1 at t = 2
    w = Window(Constant(2.0), 1.0, 3.0)
    np.testing.assert_array_equal(w(jnp.array([0.5, 1.0, 2.9, 3.0])), [0, 2, 2, 0])
    s = Sum((w, Step(1.0, 2.0)))
    np.testing.assert_array_equal(s(jnp.array([0.5, 1.5, 2.5, 3.5])), [0, 2, 3, 1])
    # unbounded window by default
    assert Window(Constant(1.0), 1.0)(1e9) == 1.0


def test_vmap_over_amplitudes_equals_loop():
    # batched against looped: the same signal built per amplitude
    amps = jnp.array([0.5, 1.0, 8.0])
    ts = jnp.linspace(0.0, 3.0, 7)
    batched = jax.vmap(lambda a: Square(a, 1.5, t0=0.2)(ts) + Sine(a, 2.0)(ts))(amps)
    looped = np.stack([Square(float(a), 1.5, t0=0.2)(ts) + Sine(float(a), 2.0)(ts) for a in amps])
    np.testing.assert_allclose(batched, looped, rtol=1e-15)
    # a batched field broadcasts the same way, and a module with batched fields vmaps
    np.testing.assert_allclose(Sine(amps, 2.0)(0.7), [Sine(float(a), 2.0)(0.7) for a in amps])
    stacked = Sine(amps, jnp.full(3, 2.0), jnp.zeros(3), jnp.zeros(3))
    np.testing.assert_allclose(jax.vmap(lambda s: s(0.7))(stacked), Sine(amps, 2.0)(0.7))


def test_signals_jit():
    # jitted against eager
    s = Sum((Sine(8.0, 2.0), Window(Square(2.0, 4.0), 1.0, 9.0)))
    f = jax.jit(lambda sig, t: sig(t))
    np.testing.assert_allclose(f(s, 2.3), s(2.3), rtol=1e-15)


def test_channel_disturbance():
    # exact: roll 8 sin(2t) at pi/4 = 8, pitch square = +2, yaw zero
    d = ChannelDisturbance(roll=Sine(8.0, 2.0), pitch=Square(2.0, 4.0))
    np.testing.assert_allclose(d(jnp.pi / 4), [8.0, 2.0, 0.0], rtol=1e-15)
    assert jax.vmap(d)(jnp.linspace(0, 1, 5)).shape == (5, 3)
    assert d(jnp.linspace(0, 1, 5)).shape == (5, 3)


def test_force_torque():
    # exact: constant force along z (world), torque step on x
    ft = ForceTorque((Zero(), Zero(), Constant(1.5)), (Step(0.1, 1.0), Zero(), Zero()), "world")
    f, tq = ft(2.0)
    np.testing.assert_array_equal(f, [0, 0, 1.5])
    np.testing.assert_array_equal(tq, [0.1, 0, 0])
    assert ft.frame == "world"
    assert ForceTorque()(0.0)[0].shape == (3,)


def test_gust_peak_and_support():
    # exact: 1-cosine, A/2 (1 - cos(pi)) = A at mid-window; 0 at the start and outside
    g = Gust([3.0, 0.0, -1.0], t0=2.0, duration=4.0)
    np.testing.assert_allclose(g(4.0), [3.0, 0.0, -1.0], rtol=1e-15)
    np.testing.assert_allclose(g(3.0), [1.5, 0.0, -0.5], rtol=1e-14)  # quarter: A/2
    np.testing.assert_array_equal(g(jnp.array([1.9, 2.0, 6.0, 7.0])), np.zeros((4, 3)))
    w = Wind([1.0, 2.0, 0.0], gust=g)
    np.testing.assert_allclose(w(4.0), [4.0, 2.0, -1.0], rtol=1e-15)


# --- Dryden turbulence --------------------------------------------------------------------------------

SIGMA = np.array([1.0, 2.0, 3.0])
L = np.array([5.0, 5.0, 10.0])
V = 10.0  # T = L / V = 0.5, 0.5, 1.0 s
DT, N = 0.05, 400_000  # duration D = 20000 s = 40000 T_u
_series = dryden_series  # compiled inside, once per n_steps


@pytest.fixture(scope="module")
def turb():
    return np.asarray(_series(DrydenTurbulence(SIGMA, L, V), jax.random.key(0), DT, N))


def _acf(x, lag):
    x = x - x.mean()
    return np.mean(x[:-lag] * x[lag:]) / np.var(x)


def test_dryden_variance(turb):
    # Statistics: for a process with correlation time T the sample variance over D has relative
    # standard deviation sqrt(2 int rho^2 / D): sqrt(2 T_u / D) = 0.0071 for u (exponential rho),
    # sqrt(1.25 T / D) <= 0.0079 for v, w. A 5-sigma tolerance of 4 % leaves no flaky failures.
    np.testing.assert_allclose(turb.std(axis=0) ** 2, SIGMA**2, rtol=0.04)
    # the mean: std sigma sqrt(2 T / D) <= 0.01 sigma; 5 sigma
    np.testing.assert_allclose(turb.mean(axis=0) / SIGMA, 0.0, atol=0.05)


def test_dryden_autocorrelation(turb):
    # exact: rho_u(L_u / V) = exp(-1) (first-order filter); rho_v(L_v / V) = (1 - 1/2) exp(-1).
    # Bartlett: for an AR(1) with phi = exp(-dt/T), k = T/dt lags, var(r_k) ~ ((1 + phi^2)(1 -
    # phi^2k)/(1 - phi^2) - 2k phi^2k) / N = 1.5e-5, std 0.004; tolerance 0.02 (5 sigma)
    k = round(0.5 / DT)
    assert _acf(turb[:, 0], k) == pytest.approx(math.exp(-1.0), abs=0.02)
    assert _acf(turb[:, 1], k) == pytest.approx(0.5 * math.exp(-1.0), abs=0.02)
    assert _acf(turb[:, 2], 2 * k) == pytest.approx(0.5 * math.exp(-1.0), abs=0.02)
    # the second-order filter is smoother at short lags than the first-order one (1 - O(tau^2) vs
    # 1 - tau/T): rho_v(dt) = (1 - r/2) e^-r = 0.9953 > rho_u(dt) = e^-r = 0.905 for r = 0.1
    assert _acf(turb[:, 1], 1) == pytest.approx((1 - 0.05) * math.exp(-0.1), abs=0.01)
    assert _acf(turb[:, 0], 1) == pytest.approx(math.exp(-0.1), abs=0.01)


def test_dryden_coarse_sample_time_is_exact_too():
    # the exact discretisation holds for dt > T/2 (other covariance branch): dt = 0.4 s, T_v = 0.5 s,
    # D = 160000 s: relative std of the variance sqrt(1.25 T / D) = 0.002; tolerance 2 % (10 sigma)
    y = np.asarray(_series(DrydenTurbulence(SIGMA, L, V), jax.random.key(1), 0.4, N))
    np.testing.assert_allclose(y.std(axis=0) ** 2, SIGMA**2, rtol=0.02)
    # exact lag-1 correlation of v at r = dt/T = 0.8: (1 - 0.4) exp(-0.8) = 0.2696; std ~ 0.002
    assert _acf(y[:, 1], 1) == pytest.approx(0.6 * math.exp(-0.8), abs=0.01)


def test_wind_series_mean_gust_and_axes():
    # exact: no turbulence -> the deterministic wind at t_k = k dt
    w = Wind([0.0, 5.0, 0.0], gust=Gust([1.0, 0.0, 0.0], 0.1, 0.2))
    s = wind_series(w, jax.random.key(0), 0.01, 50)
    # (rtol 1e-12: the compiled series fuses operations differently, rounding-level differences)
    np.testing.assert_allclose(s, w(jnp.arange(50) * 0.01), rtol=1e-12, atol=1e-15)
    # exact: turbulence only along u, mean wind due east -> turbulence only on the east axis
    w = Wind([0.0, 5.0, 0.0], turbulence=DrydenTurbulence([1.0, 0.0, 0.0], L, V))
    s = wind_series(w, jax.random.key(0), 0.01, 50)
    np.testing.assert_allclose(s[:, [0, 2]], 0.0, atol=1e-15)
    assert np.std(s[:, 1]) > 0.0


def test_drag_opposes_relative_velocity():
    # exact: F = -k v elementwise, so F . v = -sum k v^2 < 0 for any nonzero v
    v = np.random.default_rng(0).normal(size=(100, 3))
    f = drag_force(v)
    assert np.all(np.sum(f * v, axis=-1) < 0)
    assert np.all(np.sign(f) == -np.sign(v))
    np.testing.assert_allclose(drag_force(v, [1.0, 2.0, 3.0]), -v * [1.0, 2.0, 3.0], rtol=1e-15)


# --- configuration ----------------------------------------------------------------------------------


def test_signal_from_config_kinds():
    # the same values as the hand-built signals
    ts = jnp.linspace(0.0, 10.0, 41)
    cases = [
        ({"kind": "sine", "amplitude": 8.0, "frequency": 2.0}, Sine(8.0, 2.0)),
        ({"kind": "sine", "amplitude": 1, "frequency_hz": 0.5}, Sine(1.0, math.pi)),
        ({"kind": "square", "amplitude": 2.0, "period": 4.0}, Square(2.0, 4.0)),
        ({"kind": "step", "amplitude": 3.0, "t0": 2.0}, Step(3.0, 2.0)),
        ({"kind": "ramp", "slope": 0.5}, Ramp(0.5)),
        ({"kind": "constant", "value": 1.0}, Constant(1.0)),
        ({"kind": "zero"}, Zero()),
        (
            {"kind": "sum", "terms": [{"kind": "constant", "value": 1.0}, {"kind": "zero"}]},
            Sum((Constant(1.0), Zero())),
        ),
        (
            {"kind": "sine", "amplitude": 8.0, "frequency": 2.0, "window": [1.0, 3.0]},
            Window(Sine(8.0, 2.0), 1.0, 3.0),
        ),
        (
            {"kind": "step", "amplitude": 1.0, "window": [5.0, math.inf]},
            Window(Step(1.0), 5.0),
        ),
    ]
    for cfg, expected in cases:
        np.testing.assert_allclose(signal_from_config(cfg)(ts), expected(ts), rtol=1e-15)


SINE = {"kind": "sine", "amplitude": 8.0, "frequency": 2.0}


@pytest.mark.parametrize(
    ("cfg", "match"),
    [
        ({**SINE, "amplitud": 1.0}, r"disturbance\.amplitud.*did you mean 'amplitude'"),
        ({"kind": "sine", "frequency": 2.0}, r"disturbance\.amplitude.*add 'amplitude'"),
        ({"amplitude": 1.0}, r"disturbance\.kind: got None.*add a 'kind' key"),
        ({"kind": "triangle"}, r"disturbance\.kind: got 'triangle', expected one of sine"),
        ({"kind": "sine", "amplitude": 8.0}, r"disturbance\.frequency.*one frequency"),
        ({**SINE, "frequency_hz": 1.0}, r"disturbance\.frequency: got \['frequency', 'freq"),
        ({**SINE, "amplitude": "8"}, r"disturbance\.amplitude: got '8', expected a number"),
        ({**SINE, "amplitude": True}, r"disturbance\.amplitude: got True"),
        ({**SINE, "frequency": math.nan}, r"disturbance\.frequency: got nan, expected finite"),
        ({"kind": "square", "amplitude": 2.0, "period": 0.0}, r"disturbance\.period.*> 0"),
        ({"kind": "square", "amplitude": 2, "period": 4, "duty": 1.5}, r"\.duty.*in \[0, 1\]"),
        ({"kind": "step", "amplitude": math.inf}, r"disturbance\.amplitude: got inf"),
        ({**SINE, "window": [3.0, 1.0]}, r"disturbance\.window: got 1\.0, expected a time >"),
        ({**SINE, "window": [1.0]}, r"disturbance\.window.*\[t_start, t_end\]"),
        ({"kind": "sum", "terms": []}, r"disturbance\.terms.*non-empty list"),
        ({"kind": "sum", "terms": [{"kind": "zero", "x": 1}]}, r"disturbance\.terms\[0\]\.x"),
        ("sine", r"disturbance\.kind"),
    ],
)
def test_signal_config_errors(cfg, match):
    with pytest.raises(ConfigError, match=match):
        signal_from_config(cfg)


def test_wind_from_config():
    # the same values as the hand-built wind
    cfg = {
        "mean_w": [1.0, 2.0, 0.0],
        "gust": {"amplitude_w": [3.0, 0.0, 0.0], "t0": 1.0, "duration": 2.0},
        "turbulence": {"airspeed": 10.0, "sigma": [1.0, 1.0, 0.5], "length_scale": [200, 200, 50]},
    }
    w = wind_from_config(cfg)
    np.testing.assert_allclose(w(2.0), [4.0, 2.0, 0.0], rtol=1e-15)
    np.testing.assert_allclose(w.turbulence.length_scale, [200.0, 200.0, 50.0])
    assert wind_from_config({}).gust is None


TURB = {"airspeed": 10.0, "sigma": [1.0, 1.0, 1.0], "length_scale": [5.0, 5.0, 5.0]}


@pytest.mark.parametrize(
    ("cfg", "match"),
    [
        ({"mean": [1, 0, 0]}, r"wind\.mean.*did you mean 'mean_w'"),
        ({"mean_w": [1, 0]}, r"wind\.mean_w.*3-vector"),
        ({"gust": {"amplitude_w": [1, 0, 0], "t0": 0.0}}, r"wind\.gust\.duration.*add 'duration'"),
        ({"gust": {"amplitude_w": [1, 0, 0], "t0": 0, "duration": -1}}, r"gust\.duration.*> 0"),
        ({"turbulence": {**TURB, "airspeed": 0.0}}, r"wind\.turbulence\.airspeed.*> 0"),
        ({"turbulence": {**TURB, "sigma": [1, -1, 1]}}, r"turbulence\.sigma.*>= 0"),
        ({"turbulence": {**TURB, "length_scale": [5, 0, 5]}}, r"turbulence\.length_scale.*> 0"),
        ({"turbulence": {**TURB, "V": 1}}, r"wind\.turbulence\.V"),
    ],
)
def test_wind_config_errors(cfg, match):
    with pytest.raises(ConfigError, match=match):
        wind_from_config(cfg)


# --- validation at construction ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: Sine(np.nan, 2.0), r"Sine\.amplitude.*finite"),
        (lambda: Square(1.0, -1.0), r"Square\.period: got -1\.0, expected finite values > 0"),
        (lambda: Square(1.0, 1.0, duty=-0.1), r"Square\.duty.*\[0, 1\]"),
        (lambda: Step(1.0, np.inf), r"Step\.t0.*finite"),
        (lambda: Ramp(np.nan), r"Ramp\.slope.*finite"),
        (lambda: Constant(np.inf), r"Constant\.value.*finite"),
        (lambda: Window(Zero(), 2.0, 1.0), r"Window\.t_end: got 1\.0"),
        (lambda: Window(1.0, 0.0, 1.0), r"Window\.signal.*AbstractSignal"),
        (lambda: Sum(()), r"Sum\.signals.*at least one"),
        (lambda: Sum((Zero(), 2.0)), r"Sum\.signals\[1\].*AbstractSignal"),
        (lambda: ChannelDisturbance(roll=8.0), r"ChannelDisturbance\.roll.*AbstractSignal"),
        (lambda: ForceTorque((Zero(), Zero())), r"ForceTorque\.force.*3 signals"),
        (lambda: ForceTorque(frame="inertial"), r"ForceTorque\.frame.*'body' or 'world'"),
        (lambda: Gust([1.0, 0.0], 0.0, 1.0), r"Gust\.amplitude_w.*3-vector"),
        (lambda: Gust([1.0, 0.0, 0.0], 0.0, 0.0), r"Gust\.duration.*> 0"),
        (lambda: DrydenTurbulence([1, -1, 1], L, V), r"DrydenTurbulence\.sigma.*>= 0"),
        (lambda: DrydenTurbulence(SIGMA, [1, 1, 0], V), r"DrydenTurbulence\.length_scale.*> 0"),
        (lambda: DrydenTurbulence(SIGMA, L, 0.0), r"DrydenTurbulence\.airspeed.*> 0"),
        (lambda: Wind([0.0, 0.0]), r"Wind\.mean_w.*3-vector"),
        (lambda: Wind(gust=1.0), r"Wind\.gust.*a Gust or None"),
        (lambda: Wind(turbulence=1.0), r"Wind\.turbulence.*DrydenTurbulence or None"),
        (lambda: drag_force(np.ones(3), [1.0, -1.0, 1.0]), r"drag_coeffs.*>= 0"),
        (
            lambda: dryden_series(DrydenTurbulence(SIGMA, L, V), jax.random.key(0), 0.1, 0),
            r"n_steps: got 0",
        ),
        (
            lambda: dryden_series(DrydenTurbulence(SIGMA, L, V), jax.random.key(0), 0.0, 10),
            r"dt: got 0\.0, expected a sample time > 0",
        ),
    ],
)
def test_construction_errors(build, match):
    with pytest.raises(ConfigError, match=match):
        build()
