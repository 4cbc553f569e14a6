"""Tests of morphquad.controllers: channel laws, attitude set points, single-channel closed loop.

Sources of the expected values:
- [P] He et al. 2023, Eq. 1 (``v' = g e3 - f/m R e3``, NED), Eq. 21 (the ADRC law
  ``u = (-Kp e - Kd e' - z1 + x_d'')/b``) and Eq. 23 (``e'' + Kd e' + Kp e = z~1``, z~1 = f - z1).
- [N] docs/paper-notes.md: section 4 "Dynamics and cascade" (NED signs of the attitude
  mapping), C9 (input gains), C13 (exact mapping), C14 (measured rate), section 5 (hold residual).
- [A] analytic results derived in the comments (PD steady state, small-angle expansion).
Truth signals of the single-channel loop are exact: x'' = f(t) + b u with u held over each sample is
integrated analytically for the step and the sine disturbance.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal
from hypothesis import given
from hypothesis import strategies as st

import morphquad as mq
from morphquad.controllers import (
    AbstractChannelController,
    ADRCChannel,
    ChannelRef,
    PDChannel,
    attitude_from_acceleration,
    limit_tilt,
)
from morphquad.frames import rotmat_from_euler
from morphquad.observers import AbstractObserver, Estimate, GPIObserver, discrete_matrices
from morphquad.sim import ControllerConfig

G = 9.81  # m/s^2, the library's default gravity
KP, KD = 100.0, 20.0  # [N] section 3: the paper's attitude PD, (s + 10)^2
DT = 1e-3  # s, [N] section 3: controller/observer rate 1 kHz
W0 = 50.0  # rad/s, [N] section 3

accel = st.floats(-8.0, 8.0, allow_nan=False)


# ------------------------------------------------------------------- attitude from acceleration


@given(ax=accel, ay=accel, az=st.floats(-8.0, 5.0), yaw=st.floats(-math.pi, math.pi))
def test_exact_mapping_reproduces_the_acceleration(ax, ay, az, yaw):
    # [P] Eq. 1 in NED: the commanded attitude and thrust must give f R e3 = m (g e3 - a), with
    # R = Rz(yaw) Ry(pitch) Rx(roll) from the library's own rotmat_from_euler ([N] C13).
    mass = 0.62
    a = jnp.array([ax, ay, az])
    f, roll, pitch = attitude_from_acceleration(a, jnp.asarray(yaw), mass, G)
    r = np.asarray(rotmat_from_euler(jnp.stack([roll, pitch, jnp.asarray(yaw)])))
    lhs = float(f) * r[:, 2]
    rhs = mass * (np.array([0.0, 0.0, G]) - np.array([ax, ay, az]))
    # float64 round-off of a few trigonometric evaluations of O(10) N quantities
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-12)


@given(
    ux=st.floats(-1.0, 1.0),
    uy=st.floats(-1.0, 1.0),
    uz=st.floats(-1.0, 1.0),
    yaw=st.floats(-math.pi, math.pi),
    eps=st.sampled_from([1e-3, 1e-2, 1e-1]),
)
def test_small_angle_mapping_agrees_to_first_order(ux, uy, uz, yaw, eps):
    # [A] With a = eps u, the exact roll is asin(a_yb / |g e3 - a|) and the pitch atan(-a_xb /
    # (g - a_z)) (body-yaw axes); both equal the small-angle a_yb/g, -a_xb/g up to terms
    # a_h a_z / g^2 and a_h^3 / g^3: |difference| <= (|a|/g)^2 (1 + |a|/g). The thrust
    # m |g e3 - a| differs from m (g - a_z) by m |a_h|^2 / (2 (g - a_z)) <= m g (|a|/g)^2.
    mass = 0.5
    a = eps * jnp.array([ux, uy, uz])
    exact = attitude_from_acceleration(a, jnp.asarray(yaw), mass, G, "exact")
    small = attitude_from_acceleration(a, jnp.asarray(yaw), mass, G, "small_angle")
    q = float(jnp.linalg.norm(a)) / G
    bound = q**2 * (1 + q) + 1e-15  # + round-off floor
    assert abs(float(exact[1] - small[1])) <= bound
    assert abs(float(exact[2] - small[2])) <= bound
    assert abs(float(exact[0] - small[0])) <= mass * G * bound


def test_ned_signs_of_the_mapping():
    # [N] section 4: at yaw 0 a positive roll accelerates +y, a positive pitch accelerates -x.
    # So a +y command needs roll > 0 and a +x command needs pitch < 0.
    _, roll, pitch = attitude_from_acceleration(jnp.array([0.0, 1.0, 0.0]), jnp.asarray(0.0), 1.0)
    assert float(roll) > 0 and abs(float(pitch)) < 1e-15
    _, roll, pitch = attitude_from_acceleration(jnp.array([1.0, 0.0, 0.0]), jnp.asarray(0.0), 1.0)
    assert float(pitch) < 0 and abs(float(roll)) < 1e-15
    # at yaw 90 deg the body x axis points east (+y world): a +y command needs pitch < 0
    _, roll, pitch = attitude_from_acceleration(
        jnp.array([0.0, 1.0, 0.0]), jnp.asarray(math.pi / 2), 1.0
    )
    assert float(pitch) < 0 and abs(float(roll)) < 1e-12


# ------------------------------------------------------------------------------------ tilt limit


def _tilt(acc: np.ndarray) -> float:
    return math.atan2(float(np.hypot(acc[0], acc[1])), G - float(acc[2]))


@given(ax=st.floats(-30, 30), ay=st.floats(-30, 30), az=st.floats(-20, 5), tilt=st.floats(0.1, 1.2))
def test_limit_tilt_caps_the_tilt(ax, ay, az, tilt):
    # Definition of the tilt of the thrust direction g e3 - a: atan(|a_h| / (g - a_z)).
    a = np.array([ax, ay, az])
    out = np.asarray(limit_tilt(jnp.asarray(a), tilt, G))
    assert _tilt(out) <= tilt + 1e-12  # round-off of tan/atan
    # the horizontal direction is kept (only scaled down)
    assert np.dot(out[:2], a[:2]) >= -1e-12
    if np.hypot(ax, ay) <= math.tan(tilt) * (G - az) * (1 - 1e-9):
        np.testing.assert_allclose(out, a, rtol=0, atol=1e-12)


def test_limit_tilt_keeps_a_minimum_vertical_thrust():
    # Documented rule of limit_tilt: g - a_z >= 0.2 g (no commanded free fall).
    out = np.asarray(limit_tilt(jnp.array([0.0, 0.0, 2 * G]), 0.6, G))
    np.testing.assert_allclose(out, [0.0, 0.0, 0.8 * G], atol=1e-12)


# ------------------------------------------------------------------------------------ law values


class _StubState(eqx.Module):
    y: jax.Array
    u: jax.Array
    b: jax.Array


class _FixedObserver(AbstractObserver):
    """Reports a fixed ``f`` and records what the controller fed it (to test the law alone)."""

    f: float = 1.5

    def init(self, y0):
        z = jnp.zeros(())
        return _StubState(jnp.asarray(y0, float), z, z)

    def step(self, state, y, u, b):
        return _StubState(jnp.asarray(y, float), jnp.asarray(u, float), jnp.asarray(b, float))

    def estimate(self, state):
        return Estimate(x1=state.y, x2=jnp.zeros(()), f=jnp.asarray(self.f))


REF = ChannelRef(jnp.asarray(0.05), jnp.asarray(-0.1), jnp.asarray(0.3))


def test_pd_law_value():
    # [P] Eq. 21 without z1: e = 0.1 - 0.05 = 0.05, e' = 0.2 - (-0.1) = 0.3,
    # u = (-100 * 0.05 - 20 * 0.3 + 0.3) / 200 = -10.7 / 200 = -0.0535.
    pd = PDChannel(KP, KD)
    _, u = pd.control(pd.init(jnp.asarray(0.1)), jnp.asarray(0.1), jnp.asarray(0.2), REF, 200.0)
    assert float(u) == pytest.approx(-0.0535, rel=1e-14)


def test_adrc_law_value_and_observer_inputs():
    # [P] Eq. 21: with z1 = 1.5, u = (-5 - 6 - 1.5 + 0.3) / 200 = -12.2 / 200 = -0.061.
    c = ADRCChannel(_FixedObserver(1.5), KP, KD)
    s = c.init(jnp.asarray(0.0))
    s, u = c.control(s, jnp.asarray(0.1), jnp.asarray(0.2), REF, 200.0)
    assert float(u) == pytest.approx(-0.061, rel=1e-14)
    # Contract rule 2/3: the next observer update sees the input recorded by applied()
    s = c.applied(s, jnp.asarray(0.7), jnp.asarray(3.0))
    s, _ = c.control(s, jnp.asarray(0.1), jnp.asarray(0.2), REF, 200.0)
    assert float(s.obs.u) == 0.7 and float(s.obs.b) == 3.0


def test_adrc_observer_rate_source():
    # [N] C14: rate_source="observer" uses x2_hat (0 for the stub) in e' instead of the gyro:
    # u = (-100 * 0.05 - 20 * (0 + 0.1) - 1.5 + 0.3) / 200 = -8.2 / 200.
    c = ADRCChannel(_FixedObserver(1.5), KP, KD, rate_source="observer")
    _, u = c.control(c.init(jnp.asarray(0.0)), jnp.asarray(0.1), jnp.asarray(0.2), REF, 200.0)
    assert float(u) == pytest.approx(-8.2 / 200, rel=1e-14)


def test_yaw_error_wraps():
    # 350 deg measured, 0 deg set point: the error is -10 deg, not +350 deg, so
    # u = -Kp * (-10 deg) / b > 0.
    zero = jnp.zeros(())
    ref = ChannelRef(zero, zero, zero)
    y = jnp.deg2rad(350.0)
    for c in (PDChannel(KP, KD, angle=True), ADRCChannel(_FixedObserver(0.0), KP, KD, angle=True)):
        _, u = c.control(c.init(y), y, zero, ref, 1.0)
        assert float(u) == pytest.approx(KP * math.radians(10.0), rel=1e-12)


def test_adrc_observer_sees_an_unwrapped_yaw():
    # Crossing +-180 deg: from 179 deg to -179 deg the observer must see 181 deg (a 2 deg step),
    # not a 358 deg jump that would kick its disturbance estimate.
    c = ADRCChannel(_FixedObserver(0.0), KP, KD, angle=True)
    zero = jnp.zeros(())
    s = c.init(jnp.deg2rad(179.0))
    s, _ = c.control(s, jnp.deg2rad(-179.0), zero, ChannelRef(zero, zero, zero), 1.0)
    assert float(s.obs.y) == pytest.approx(math.radians(181.0), rel=1e-12)


def test_channels_implement_the_interface():
    assert issubclass(PDChannel, AbstractChannelController)
    assert issubclass(ADRCChannel, AbstractChannelController)


# ------------------------------------------------------------------ single-channel closed loop

B = 250.0  # 1/(kg m^2); any positive value: with exact b the loop does not depend on it


def _sine(t):
    return 8.0 * jnp.sin(2.0 * t)


def _sine_increments(t, h):
    # exact integrals of f = A sin(w s) over [t, t + h]: velocity int f, position
    # int (t + h - s) f(s) ds = A h cos(w t)/w - A (sin w(t+h) - sin w t)/w^2 (by parts)
    a, w = 8.0, 2.0
    dv = a / w * (jnp.cos(w * t) - jnp.cos(w * (t + h)))
    dx = a * h * jnp.cos(w * t) / w - a * (jnp.sin(w * (t + h)) - jnp.sin(w * t)) / w**2
    return dx, dv


STEP_T0, STEP_F = 0.1, 10.0  # s (a sample instant), rad/s^2


def _step(t):
    return jnp.where(t >= STEP_T0 - 1e-12, STEP_F, 0.0)


def _step_increments(t, h):
    f = _step(t)  # the step starts on a sample instant, so f is constant over each sample
    return 0.5 * f * h**2, f * h


def _run_channel(controller, increments, n):
    """x'' = f(t) + B u, u held over each sample, integrated exactly; x(0) = x'(0) = 0.

    Returns t_k, x_k, v_k, u_k, z1_k (z1 after the observer update at t_k).
    """
    zero = jnp.zeros(())
    ref = ChannelRef(zero, zero, zero)

    def body(carry, k):
        x, v, s = carry
        t = k * DT
        s, u = controller.control(s, x, v, ref, B)
        s = controller.applied(s, u, B)
        dx, dv = increments(t, DT)
        x_new = x + DT * v + 0.5 * DT**2 * B * u + dx
        v_new = v + DT * B * u + dv
        return (x_new, v_new, s), (t, x, v, u, controller.estimate(s).f)

    run = jax.jit(lambda: jax.lax.scan(body, (zero, zero, controller.init(zero)), jnp.arange(n)))
    _, out = run()
    return [np.asarray(o) for o in out]


def _predicted_error(f, t, z1, sub=10):
    """Eq. 23: e = z~1 filtered by 1/(s^2 + Kd s + Kp), z~1(t) = f(t) - z1_k held on each sample."""
    h = DT / sub
    tf = np.arange(len(t) * sub) * h
    # f at the midpoint of each fine step, held over it (interp=False): z1 jumps at every sample
    # boundary, which linear interpolation of the input would smear.
    ztil = np.asarray(f(jnp.asarray(tf + h / 2))) - np.repeat(z1, sub)
    _, e, _ = scipy.signal.lsim(([1.0], [1.0, KD, KP]), ztil, tf, interp=False)
    return e[::sub]


@pytest.mark.parametrize(
    ("f", "increments"),
    [(_step, _step_increments), (_sine, _sine_increments)],
    ids=["step", "sine"],
)
def test_adrc_channel_obeys_eq23(f, increments):
    gpi = GPIObserver(extended_states=4, bandwidth=W0, dt=DT, discretization="zoh")
    c = ADRCChannel(gpi, KP, KD)
    t, x, _, _, z1 = _run_channel(c, increments, 4000)
    e_pred = _predicted_error(f, t, z1)
    scale = np.max(np.abs(x))
    assert scale > 0
    # Tolerance: Eq. 23 is the continuous loop; the PD part is sampled and held, which delays
    # it by dt/2 on average. The relative effect on e is of order Kd dt / 2 = 1 % (plus
    # Kp dt^2/2, negligible); allow 3 % of the peak error.
    np.testing.assert_allclose(x, e_pred, rtol=0, atol=0.03 * scale)
    if f is _sine:
        # Steady amplitude: z~1 is the hold residual A w dt / 2 ([N] section 5) plus the continuous
        # GPI residual A |G(2j)|, G(s) = s^4 (s^2 + l0 s + l1) / (s + w0)^6 ([N] section 4),
        # filtered by |1/(Kp - 4 + 2j Kd)|. The two parts are not in phase, so their sum is an
        # upper bound (measured: 0.95 of it); the PD error to the same sine is 1000x larger.
        lam = gpi.gains
        g_cont = abs((2j) ** 4 * ((2j) ** 2 + lam[0] * 2j + lam[1]) / (2j + W0) ** 6)
        resid = 8.0 * 2.0 * DT / 2 + 8.0 * g_cont
        pred = resid / abs(KP - 4 + 2j * KD)
        assert 0.85 * pred < np.max(np.abs(x[2000:])) < 1.02 * pred


def test_pd_channel_steady_error_to_a_sine():
    # [A] PD alone: e'' + Kd e' + Kp e = 8 sin(2t), steady amplitude 8 / |Kp - 4 + j 2 Kd|
    # = 8 / |96 + 40 j| = 8 / 104.
    t, x, _, _, _ = _run_channel(PDChannel(KP, KD), _sine_increments, 8000)
    # transient decays as exp(-10 t): e^-40 after 4 s; measure the amplitude over 4..8 s
    amp = np.max(np.abs(x[4000:]))
    # Tolerance 0.1 %: the held PD adds a delay of dt/2, a phase of w dt / 2 = 1e-3 rad at
    # w = 2 rad/s, whose effect on the amplitude is of order 1e-3 at most (measured 1.5e-5).
    assert amp == pytest.approx(8.0 / abs(KP - 4.0 + 2j * KD), rel=1e-3)


# ------------------------------------------------------------------- b mismatch (docs/paper-notes.md C9)


def _loop_spectral_radius(ratio: float) -> float:
    """Spectral radius of the sampled single-channel ADRC loop with b_true = ratio * b.

    The plant x'' = b_true u (u held, exact), the zoh GPI of discrete_matrices fed b u, and the law
    u = (-Kp x - Kd v - z1) / b with the measured rate; state (x, v, X_obs, b u_prev).
    """
    gpi = GPIObserver(extended_states=4, bandwidth=W0, dt=DT, discretization="zoh")
    phi, gam, ell = discrete_matrices(gpi)
    n = len(ell)
    c = np.eye(n)[0]

    def step(s):
        x, v, xo, bu_prev = s[0], s[1], s[2 : 2 + n], s[-1]
        xo = (np.eye(n) - np.outer(ell, c)) @ (phi @ xo + gam * bu_prev) + ell * x
        bu = -KP * x - KD * v - xo[2]  # b u: the law times the controller's b
        x_new = x + DT * v + 0.5 * DT**2 * ratio * bu
        v_new = v + DT * ratio * bu
        return np.concatenate([[x_new, v_new], xo, [bu]])

    dim = n + 3
    m = np.column_stack([step(np.eye(dim)[i]) for i in range(dim)])
    return float(np.max(np.abs(np.linalg.eigvals(m))))


def test_b_mismatch_of_the_paper_destabilises_yaw(af, x_theta):
    # [N] C9: b = 1/Jyy on the yaw channel means b_true / b = Jyy / Jzz (about 0.51 in X):
    # the sampled GPI-ADRC loop is then unstable, while the exact b gives a stable loop.
    j = np.asarray(mq.mass_properties(af, x_theta).inertia)
    ratio = j[1, 1] / j[2, 2]
    assert 0.45 < ratio < 0.55  # the figure docs/paper-notes.md C9 quotes
    assert _loop_spectral_radius(1.0) < 1.0
    assert _loop_spectral_radius(ratio) > 1.0


# ------------------------------------------------------------------------------------- b_mode


def _theta_sets(x_theta, h_theta):
    one_folded = np.deg2rad(
        [10.0, 45.0, 45.0, 45.0]
    )  # asymmetric: J has off-diagonals ([N] sec. 4)
    return [x_theta, h_theta, one_folded]


def test_input_gains_inertia_mode(af, x_theta, h_theta):
    # [N] C9: b_k = [J^-1]_kk (the inverse's diagonal, not 1/J_kk: they differ once J has
    # off-diagonal terms) from J(theta), computed here with numpy.
    ctrl = ControllerConfig().build(af, DT)
    assert ctrl.b_mode == "inertia"
    for th in _theta_sets(x_theta, h_theta):
        j = np.asarray(mq.mass_properties(af, th).inertia)
        expected = np.diag(np.linalg.inv(j))
        np.testing.assert_allclose(np.asarray(ctrl.input_gains(jnp.asarray(th))), expected, 1e-12)


def test_input_gains_paper_mode(af, x_theta, h_theta):
    # [P] section 4 / [N] C9 paper option: b = 1/Jyy on every channel.
    ctrl = ControllerConfig(b_mode="paper").build(af, DT)
    for th in _theta_sets(x_theta, h_theta):
        j = np.asarray(mq.mass_properties(af, th).inertia)
        np.testing.assert_allclose(
            np.asarray(ctrl.input_gains(jnp.asarray(th))), np.full(3, 1.0 / j[1, 1]), 1e-12
        )
