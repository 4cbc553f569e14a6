"""Effectiveness matrix and bounded allocation (morphquad.allocation)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import morphquad as mq
from morphquad.allocation import normalized_determinant

CT, CM = 9.0e-7, 1.35e-8  # docs/paper-notes.md section 3
MASS, G = 0.54, 9.81  # 0.30 + 4 (0.02 + 0.04) kg; hover_speeds' default gravity
W_MAX = 2900.0
OMEGA_HOVER_SQ = MASS * G / (4 * CT)  # equal rotors: 4 c_t w^2 = m g

arm_angle = st.floats(0.0, np.pi / 2, allow_nan=False)
arm_vec = st.tuples(arm_angle, arm_angle, arm_angle, arm_angle).map(np.asarray)

_alloc = jax.jit(mq.allocate, static_argnames=("strategy", "rows", "raise_on_singular"))
_matrix = jax.jit(mq.effectiveness_matrix, static_argnames=("rows",))
_hover = jax.jit(mq.hover_speeds)
# jitted wrappers: one compilation instead of op-by-op dispatch keeps the suite fast; the
# eager path is exercised where it matters (the AllocationError test)


def cross2(a, b):
    return a[0] * b[1] - a[1] * b[0]


# ---------------------------------------------------------------------------------------------
# Effectiveness matrix


@given(arm_vec, st.tuples(st.floats(-0.02, 0.02), st.floats(-0.02, 0.02)))
def test_matrix_rows_match_eq13(af, theta, cxy):
    # independent: paper Eq. 13 signed coordinates, tau = (r_i - r_cog) x (-f_i e3),
    # thrust row c_t, yaw row c_m [+1, -1, +1, -1] (Eq. 12)
    cog = np.array([cxy[0], cxy[1], 0.0])
    r = np.asarray(mq.rotor_positions(af, theta)) - cog
    expected = np.stack(
        [np.full(4, CT), -CT * r[:, 1], CT * r[:, 0], CM * np.array([1, -1, 1, -1])]
    )
    m = np.asarray(_matrix(af, jnp.asarray(theta), jnp.asarray(cog)))
    np.testing.assert_allclose(m, expected, rtol=1e-14, atol=1e-25)


def test_default_cog_is_mass_properties_cog(af):
    theta = jnp.deg2rad(jnp.array([0.0, 45.0, 45.0, 45.0]))
    cog = mq.mass_properties(af, theta).cog
    np.testing.assert_allclose(
        np.asarray(mq.effectiveness_matrix(af, theta)),
        np.asarray(mq.effectiveness_matrix(af, theta, cog=cog)),
    )


@given(arm_vec, st.tuples(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05)))
def test_determinant_formula_independent_of_cog(af, theta, cxy):
    # docs/paper-notes.md section 4: det M = -2 c_t^3 c_m [(r1 - r3) x (r2 - r4)] (2-D cross product);
    # verified by cofactor expansion: the thrust and yaw rows make the CoG shift a multiple of
    # the thrust row, which leaves det unchanged
    r = np.asarray(mq.rotor_positions(af, theta))[:, :2]
    expected = -2 * CT**3 * CM * cross2(r[0] - r[2], r[1] - r[3])
    for cog in (np.zeros(3), np.array([cxy[0], cxy[1], 0.0])):
        m = np.asarray(_matrix(af, jnp.asarray(theta), jnp.asarray(cog)))
        # rtol 1e-9: LU of a matrix whose rows differ in scale by ~100 (c_t vs c_t r vs c_m)
        np.testing.assert_allclose(np.linalg.det(m), expected, rtol=1e-9)
    assert expected < 0  # the diagonals keep their orientation over the arm range


def test_normalized_determinant_is_two_in_x(af, x_theta):
    # exact: square X with half-diagonal L = span: |det| = 2 c_t^3 c_m * 4 L^2 / ((2L)^2 c_t^3 c_m)
    m = mq.effectiveness_matrix(af, x_theta)
    np.testing.assert_allclose(float(normalized_determinant(af, m)), 2.0, rtol=1e-10)


def test_right_motors_roll_negative_front_motors_pitch_positive(af):
    # docs/paper-notes.md section 4, FRD: raising the right-hand (+y) motors' thrust gives tau_x < 0,
    # the front (+x) motors' thrust gives tau_y > 0; at X the right motors are 2, 3, front 1, 2
    for deg in ([45.0] * 4, [0.0, 90.0, 0.0, 90.0], [20.0, 60.0, 30.0, 80.0]):
        theta = np.deg2rad(deg)
        m = np.asarray(mq.effectiveness_matrix(af, theta))
        r = np.asarray(mq.rotor_positions(af, theta))
        right = (r[:, 1] > 0).astype(float)
        front = (r[:, 0] > 0).astype(float)
        np.testing.assert_array_equal(right, [0, 1, 1, 0])
        np.testing.assert_array_equal(front, [1, 1, 0, 0])
        w_right = m @ (OMEGA_HOVER_SQ + 1e5 * right)
        w_front = m @ (OMEGA_HOVER_SQ + 1e5 * front)
        w_hover = m @ np.full(4, OMEGA_HOVER_SQ)
        assert w_right[1] - w_hover[1] < 0
        assert w_front[2] - w_hover[2] > 0


def test_yaw_row(af, x_theta):
    # docs/paper-notes.md section 1: [+cm, -cm, +cm, -cm]; motors 1 and 3 give +tau_z
    m = np.asarray(mq.effectiveness_matrix(af, x_theta))
    np.testing.assert_array_equal(m[3], CM * np.array([1.0, -1.0, 1.0, -1.0]))


# ---------------------------------------------------------------------------------------------
# Hover and round trips


@pytest.mark.parametrize("deg", [[45.0] * 4, [0.0, 90.0, 0.0, 90.0]])
def test_hover_equal_speeds(af, deg):
    # symmetry: X and H are symmetric with the CoG at the centre, so zero torque needs equal
    # thrusts, and 4 c_t w^2 = m g
    w = np.asarray(_hover(af, np.deg2rad(deg)))
    np.testing.assert_allclose(w, np.sqrt(OMEGA_HOVER_SQ), rtol=1e-12)


def test_hover_asymmetric_shape_balances_torque(af):
    theta = np.deg2rad([0.0, 45.0, 45.0, 45.0])
    w = np.asarray(_hover(af, theta))
    wr = np.asarray(mq.effectiveness_matrix(af, theta)) @ w**2
    # exact: hover wrench [m g, 0, 0, 0]; torques zero to rounding of O(1e-3 N m) terms
    np.testing.assert_allclose(wr, [MASS * G, 0, 0, 0], rtol=1e-12, atol=1e-15)
    assert np.ptp(w) > 10.0  # unequal speeds once the CoG moves


@given(arm_vec, st.tuples(*[st.floats(0.0, 1.0)] * 4))
def test_round_trip_feasible(af, theta, frac):
    # feasible by construction: F = M Omega with Omega inside [0, w_max^2]
    omega_sq = np.asarray(frac) * W_MAX**2
    m = np.asarray(_matrix(af, jnp.asarray(theta)))
    wrench = m @ omega_sq
    res = _alloc(af, jnp.asarray(theta), jnp.asarray(wrench))
    # rtol 1e-9, atol: M^-1 amplifies rounding by cond(M) ~ 1e3..1e5 over the arm range
    np.testing.assert_allclose(np.asarray(res.achieved), wrench, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.asarray(res.rotor_speed) ** 2, omega_sq, rtol=1e-6, atol=1e-3)
    assert not bool(res.yaw_limited) and not bool(res.thrust_limited)
    np.testing.assert_allclose(float(res.tilt_scale), 1.0)


@given(arm_vec, st.tuples(*[st.floats(0.05, 0.95)] * 4))
def test_unbounded_round_trip(af, theta, frac):
    # the paper's Omega = M^-1 F (Eq. 15) inverts M exactly when the result is non-negative
    omega_sq = np.asarray(frac) * W_MAX**2
    wrench = np.asarray(_matrix(af, jnp.asarray(theta))) @ omega_sq
    res = _alloc(af, jnp.asarray(theta), jnp.asarray(wrench), strategy="unbounded")
    np.testing.assert_allclose(np.asarray(res.achieved), wrench, rtol=1e-9, atol=1e-12)


def test_unbounded_does_not_clip_max(af, x_theta):
    f = 2 * 4 * CT * W_MAX**2  # twice the maximum thrust
    res = _alloc(af, x_theta, np.array([f, 0, 0, 0]), strategy="unbounded")
    np.testing.assert_allclose(np.asarray(res.rotor_speed), np.sqrt(2) * W_MAX, rtol=1e-12)


# ---------------------------------------------------------------------------------------------
# Saturation


def test_yaw_given_up_first(af, x_theta):
    # hover plus a yaw torque beyond what the rotors can give: in X each rotor changes by
    # +-tau_z / (4 c_m), so motors 2 and 4 hit 0 at tau_z = 4 c_m Omega_hover = m g c_m / c_t
    wrench = np.array([MASS * G, 0.01, -0.005, 0.2])
    res = _alloc(af, x_theta, wrench)
    ach = np.asarray(res.achieved)
    # thrust, roll, pitch exact (rounding of O(1) and O(1e-2) values)
    np.testing.assert_allclose(ach[:3], wrench[:3], rtol=1e-10, atol=1e-14)
    assert 0 < ach[3] < wrench[3]
    assert bool(res.yaw_limited)
    assert not bool(res.thrust_limited)
    np.testing.assert_allclose(float(res.tilt_scale), 1.0)
    assert np.any(np.asarray(res.saturated))
    # the reduced yaw is the largest feasible: one rotor sits at a limit
    w2 = np.asarray(res.rotor_speed) ** 2
    assert np.min(np.minimum(w2, W_MAX**2 - w2)) < 1e-6 * W_MAX**2


def test_pure_yaw_limit_is_exact(af, x_theta):
    # exact (see above): with no roll/pitch demand the largest yaw is m g c_m / c_t,
    # with motors 2 and 4 at zero speed and saturated
    res = _alloc(af, x_theta, np.array([MASS * G, 0.0, 0.0, 1.0]))
    np.testing.assert_allclose(float(res.achieved[3]), MASS * G * CM / CT, rtol=1e-10)
    np.testing.assert_array_equal(np.asarray(res.saturated), [False, True, False, True])
    # atol 1e-3 (rad/s)^2 on omega^2: rounding of O(1e6) values near a limit
    np.testing.assert_allclose(np.asarray(res.rotor_speed)[[1, 3]] ** 2, 0.0, atol=1e-3)


def test_large_roll_scales_tilt_keeping_direction(af, x_theta):
    wrench = np.array([MASS * G, 1.0, 0.5, 0.0])
    res = _alloc(af, x_theta, wrench)
    ach = np.asarray(res.achieved)
    s = float(res.tilt_scale)
    assert 0 < s < 1
    np.testing.assert_allclose(ach[0], wrench[0], rtol=1e-12)  # thrust has priority
    np.testing.assert_allclose(ach[1:3], s * wrench[1:3], rtol=1e-9)  # direction kept
    np.testing.assert_allclose(ach[1] / ach[2], 2.0, rtol=1e-9)
    assert not bool(res.thrust_limited)
    # the largest feasible factor: some rotor at a limit
    assert np.any(np.asarray(res.saturated))
    # independent: the largest feasible tilt factor over every yaw torque, by linear
    # programming (scipy linprog, HiGHS): maximise s with 0 <= M^-1 [f, s tx, s ty, z] <= w_max^2
    from scipy.optimize import linprog

    minv = np.linalg.inv(np.asarray(mq.effectiveness_matrix(af, x_theta)))
    base = minv @ np.array([wrench[0], 0, 0, 0])
    a_sz = np.column_stack([minv @ np.array([0, wrench[1], wrench[2], 0]), minv[:, 3]])
    scale = 1e-6  # (rad/s)^2 -> O(1) numbers for the LP
    lp = linprog(
        c=[-1.0, 0.0],
        A_ub=np.vstack([a_sz, -a_sz]) * scale,
        b_ub=np.concatenate([W_MAX**2 - base, base]) * scale,
        bounds=[(0, 1), (None, None)],
    )
    assert lp.success
    # rtol 1e-7: HiGHS' default feasibility tolerance 1e-7 on O(1) scaled constraints
    np.testing.assert_allclose(s, lp.x[0], rtol=1e-7)


def test_thrust_above_max_is_thrust_limited(af, x_theta):
    f = 1.2 * 4 * CT * W_MAX**2
    res = _alloc(af, x_theta, np.array([f, 0.0, 0.0, 0.0]))
    assert bool(res.thrust_limited)
    np.testing.assert_allclose(np.asarray(res.rotor_speed), W_MAX, rtol=1e-12)
    assert np.all(np.asarray(res.saturated))


@given(
    arm_vec,
    st.tuples(
        st.floats(-5.0, 40.0), st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(-0.5, 0.5)
    ),
)
def test_outputs_always_within_limits(af, theta, wrench):
    res = _alloc(af, jnp.asarray(theta), jnp.asarray(wrench))
    w = np.asarray(res.rotor_speed)
    assert np.all(np.isfinite(w))
    assert np.all(w >= 0.0) and np.all(w <= W_MAX * (1 + 1e-12))
    s = float(res.tilt_scale)
    assert 0.0 <= s <= 1.0
    # achieved is what the speeds produce
    m = np.asarray(_matrix(af, jnp.asarray(theta)))
    np.testing.assert_allclose(np.asarray(res.achieved), m @ w**2, rtol=1e-9, atol=1e-12)
    if not bool(res.thrust_limited):
        # thrust has priority whenever it is feasible at all
        np.testing.assert_allclose(float(res.achieved[0]), wrench[0], rtol=1e-9, atol=1e-9)


def test_batched_equals_looped(af):
    rng = np.random.default_rng(7)
    theta = rng.uniform(0, np.pi / 2, (3, 4))
    wr = np.column_stack(
        [
            rng.uniform(3, 8, 3),
            rng.uniform(-0.3, 0.3, 3),
            rng.uniform(-0.3, 0.3, 3),
            rng.uniform(-0.1, 0.1, 3),
        ]
    )
    batch = _alloc(af, theta, wr)
    for i in range(3):
        one = _alloc(af, jnp.asarray(theta[i]), jnp.asarray(wr[i]))
        # on omega^2 with atol 1e-3 (rad/s)^2: a rotor at 0 is sqrt of a rounding residue
        np.testing.assert_allclose(
            np.asarray(batch.rotor_speed[i]) ** 2,
            np.asarray(one.rotor_speed) ** 2,
            rtol=1e-12,
            atol=1e-3,
        )
        assert bool(batch.yaw_limited[i]) == bool(one.yaw_limited)


# ---------------------------------------------------------------------------------------------
# Singular matrix and the paper's rows


def test_singular_raises_eagerly_and_flags_under_jit(af, h_theta):
    # hinge offset 0 (built without validation): in H motors 1 and 2 coincide, so (r1 - r3)
    # and (r2 - r4) are parallel and det M = 0 (docs/paper-notes.md section 1)
    bad = af.with_options(hinge_b=jnp.zeros((4, 3)))
    wrench = np.array([MASS * G, 0.0, 0.0, 0.0])
    with pytest.raises(mq.AllocationError, match="singular"):
        mq.allocate(bad, h_theta, wrench)
    res = jax.jit(lambda a, t, w: mq.allocate(a, t, w))(
        bad, jnp.asarray(h_theta), jnp.asarray(wrench)
    )
    assert bool(res.singular) and bool(res.thrust_limited)
    # documented fallback: equal speeds for the requested thrust
    np.testing.assert_allclose(np.asarray(res.rotor_speed), np.sqrt(OMEGA_HOVER_SQ), rtol=1e-12)
    # the same airframe at X is fine
    ok = _alloc(bad, jnp.deg2rad(jnp.full(4, 45.0)), jnp.asarray(wrench))
    assert not bool(ok.singular)


def test_paper_rows_equal_signed_rows_inside_quadrants(af):
    rng = np.random.default_rng(11)
    for theta in rng.uniform(0, np.pi / 2, (10, 4)):
        # motors stay in their quadrants relative to the CoG over [0, 90] deg (hinge h > |cog|)
        r = np.asarray(mq.rotor_positions(af, theta)) - np.asarray(
            mq.mass_properties(af, theta).cog
        )
        assert np.all(np.sign(r[:, :2]) == [[1, -1], [1, 1], [-1, 1], [-1, -1]])
        np.testing.assert_allclose(
            np.asarray(_matrix(af, jnp.asarray(theta), rows="paper")),
            np.asarray(_matrix(af, jnp.asarray(theta))),
            rtol=1e-15,
        )


def test_paper_rows_break_when_a_motor_crosses_an_axis(af):
    # docs/paper-notes.md C11: arm 1 at -40 deg puts motor 1 at y > 0; Eq. 12's fixed sign pattern then
    # gets the sign of its tau_x entry wrong
    theta = np.deg2rad([-40.0, 45.0, 45.0, 45.0])
    r = np.asarray(mq.rotor_positions(af, theta)) - np.asarray(mq.mass_properties(af, theta).cog)
    assert r[0, 1] > 0
    signed = np.asarray(mq.effectiveness_matrix(af, theta))
    paper = np.asarray(mq.effectiveness_matrix(af, theta, rows="paper"))
    np.testing.assert_allclose(paper[1, 0], -signed[1, 0], rtol=1e-14)
    assert signed[1, 0] < 0  # a motor on the right rolls negative


def test_bad_strategy_and_rows(af, x_theta):
    with pytest.raises(mq.ConfigError, match="strategy"):
        mq.allocate(af, x_theta, np.zeros(4), strategy="greedy")
    with pytest.raises(mq.ConfigError, match="rows"):
        mq.effectiveness_matrix(af, x_theta, rows="unsigned")
    with pytest.raises(mq.ConfigError, match="wrench"):
        mq.allocate(af, x_theta, np.zeros(3))
