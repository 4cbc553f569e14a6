"""Rigid-body plant with time-varying inertia and the RK4 integrator (morphquad.plant)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

import morphquad as mq
from morphquad import frames
from morphquad.plant import PlantInput, PlantOptions, angular_momentum_world, initial_state

G = 9.81  # plant.GRAVITY
DT = 1e-3  # 1 kHz (docs/paper-notes.md section 3)


def _run(state, inp, af, n, dt, options):
    def body(s, _):
        s = mq.rk4_step(s, inp, dt, af, options)
        return s, s

    return jax.lax.scan(body, state, None, length=n)[1]


_run_jit = jax.jit(_run, static_argnames=("n",))
N_RUN = 2000  # one scan length for every test: the time loop compiles once per option set


def run(state, inp, af, n, dt, options):
    """First ``n`` RK4 steps (``n <= N_RUN``) of a compiled ``N_RUN``-step scan."""
    assert n <= N_RUN
    return jax.tree_util.tree_map(lambda x: x[:n], _run_jit(state, inp, af, N_RUN, dt, options))


dyn = jax.jit(mq.dynamics)


def step(state, inp, dt, af):
    """One jitted RK4 step (the first step of the compiled scan, to share its compilation)."""
    return index(run(state, inp, af, 1, dt, PlantOptions()), 0)


momentum = jax.jit(
    jax.vmap(angular_momentum_world, in_axes=(None, 0, None, None)), static_argnums=3
)
hover = jax.jit(mq.hover_speeds)


def inp_of(cmd, rate=None, force=None, torque=None, chan=None):
    z3 = jnp.zeros(3)
    return PlantInput(
        rotor_command=jnp.asarray(cmd, float),
        arm_rate=jnp.zeros(4) if rate is None else jnp.asarray(rate, float),
        force_w=z3 if force is None else jnp.asarray(force, float),
        torque_b=z3 if torque is None else jnp.asarray(torque, float),
        channel_accel=z3 if chan is None else jnp.asarray(chan, float),
    )


def index(traj, i):
    return jax.tree_util.tree_map(lambda x: x[i], traj)


# ---------------------------------------------------------------------------------------------
# Equilibrium and simple exact accelerations


@pytest.mark.parametrize("deg", [[45.0] * 4, [0.0, 90.0, 0.0, 90.0], [0.0, 45.0, 45.0, 45.0]])
def test_hover_equilibrium(af, deg):
    # exact: hover speeds give thrust m g and zero torque about the CoG, so a level vehicle at
    # rest has zero acceleration (also for the asymmetric folded shape)
    theta = jnp.deg2rad(jnp.asarray(deg))
    w = hover(af, theta)
    s0 = initial_state(af, theta, rotor_speed=w)
    d = dyn(s0, inp_of(w), af)
    # 1e-12: rounding of m g ~ 5 N and torques ~ 1e-2 N m divided by J ~ 1e-3
    np.testing.assert_allclose(np.asarray(d.vel_w), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(d.omega_b), 0.0, atol=1e-12)
    traj = run(s0, inp_of(w), af, 1000, DT, PlantOptions())
    end = index(traj, -1)
    np.testing.assert_allclose(np.asarray(end.pos_w), 0.0, atol=1e-10)  # 1e-12 m/s^2 over 1 s
    np.testing.assert_allclose(np.asarray(end.quat_wb), [1, 0, 0, 0], atol=1e-10)


def test_free_fall_and_external_force(af, x_theta):
    # exact: no thrust -> v' = g e3 + F_ext / m (Eq. 1, NED)
    s0 = initial_state(af, x_theta, euler=jnp.array([0.3, -0.2, 1.0]))
    f = jnp.array([0.54, -1.08, 0.27])
    d = dyn(s0, inp_of(jnp.zeros(4), force=f), af)
    np.testing.assert_allclose(np.asarray(d.vel_w), [1.0, -2.0, G + 0.5], rtol=1e-14)


@pytest.mark.parametrize("angle", [0.1, 0.5])
def test_positive_roll_accelerates_east(af, x_theta, angle):
    # docs/paper-notes.md section 4 (NED, yaw 0): v' = g e3 - g R e3 with R e3 = (0, -sin phi, cos phi)
    w = hover(af, x_theta)
    s0 = initial_state(af, x_theta, euler=jnp.array([angle, 0.0, 0.0]), rotor_speed=w)
    acc = np.asarray(dyn(s0, inp_of(w), af).vel_w)
    np.testing.assert_allclose(acc, [0.0, G * np.sin(angle), G * (1 - np.cos(angle))], atol=1e-12)
    assert acc[1] > 0


@pytest.mark.parametrize("angle", [0.1, 0.5])
def test_positive_pitch_accelerates_south(af, x_theta, angle):
    # docs/paper-notes.md section 4: R e3 = (sin theta, 0, cos theta) -> v'_x = -g sin theta < 0
    w = hover(af, x_theta)
    s0 = initial_state(af, x_theta, euler=jnp.array([0.0, angle, 0.0]), rotor_speed=w)
    acc = np.asarray(dyn(s0, inp_of(w), af).vel_w)
    np.testing.assert_allclose(acc, [-G * np.sin(angle), 0.0, G * (1 - np.cos(angle))], atol=1e-12)
    assert acc[0] < 0


def test_channel_accel_adds_exactly_to_euler_acceleration(af):
    # exact: Theta'' = W' omega + W omega'; d enters as omega' += W^-1 d, so Theta'' += d,
    # at any attitude (here roll 0.3, pitch -0.4, yaw 1.0 and a tumbling body)
    theta = jnp.deg2rad(jnp.array([20.0, 50.0, 70.0, 35.0]))
    w = hover(af, theta) * jnp.array([1.01, 0.99, 1.0, 1.02])
    s0 = initial_state(
        af,
        theta,
        euler=jnp.array([0.3, -0.4, 1.0]),
        omega_b=jnp.array([0.5, -1.0, 0.7]),
        rotor_speed=w,
    )
    rate = jnp.array([0.2, -0.1, 0.3, 0.0])
    wmat = np.asarray(frames.euler_rate_matrix(frames.euler_from_quat(s0.quat_wb)))
    base = np.asarray(dyn(s0, inp_of(w, rate), af).omega_b)
    for k, d in enumerate((2.0, -3.0, 8.0)):
        chan = np.zeros(3)
        chan[k] = d
        with_d = np.asarray(dyn(s0, inp_of(w, rate, chan=chan), af).omega_b)
        # atol 1e-12: rounding of the O(10) rad/s^2 accelerations
        np.testing.assert_allclose(wmat @ (with_d - base), chan, atol=1e-12)


def test_channel_accel_finite_difference_of_euler_angles(af, x_theta):
    # independent: starting from the same state, the Euler angles of two runs (with d and
    # without) differ by d t^2 / 2 + O(t^3)
    s0 = initial_state(
        af, x_theta, euler=jnp.array([0.2, 0.3, -0.5]), omega_b=jnp.array([0.3, 0.2, -0.1])
    )
    d = np.array([4.0, 0.0, 0.0])
    n = 20
    t = n * DT
    a = index(run(s0, inp_of(jnp.zeros(4), chan=d), af, n, DT, PlantOptions()), -1)
    b = index(run(s0, inp_of(jnp.zeros(4)), af, n, DT, PlantOptions()), -1)
    diff = np.asarray(frames.euler_from_quat(a.quat_wb) - frames.euler_from_quat(b.quat_wb))
    # atol 2e-5: the O(t^3) term, |d| |omega| t^3 ~ 4 * 0.4 * 8e-6 ~ 1.3e-5
    np.testing.assert_allclose(diff, d * t**2 / 2, atol=2e-5)


def test_rotor_lag_time_constant(af):
    # exact: omega(t) = cmd + (omega0 - cmd) exp(-t / tau); after tau the gap is exp(-1)
    tau = float(mq.load_airframe("lagged").rotor_time_constant)
    assert tau == pytest.approx(0.03)  # docs/paper-notes.md section 3/5: about 0.03 s
    lagged = af.with_options(
        rotor_time_constant=jnp.asarray(tau, jnp.float64)
    )  # same pytree: no recompile
    theta = jnp.deg2rad(jnp.full(4, 45.0))
    s0 = initial_state(lagged, theta, rotor_speed=jnp.full(4, 1000.0))
    cmd = np.array([2000.0, 1500.0, 500.0, 1000.0])
    n = round(tau / DT)
    traj = run(s0, inp_of(cmd), lagged, n, DT, PlantOptions())
    got = np.asarray(traj.rotor_speed[-1])
    # exact for RK4 on x' = -x / tau: each step multiplies the gap by the degree-4 Taylor
    # polynomial of exp(-dt / tau)
    x = -DT / tau
    r = 1 + x + x**2 / 2 + x**3 / 6 + x**4 / 24
    np.testing.assert_allclose(got, cmd + (1000.0 - cmd) * r**n, rtol=1e-13)
    # and close to the continuous solution: gap error ~ n (dt/tau)^5 / 120 ~ 1e-8 of the gap
    np.testing.assert_allclose(got - cmd, (1000.0 - cmd) * np.exp(-1.0), rtol=2e-8, atol=1e-12)


def test_no_lag_rotors_follow_command(af, x_theta):
    s0 = initial_state(af, x_theta, rotor_speed=jnp.full(4, 1000.0))
    cmd = jnp.array([1100.0, 1200.0, 1300.0, 1400.0])
    s1 = step(s0, inp_of(cmd), DT, af)
    np.testing.assert_array_equal(np.asarray(s1.rotor_speed), np.asarray(cmd))


# ---------------------------------------------------------------------------------------------
# Conservation of angular momentum (docs/paper-notes.md section 4)

THETA0 = jnp.deg2rad(jnp.array([20.0, 40.0, 60.0, 30.0]))  # asymmetric: J has Jxy != 0
RATES = jnp.array([0.5, -0.3, 0.2, 0.4])  # rad/s, nonsymmetric; stays inside [0, 90] deg for 2 s
OMEGA0 = jnp.array([1.0, -2.0, 3.0])  # rad/s, tumbling


def _momentum_drift(af, rates, options, internal):
    s0 = initial_state(af, THETA0, euler=jnp.array([0.2, 0.1, -0.3]), omega_b=OMEGA0)
    traj = run(s0, inp_of(jnp.zeros(4), rates), af, 2000, DT, options)
    l0 = np.asarray(angular_momentum_world(af, s0, rates, internal))
    ls = np.asarray(momentum(af, traj, rates, internal))
    return l0, np.max(np.linalg.norm(ls - l0, axis=-1)) / np.linalg.norm(l0)


def test_momentum_conserved_without_arm_motion(af):
    # exact: no torque about the CoG (gravity acts at it) -> R J omega constant
    _, drift = _momentum_drift(af, jnp.zeros(4), PlantOptions(), False)
    # 1e-10: RK4 global error ~ T |omega| (|omega| dt)^4 / 120 ~ 2 * 3.7 * 1.9e-10 / 120 ~ 1e-11,
    # with margin (observed ~7e-13); the runs without -J' omega drift by ~1e-1
    assert drift < 1e-10


def test_momentum_conserved_with_arms_moving(af):
    # exact with -J' omega (C8): d(J omega)/dt = -omega x J omega -> R J omega constant
    _, drift = _momentum_drift(af, RATES, PlantOptions(), False)
    assert drift < 1e-10  # as above (the arm angles are integrated exactly: linear in t)


def test_momentum_not_conserved_without_inertia_rate(af):
    # the paper's Eq. 2 (inertia_rate=False) drops -J' omega: momentum drifts by about
    # |J'| / |J| * T ~ 10 %, many orders above the integrator error
    _, drift = _momentum_drift(af, RATES, PlantOptions(inertia_rate=False), False)
    assert drift > 1e-3


def test_momentum_with_internal_momentum(af):
    # exact: with H_a, the plant conserves R (J omega + H_a)
    _, drift = _momentum_drift(af, RATES, PlantOptions(internal_momentum=True), True)
    assert drift < 1e-10  # as above
    # and then R J omega alone is not conserved (H_a matters)
    _, drift_body = _momentum_drift(af, RATES, PlantOptions(internal_momentum=True), False)
    assert drift_body > 1e-3


# ---------------------------------------------------------------------------------------------
# RK4 against a tight adaptive solver


def test_rk4_matches_dop853(af):
    from scipy.integrate import solve_ivp

    # lagged rotors (30 ms) so the rotor-speed ODE is exercised too
    af = af.with_options(rotor_time_constant=jnp.asarray(0.03, jnp.float64))
    theta = jnp.deg2rad(jnp.array([30.0, 50.0, 40.0, 60.0]))
    w_h = hover(af, theta)
    s0 = initial_state(
        af,
        theta,
        vel_w=jnp.array([1.0, 0.0, -0.5]),
        euler=jnp.array([0.1, -0.05, 0.3]),
        omega_b=jnp.array([0.5, -0.4, 0.3]),
        rotor_speed=w_h * 0.95,
    )
    inp = inp_of(
        w_h * jnp.array([1.02, 0.98, 1.01, 0.99]),
        rate=jnp.array([0.3, -0.2, 0.25, -0.1]),
        force=jnp.array([0.1, -0.05, 0.2]),
        torque=jnp.array([1e-3, -2e-3, 5e-4]),
        chan=jnp.array([0.5, -0.3, 0.2]),
    )
    y0, unravel = ravel_pytree(s0)
    rhs = jax.jit(lambda y: ravel_pytree(mq.dynamics(unravel(y), inp, af))[0])
    ref = solve_ivp(
        lambda t, y: np.asarray(rhs(jnp.asarray(y))),
        (0.0, 1.0),
        np.asarray(y0),
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
    )
    assert ref.success
    y_ref = ref.y[:, -1]
    errs = {}
    for dt in (DT, 2 * DT):
        end = index(run(s0, inp, af, round(1.0 / dt), dt, PlantOptions()), -1)
        errs[dt] = np.abs(np.asarray(ravel_pytree(end)[0]) - y_ref)
    # error relative to max(|y|, 1) (positions, speeds, rotor speeds O(1e3) rad/s): RK4's
    # global error at 1 kHz is ~ T (|lambda| dt)^4 ~ 1e-10 here (observed 1.5e-10); DOP853 at
    # rtol 1e-12 is two orders tighter, so 1e-9 tests the integrator, not the reference
    scale = np.maximum(np.abs(y_ref), 1.0)
    assert np.max(errs[DT] / scale) < 1e-9
    # fourth order: halving the step divides the error by about 2^4 = 16
    ratio = np.max(errs[2 * DT] / scale) / np.max(errs[DT] / scale)
    assert 8 < ratio < 32


# ---------------------------------------------------------------------------------------------
# Batching and jit


def test_vmap_step_equals_looped(af):
    rng = np.random.default_rng(5)
    thetas = jnp.asarray(rng.uniform(0.1, 1.4, (4, 4)))
    omegas = jnp.asarray(rng.normal(size=(4, 3)))
    states = jax.vmap(lambda t, w: initial_state(af, t, omega_b=w))(thetas, omegas)
    cmds = jnp.asarray(rng.uniform(1000, 1400, (4, 4)))
    rates = jnp.asarray(rng.uniform(-0.5, 0.5, (4, 4)))
    inps = jax.vmap(inp_of)(cmds, rates)
    batch = jax.jit(jax.vmap(lambda s, i: mq.rk4_step(s, i, DT, af)))(states, inps)
    for k in range(4):
        one = step(index(states, k), index(inps, k), DT, af)
        for a, b in zip(
            jax.tree_util.tree_leaves(index(batch, k)), jax.tree_util.tree_leaves(one), strict=True
        ):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-13, atol=1e-15)


def test_jit_equals_eager(af):
    theta = jnp.deg2rad(jnp.array([20.0, 50.0, 70.0, 35.0]))
    s0 = initial_state(
        af, theta, euler=jnp.array([0.1, 0.2, 0.3]), omega_b=jnp.array([0.5, -0.2, 0.1])
    )
    inp = inp_of(jnp.array([1200.0, 1250.0, 1180.0, 1300.0]), jnp.array([0.2, -0.1, 0.3, 0.0]))
    eager = mq.rk4_step(s0, inp, DT, af)
    jitted = step(s0, inp, DT, af)
    for a, b in zip(
        jax.tree_util.tree_leaves(eager), jax.tree_util.tree_leaves(jitted), strict=True
    ):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-13, atol=1e-15)


def test_quaternion_stays_unit(af):
    s0 = initial_state(af, THETA0, omega_b=OMEGA0 * 3)
    traj = run(s0, inp_of(jnp.zeros(4), RATES), af, 500, DT, PlantOptions())
    np.testing.assert_allclose(np.linalg.norm(np.asarray(traj.quat_wb), axis=-1), 1.0, atol=1e-14)


def test_plant_input_zeros_and_wrench(af, x_theta):
    w = hover(af, x_theta)
    inp = PlantInput.zeros(w)
    np.testing.assert_array_equal(np.asarray(inp.arm_rate), 0.0)
    s = initial_state(af, x_theta, rotor_speed=w)
    # exact: hover wrench [m g, 0, 0, 0]
    np.testing.assert_allclose(np.asarray(mq.plant.wrench(af, s)), [0.54 * G, 0, 0, 0], atol=1e-14)


# ---------------------------------------------------------------------------------------------
# Actuator models (morphquad.actuators)


def test_servo_rate_limits_and_no_overshoot(af):
    from morphquad.actuators import servo_rate

    deg = np.deg2rad
    rmax = deg(45.0)  # docs/paper-notes.md section 3: 45 deg/s
    theta = jnp.asarray(deg([10.0, 80.0, 45.0, 89.0]))
    cmd = jnp.asarray(deg([80.0, 10.0, 45.02, 120.0]))
    # dt = 1 ms: far commands move at the rate limit; 0.02 deg away is reached in one sample
    r = np.asarray(servo_rate(af, theta, cmd, 1e-3))
    np.testing.assert_allclose(r[:2], [rmax, -rmax], rtol=1e-14)
    np.testing.assert_allclose(r[2], deg(0.02) / 1e-3, rtol=1e-9)  # exact, up to deg rounding
    np.testing.assert_allclose(r[3], rmax, rtol=1e-14)  # command above the 90 deg limit
    # dt = 0.1 s: 1 deg to the limit at 10 deg/s lands exactly on 90 deg, never beyond
    r = np.asarray(servo_rate(af, theta, cmd, 0.1))
    np.testing.assert_allclose(theta[3] + 0.1 * r[3], deg(90.0), rtol=1e-14)


def test_servo_first_order_lag(af):
    from morphquad.actuators import servo_rate

    lagged = af.with_options(servo_time_constant=jnp.asarray(0.2, jnp.float64))
    theta = jnp.asarray(np.deg2rad([40.0] * 4))
    cmd = jnp.asarray(np.deg2rad([41.0, 39.0, 80.0, 0.0]))
    r = np.asarray(servo_rate(lagged, theta, cmd, 1e-3))
    # (cmd - theta) / tau_s = +-5 deg/s for the small steps; the large ones hit 45 deg/s
    np.testing.assert_allclose(r, np.deg2rad([5.0, -5.0, 45.0, -45.0]), rtol=1e-12)


def test_rotor_thrust_and_clip(af):
    from morphquad.actuators import clip_rotor_speed, rotor_thrusts

    w = jnp.array([-10.0, 1000.0, 2900.0, 3500.0])
    np.testing.assert_allclose(np.asarray(clip_rotor_speed(af, w)), [0.0, 1000.0, 2900.0, 2900.0])
    # f_i = c_t eta_i w_i^2
    np.testing.assert_allclose(np.asarray(rotor_thrusts(af, w))[1], 9.0e-7 * 1e6, rtol=1e-15)
