"""Closed-loop tests of the full vehicle: hover through the paper's morph under 8 sin(2t).

Scenario (He et al. 2023, section 4): reference vehicle (docs/paper-notes.md section 3) hovering at the
origin, arms 45 deg -> (0, 90, 0, 90) deg linearly between 7 and 8 s, 8 sin(2t) rad/s^2 on the roll
and pitch channels, 10 s, 1 kHz, ADRC with the zoh GPI (m = 4, w0 = 50), Kp = 100, Kd = 20,
position PD 4, 4 (the defaults of ControllerConfig).

Derivation of the position bound (all values are computed in the tests below, not hard coded):

1. Attitude channel, Eq. 21 with the measured rate and the cascade's set point (rate and
   acceleration feed-forward zero): theta'' = Kp (theta_sp - theta) - Kd theta' + z~1, where
   z~1 = f - z1 is the observer residual (Eq. 22-23).
2. Position loop (pitch -> x, NED): x'' = -g theta (docs/paper-notes.md sec. 4), theta_sp = -a_x / g with
   a_x = -kp x - kd x' (small angles). Eliminating theta:
       x P(s) = -g z~1,   P(s) = s^4 + Kd s^3 + Kp s^2 + Kp kd s + Kp kp
                               = s^4 + 20 s^3 + 100 s^2 + 400 s + 400
   (roll -> y is the same with the opposite sign). P is Hurwitz (roots -15.0, -1.33,
   -1.84 +- 4.08 j).
3. Hence |x(t)| <= g ||h||_1 sup|z~1|, h the impulse response of 1/P(s) (a rigorous bound for
   the linearised loop; ||h||_1 is computed numerically and equals 1/400 here, so h >= 0).
4. The residual z~1 of the sampled GPI is dominated by the hold residual of docs/paper-notes.md section 5:
   the sim holds the disturbance over each sample at its mid-sample value while the control
   cancels the z1 estimated at the sample start, which leaves about |d'| dt / 2 = 8e-3 rad/s^2;
   the continuous residual 8 |G(2j)| = 3.1e-4 (G(s) = s^4 (s^2 + l0 s + l1)/(s + w0)^6) adds to it.
   We compute the residual series r_disc(t) exactly by running the discrete observer of
   discrete_matrices on the sampled channel from rest (u cancels when b is exact, so it does not
   depend on the loop); it includes the start transient (0.23 rad/s^2 peak: the sine starts with
   slope 16 rad/s^3). Its steady peak is eps_disc = 7.94e-3. The test checks that the logged
   residual equals r_disc (1e-10 measured) except during the morph, where the ramp corners add up
   to 2.6e-3, covered by a slack of 0.5 eps_disc.
5. Bound: |x(t)| <= g (|h| * |r_disc|)(t) + g ||h||_1 0.5 eps_disc, whose maximum is 6.4e-4 m
   (measured 1.27e-4 m); steady amplitude expected g eps_disc / |P(2j)| = 1.22e-4 m
   (|P(2j)| = |16 + 640 j|), checked to 10 %.
The PD baseline has z~1 = d: steady amplitude g 8 / |P(2j)| = 0.123 m, i.e. about 1000x larger.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

import morphquad as mq
from morphquad.disturbances import ChannelDisturbance, Sine
from morphquad.errors import ExitStatus
from morphquad.morphing import paper_schedule
from morphquad.observers import GPIObserver, discrete_matrices
from morphquad.sim import ControllerConfig, Scenario, simulate

G = 9.81  # m/s^2
DT = 1e-3  # s
A, W = 8.0, 2.0  # rad/s^2, rad/s: the paper's 8 sin(2t)
KP, KD = 100.0, 20.0  # attitude gains (ControllerConfig defaults, docs/paper-notes.md sec. 3)
KPP, KDP = 4.0, 4.0  # position gains (ControllerConfig defaults, docs/paper-notes.md C13)
DURATION = 10.0  # s; every run has the same duration and structure so that compilations are shared


def _scenario(**changes) -> Scenario:
    base = Scenario(
        name="paper-hover-morph",
        duration=DURATION,
        dt=DT,
        morph=paper_schedule(),
        disturbance=ChannelDisturbance(roll=Sine(A, W), pitch=Sine(A, W)),
        controller=ControllerConfig(),
    )
    return base.replace(**changes)


@pytest.fixture(scope="module")
def gpi_run():
    return simulate(_scenario())


@pytest.fixture(scope="module")
def pd_run():
    return simulate(_scenario(controller=ControllerConfig(attitude="pd")))


def _window(r, t0, t1):
    return (r.t >= t0) & (r.t < t1)


def _envelope(r, key, idx, t0, t1):
    return float(np.max(np.abs(r[key][_window(r, t0, t1), idx])))


# --------------------------------------------------------------------------- the derived figures

P_COEF = np.array([1.0, KD, KP, KP * KDP, KP * KPP])


def _h_l1() -> float:
    t = np.linspace(0.0, 30.0, 300_001)  # slowest pole -1.33: exp(-40) left after 30 s
    _, h = scipy.signal.impulse(([1.0], P_COEF), T=t)
    return float(np.trapezoid(np.abs(h), t))


def _discrete_residual_series(n: int) -> np.ndarray:
    """Residual f_k - z1_k of the zoh GPI to the sampled 8 sin(2t), from its matrices.

    Plant x'' = f_k held over [t_k, t_k+1), f_k = A sin(W (t_k + dt/2)) (the sim's mid-sample
    evaluation), observer initialised at rest like the sim's, no input (exact b: the control
    cancels in the estimation error). Includes the start transient (the sine starts with slope
    A W, which the observer starting at z = 0 catches in a few 1/w0).
    """
    gpi = GPIObserver(extended_states=4, bandwidth=50.0, dt=DT, discretization="zoh")
    phi, _, ell = discrete_matrices(gpi)
    m = np.eye(len(ell)) - np.outer(ell, np.eye(len(ell))[0])
    f = A * np.sin(W * (np.arange(n) + 0.5) * DT)
    x = v = 0.0
    xo = np.zeros(len(ell))
    res = np.empty(n)
    for i in range(n):
        xo = m @ (phi @ xo) + ell * x  # update with y_k (x at t_k) -> z1_k
        res[i] = f[i] - xo[2]  # residual over the sample that starts now
        x, v = x + DT * v + 0.5 * DT**2 * f[i], v + DT * f[i]
    return res


def _discrete_residual() -> float:
    """Peak steady residual (after 3 s) of :func:`_discrete_residual_series`."""
    res = _discrete_residual_series(int(8.0 / DT))
    return float(np.max(np.abs(res[3000:])))


def _continuous_residual() -> float:
    lam = GPIObserver(extended_states=4, bandwidth=50.0, dt=DT).gains
    s = 1j * W
    return A * abs(s**4 * (s**2 + lam[0] * s + lam[1]) / (s + 50.0) ** 6)


def test_discrete_residual_matches_the_hold_estimate():
    # docs/paper-notes.md sec. 5: hold residual A W dt / 2 plus the continuous residual (an upper bound, the
    # two are not in phase). The exact discrete figure must lie just below their sum.
    approx = A * W * DT / 2 + _continuous_residual()
    eps = _discrete_residual()
    assert 0.9 * approx < eps <= 1.001 * approx


# ------------------------------------------------------------------------------------ the tests


def test_gpi_holds_position_through_the_morph(gpi_run, pd_run):
    r = gpi_run
    assert r.status is ExitStatus.SUCCESS
    eps_disc = _discrete_residual()
    n = len(r.t)
    r_disc = _discrete_residual_series(n)
    # premise of the bound: the logged residual f - z1 of roll and pitch equals the one-channel
    # discrete prediction (to 1e-6 rad/s^2, measured 1e-10) except while the arms move, where the
    # morph adds an internal disturbance (the linear ramp's corners, C15/C16; measured 2.6e-3
    # rad/s^2); slack = 0.5 eps_disc covers it everywhere.
    resid = r["f_true"] + r["d_ext"] - r["est_f"]
    slack = 0.5 * eps_disc
    morphing = (r.t >= 6.99) & (r.t < 8.5)
    for i in range(2):
        dev = np.abs(resid[:, i] - r_disc)
        assert np.max(dev[~morphing]) < 1e-6
        assert np.max(dev) < slack
    # bound: |x(t)| <= g int |h(s)| (|r_disc(t - s)| + slack) ds <= g (|h| * |r_disc|) + g ||h||_1 slack
    th = np.arange(n) * DT
    _, h = scipy.signal.impulse(([1.0], P_COEF), T=th)
    conv = np.convolve(np.abs(h), np.abs(r_disc))[:n] * DT
    bound = G * (float(np.max(conv)) + _h_l1() * slack)
    assert 5e-4 < bound < 8e-4  # the figure of the module docstring (6.4e-4 m)
    pos_err = r["pos_w"] - r["pos_ref"]
    assert np.max(np.abs(pos_err[:, 0])) < bound
    assert np.max(np.abs(pos_err[:, 1])) < bound
    # steady amplitude before the morph against g eps_disc / |P(2j)|; 10 %: eps_disc is the peak
    # of a residual that is not exactly sinusoidal and the loop is linearised
    amp_pred = G * eps_disc / abs(np.polyval(P_COEF, 1j * W))
    for i in range(2):
        assert _envelope(r, "pos_w", i, 4.0, 7.0) == pytest.approx(amp_pred, rel=0.1)
    # the paper's claim: the PD baseline is much worse (predicted ratio about 8 / eps = 1000)
    pd_err = pd_run["pos_w"] - pd_run["pos_ref"]
    hz = lambda e: np.max(np.hypot(e[:, 0], e[:, 1]))  # noqa: E731
    assert hz(pd_err) > 10 * hz(pos_err)


def test_pd_baseline_matches_the_linear_loop(pd_run):
    # With no observer z~1 = d = 8 sin(2t): steady amplitude g 8 / |P(2j)| = 0.1226 m.
    # 3 %: remaining transient (slowest pole -1.33, e^-5 after 4 s) and linearisation.
    r = pd_run
    assert r.status is ExitStatus.SUCCESS
    amp_pred = G * A / abs(np.polyval(P_COEF, 1j * W))
    for i in range(2):
        assert _envelope(r, "pos_w", i, 4.0, 7.0) == pytest.approx(amp_pred, rel=0.03)


def test_yaw_stays_put_with_the_inertia_b(gpi_run):
    # No yaw disturbance: yaw moves only through cross coupling; with b_yaw = [J^-1]_zz (C9) the
    # channel is stable and stays below 1e-5 rad (measured about 1.4e-7 rad).
    yaw_err = np.abs(gpi_run["euler"][:, 2] - gpi_run["yaw_ref"])
    assert np.max(yaw_err) < 1e-5


def _loop_eig(ratio: float) -> complex:
    """Dominant eigenvalue of the sampled one-channel GPI-ADRC loop with b_true = ratio * b.

    Same construction as tests/test_controllers.py::_loop_spectral_radius.
    """
    gpi = GPIObserver(extended_states=4, bandwidth=50.0, dt=DT, discretization="zoh")
    phi, gam, ell = discrete_matrices(gpi)
    n = len(ell)
    m_obs = np.eye(n) - np.outer(ell, np.eye(n)[0])

    def step(s):
        x, v, xo, bu_prev = s[0], s[1], s[2 : 2 + n], s[-1]
        xo = m_obs @ (phi @ xo + gam * bu_prev) + ell * x
        bu = -KP * x - KD * v - xo[2]
        return np.concatenate(
            [[x + DT * v + 0.5 * DT**2 * ratio * bu, v + DT * ratio * bu], xo, [bu]]
        )

    dim = n + 3
    eig = np.linalg.eigvals(np.column_stack([step(np.eye(dim)[i]) for i in range(dim)]))
    return complex(eig[np.argmax(np.abs(eig))])


@pytest.fixture(scope="module")
def paper_b_run():
    return simulate(_scenario(controller=ControllerConfig(b_mode="paper")))


def test_paper_b_destabilises_yaw(paper_b_run, gpi_run, af, x_theta, h_theta):
    # docs/paper-notes.md C9: b = 1/Jyy on yaw gives b_true/b = Jyy/Jzz = 0.514 in the X shape, an unstable
    # sampled loop; after the morph (H shape) Jyy/Jzz = 0.894, a stable one. What actually happens
    # in the paper's 10 s scenario: yaw, excited only by cross coupling, grows exponentially at the
    # rate the one-channel loop predicts until the morph, then decays; the run does not diverge
    # within 10 s (status SUCCESS) but the yaw error ends up orders of magnitude above the default.
    r = paper_b_run
    assert r.status is ExitStatus.SUCCESS
    jx = np.asarray(mq.mass_properties(af, x_theta).inertia)
    jh = np.asarray(mq.mass_properties(af, h_theta).inertia)
    ex = _loop_eig(jx[1, 1] / jx[2, 2])
    eh = _loop_eig(jh[1, 1] / jh[2, 2])
    assert abs(ex) > 1.0 > abs(eh)
    rate_pred = np.log(abs(ex)) / DT  # 1/s
    yaw = r["euler"][:, 2] - r["yaw_ref"]
    grow = np.log(_envelope_arr(r, yaw, 5.0, 7.0) / _envelope_arr(r, yaw, 1.0, 3.0)) / 4.0
    # 25 %: envelope of a few oscillation periods, and the coupling that excites yaw is periodic
    assert grow == pytest.approx(rate_pred, rel=0.25)
    assert _envelope_arr(r, yaw, 9.0, 10.0) < _envelope_arr(r, yaw, 6.0, 7.0)  # stable in H
    assert np.max(np.abs(yaw)) > 1e3 * np.max(np.abs(gpi_run["euler"][:, 2]))


def _envelope_arr(r, x, t0, t1):
    return float(np.max(np.abs(x[_window(r, t0, t1)])))


def test_lagged_rotors_stay_stable_with_the_gpi():
    # docs/paper-notes.md sec. 5: with a 30 ms rotor lag the GPI fed the commanded torques destabilises hover
    # within seconds; the cascade feeds the modelled applied input instead, so the lagged vehicle
    # must complete the same scenario with a bounded, non-growing error. The magnitude is only
    # checked loosely (no derived figure for the lagged loop): below the PD baseline's 0.123 m.
    r = simulate(_scenario(airframe=mq.load_airframe("lagged")))
    assert float(r.meta.get("duration", DURATION)) == DURATION
    assert r.status is ExitStatus.SUCCESS
    pos = r["pos_w"] - r["pos_ref"]
    assert np.max(np.abs(pos[:, :2])) < 0.05
    roll = r["euler"][:, 0]
    # not growing: 50 % allows for the change of shape at 7-8 s
    assert _envelope_arr(r, roll, 9.0, 10.0) < 1.5 * _envelope_arr(r, roll, 3.0, 5.0)
