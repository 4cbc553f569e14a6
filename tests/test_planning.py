"""The gap planner (morphquad.planning): footprints at an attitude, shapes, timing, trajectory.

Expected values are computed by hand from the default airframe's numbers (hinges at
(+-0.035, +-0.035) m, arms l = 0.13 m, propeller radius r = 0.0635 m, coplanar tolerance
0.01 m, arm range 0..90 deg, servo 45 deg/s) or by an independent computation (dense points on
the parts, a different parameterisation of the minimum-snap problem, the servo model integrated
sample by sample).
"""

from __future__ import annotations

import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import morphquad as mq
from morphquad.actuators import servo_rate
from morphquad.airframe import footprint, mass_properties, propeller_clearance
from morphquad.config.scenario import Scenario
from morphquad.errors import ConfigError
from morphquad.planning import (
    GAP_EXAMPLES,
    Gap,
    PiecewiseMorph,
    PiecewisePolynomial,
    PlanLimits,
    PlanningError,
    ServoTiming,
    footprint_extent,
    min_snap,
    passage_attitudes,
    plan_from_config,
    plan_gap_traversal,
    plan_to_scenario,
    servo_morph_time,
)

H, L, R, T_DISC = 0.035, 0.13, 0.0635, 0.01
X_HALF = H + L * math.sin(math.pi / 4) + R  # X shape: motor at (h + l/sqrt 2) plus the radius
H_HALF_Y = H + R  # H shape: motors at y = +-h
H_HALF_X = H + L + R  # H shape: motors at x = +-(h + l)
# the narrowest fold (a, 90 - a, a, 90 - a) whose front discs do not overlap: the discs' centres
# 2 (h + l sin a) apart must be >= 2 r, so sin a* = (r - h) / l and the width is 4 r
FOLD_MIN_DEG = math.degrees(math.asin((R - H) / L))
FOLD_MIN_WIDTH = 4 * R

START = np.array([0.0, 0.0, -1.0])
WALL = (3.0, 0.0, -1.5)
GOAL = np.array([6.0, 0.0, -1.5])


@pytest.fixture(scope="module")
def airframe():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mq.ClearanceWarning)  # the H shape overlaps (known)
        return mq.load_airframe("default")


@pytest.fixture(scope="module")
def slot_plan(airframe):
    # a vertical slot of 300 mm: narrower than the X (381 mm), wider than the H (197 mm)
    gap = Gap(WALL, 0.0, width=0.30, thickness=0.05, kind="vertical_slot")
    return plan_gap_traversal(airframe, gap, START, GOAL, margin=0.01)


def _level() -> np.ndarray:
    return np.eye(3)[None]


def _roll(phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]])


# ------------------------------------------------------------------------------ footprints


def test_footprint_half_widths_of_the_x_and_h_shapes(airframe):
    # by hand (module constants); the CoG is at the origin by symmetry of both shapes
    lat = np.array([0.0, 1.0, 0.0])
    lo, hi = footprint_extent(airframe, np.deg2rad([45.0] * 4), _level(), lat)
    np.testing.assert_allclose([float(lo[0]), float(hi[0])], [-X_HALF, X_HALF], atol=1e-12)
    theta_h = np.deg2rad([0.0, 90.0, 0.0, 90.0])
    lo, hi = footprint_extent(airframe, theta_h, _level(), lat)
    np.testing.assert_allclose([float(lo[0]), float(hi[0])], [-H_HALF_Y, H_HALF_Y], atol=1e-12)
    _, hi_x = footprint_extent(airframe, theta_h, _level(), np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(float(hi_x[0]), H_HALF_X, atol=1e-12)


def test_rolled_footprint_matches_the_closed_form(airframe):
    # a disc of radius r and thickness t rolled by phi: half-extent r cos phi + t/2 sin phi, its
    # centre (|y| = h + l/sqrt 2, z = 0) at |y| cos phi: the X shape's lateral half-width
    phi = math.radians(5.0)
    expected = (
        (H + L / math.sqrt(2)) * math.cos(phi) + R * math.cos(phi) + T_DISC / 2 * math.sin(phi)
    )
    _, hi = footprint_extent(airframe, np.deg2rad([45.0] * 4), _roll(phi), np.array([0, 1.0, 0]))
    np.testing.assert_allclose(float(hi[0]), expected, atol=1e-12)


def _dense_points(airframe, theta, n=3600):
    """Points on the discs' rims (both faces), arm stadium outlines and body box corners, from CoG."""
    fp = footprint(airframe, theta)
    cog = np.asarray(mass_properties(airframe, theta).cog)
    ang = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    circle = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], -1)
    pts = []
    t = float(fp.disc_thickness)
    for c, r in zip(np.asarray(fp.disc_center), np.asarray(fp.disc_radius), strict=True):
        for dz in (-t / 2, t / 2):
            pts.append(c + r * circle + [0.0, 0.0, dz])
    w = float(fp.arm_width)
    for a, e in zip(np.asarray(fp.arm_start), np.asarray(fp.arm_end), strict=True):
        for s in np.linspace(0.0, 1.0, 11):
            for dz in (-w / 2, w / 2):
                pts.append(a + s * (e - a) + w / 2 * circle + [0.0, 0.0, dz])
    half = np.asarray(fp.body_box_size) / 2
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    pts.append(np.asarray(fp.body_box_center) + signs * half)
    return np.concatenate(pts) - cog


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
@pytest.mark.parametrize("with_solids", [False, True])
def test_tilted_extent_matches_dense_points(airframe, with_solids):
    # independent: the extremes of points sampled on every part (rim spacing 0.1 deg: the
    # sampled extreme is within r (1 - cos 0.05 deg) = 2.4e-8 m of the exact one)
    af = airframe
    if with_solids:
        af = airframe.with_options(
            arm_width=jnp.asarray(0.012), body_box=jnp.array([0.09, 0.07, 0.04])
        )
    theta = np.deg2rad([10.0, 70.0, 35.0, 80.0])  # asymmetric: the CoG is off the origin
    rots = passage_attitudes(math.radians(12.0), math.radians(3.0), n_tilt=3, n_direction=7)
    pts = _dense_points(af, theta)
    for axis in np.eye(3):
        lo, hi = footprint_extent(af, theta, rots, axis)
        proj = np.einsum("mij,pj,i->mp", rots, pts, axis)
        np.testing.assert_allclose(np.asarray(hi), proj.max(-1), atol=1e-7)
        np.testing.assert_allclose(np.asarray(lo), proj.min(-1), atol=1e-7)


def test_passage_attitudes_are_rotations_within_the_tilt():
    rots = passage_attitudes(math.radians(5.0), math.radians(2.0))
    np.testing.assert_allclose(
        np.einsum("mki,mkj->mij", rots, rots), np.broadcast_to(np.eye(3), rots.shape), atol=1e-12
    )
    tilt = np.degrees(np.arccos(np.clip(rots[:, 2, 2], -1, 1)))
    assert tilt.max() == pytest.approx(5.0, abs=1e-9)
    np.testing.assert_allclose(rots[0], np.eye(3))


# ------------------------------------------------------------------------------ shape choice


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_slot_between_the_h_and_x_spans_gives_a_fold_that_fits(slot_plan, airframe):
    p = slot_plan
    assert 2 * X_HALF > 0.30 > 2 * H_HALF_Y  # the case: X too wide, H would fit but overlaps
    assert p.min_clearance >= p.margin
    assert p.shape.width <= 0.30 - 2 * p.margin
    # the chosen shape does not overlap itself, and is the doubly symmetric fold near a*
    assert float(propeller_clearance(airframe, p.shape.arm_angles).min_clearance) >= 0
    deg = p.shape.arm_angles_deg
    np.testing.assert_allclose(deg[[0, 2]], 90.0 - deg[[1, 3]], atol=1e-9)
    # the family's grid has 0.5 deg steps: the best is the first step above a* (12.66 deg)
    assert FOLD_MIN_DEG <= deg[0] <= FOLD_MIN_DEG + 0.5
    # its width: at least 2 (h + l sin a + r) rolled by 5 deg (closed form, as above); over
    # the whole tilt cone, independently, the spread of dense points on its discs (oblique
    # tilts add x (1 - cos 5 deg) / 2 per side)
    phi = math.radians(5.0)
    a = math.radians(deg[0])
    rolled = 2 * ((H + L * math.sin(a) + R) * math.cos(phi) + T_DISC / 2 * math.sin(phi))
    assert p.shape.width >= rolled - 1e-12
    pts = _dense_points(airframe, p.shape.arm_angles)
    lat = np.einsum("mj,pj->mp", passage_attitudes(phi)[:, 1, :], pts)
    width = np.max(lat.max(-1)) - np.min(lat.min(-1))
    np.testing.assert_allclose(p.shape.width, width, atol=1e-7)  # rim sampling, see above


def test_too_narrow_an_opening_is_refused_with_the_narrowest_footprint(airframe):
    gap = Gap(WALL, 0.0, width=0.22, thickness=0.05, kind="vertical_slot")
    with pytest.raises(PlanningError, match="narrowest reachable footprint") as info:
        plan_gap_traversal(airframe, gap, START, GOAL, margin=0.01)
    err = info.value
    assert err.reason == "opening" and err.field == "gap.width"
    # the narrowest fold is 4 r = 254 mm wide (by hand), a little narrower when tilted (cos 5
    # deg) and wider on the family's 0.5 deg grid (< 2 l cos(a*) 0.5 deg = 2.2 mm)
    assert FOLD_MIN_WIDTH * math.cos(math.radians(5)) + 0.02 - 1e-9 <= err.needed
    assert err.needed <= FOLD_MIN_WIDTH + 0.02 + 2.3e-3
    assert err.available == 0.22
    assert f"{1e3 * err.needed:.1f} mm" in str(err)


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_window_requiring_a_partial_fold(airframe):
    # 340 mm wide: the X (381 mm) does not fit, a partial fold does
    gap = Gap(WALL, 0.0, width=0.34, height=0.25, thickness=0.05, kind="window")
    least = plan_gap_traversal(airframe, gap, START, GOAL, objective="inertia")
    most = plan_gap_traversal(airframe, gap, START, GOAL, objective="clearance")
    assert least.min_clearance >= least.margin and most.min_clearance >= most.margin
    a = least.shape.arm_angles_deg
    assert not np.allclose(a, 45.0) and least.shape.inertia_change < most.shape.inertia_change
    # the least fold is just narrow enough: within one family step (0.5 deg, < 1.2 mm per side)
    assert least.shape.lateral_clearance - least.margin < 1.2e-3
    assert most.shape.clearance > least.shape.clearance
    # the vertical extent is bounded too: discs tilted by 5 deg (x sin 5 + r sin 5 + t/2 cos 5)
    assert least.shape.vertical_clearance < 0.125


def test_window_too_low_is_refused_on_its_height(airframe):
    gap = Gap(WALL, 0.0, width=0.6, height=0.05, thickness=0.05, kind="window")
    with pytest.raises(PlanningError, match="height") as info:
        plan_gap_traversal(airframe, gap, START, GOAL)
    assert info.value.field == "gap.height"


def test_a_user_objective_is_maximised(airframe):
    gap = Gap(WALL, 0.0, width=0.34, height=0.25, thickness=0.05, kind="window")
    seen = {}

    def prefer_small_jzz(theta, clearance, mp):
        seen["n"] = theta.shape[0]
        return -np.asarray(mp.inertia)[:, 2, 2]

    p = plan_gap_traversal(airframe, gap, START, GOAL, objective=prefer_small_jzz)
    # independent: J_zz of the chosen shape is the least over every fitting candidate shown
    jzz = float(mass_properties(airframe, p.shape.arm_angles).inertia[2, 2])
    assert seen["n"] > 1 and p.shape.score == pytest.approx(-jzz)
    assert all(alt.score <= p.shape.score for alt in p.alternatives)


def test_bad_arguments_are_refused(airframe):
    with pytest.raises(ConfigError, match="gap.width"):
        Gap(WALL, 0.0, width=0.0, kind="vertical_slot")
    with pytest.raises(ConfigError, match="gap.kind"):
        Gap(WALL, 0.0, width=0.3, kind="door")  # type: ignore[arg-type]
    gap = Gap(WALL, 0.0, width=0.3)
    with pytest.raises(ConfigError, match="objective"):
        plan_gap_traversal(airframe, gap, START, GOAL, objective="fastest")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="speed"):
        plan_gap_traversal(airframe, gap, START, GOAL, speed=0.0)
    with pytest.raises(PlanningError, match="start") as info:
        plan_gap_traversal(airframe, gap, [2.9, 0.0, -1.5], GOAL)
    assert info.value.reason == "geometry"


# ------------------------------------------------------------------------------ trajectory


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_the_passage_is_straight_level_and_at_constant_speed(slot_plan):
    p = slot_plan
    ref = p.reference
    n = np.array([1.0, 0.0, 0.0])  # the wall's yaw is 0
    ts = np.linspace(p.t_pass_in, p.t_pass_out, 201)
    out = jax.vmap(ref)(jnp.asarray(ts))
    pos, vel, acc = (np.asarray(x) for x in (out.pos_w, out.vel_w, out.acc_w))
    # on the wall's axis (y = 0, z = the opening's centre) ...
    np.testing.assert_allclose(pos[:, 1:], np.broadcast_to([0.0, -1.5], (201, 2)), atol=1e-12)
    # ... level, at the passage speed, unaccelerated
    np.testing.assert_allclose(vel, np.broadcast_to(p.speed * n, (201, 3)), atol=1e-12)
    np.testing.assert_allclose(acc, 0.0, atol=1e-12)
    # the footprint meets the wall inside the straight segment
    assert p.t_pass_in < p.t_front < p.t_exit < p.t_pass_out
    # at t_front the footprint's front is the margin before the front face (x = 3 - 0.025 m):
    # the front over the tilt cone from dense points on the parts (independent of the
    # support functions; >= h + l cos a + r, the level front of motor 1)
    pts = _dense_points(slot_plan.airframe, p.shape.arm_angles)
    front = np.max(np.einsum("mj,pj->mp", passage_attitudes(p.tilt)[:, 0, :], pts))
    assert front >= H + L * math.cos(math.radians(p.shape.arm_angles_deg[0])) + R
    x_front = float(ref(p.t_front).pos_w[0]) + front
    np.testing.assert_allclose(x_front, WALL[0] - 0.025 - p.margin, atol=1e-7)  # rim sampling
    np.testing.assert_allclose(np.asarray(ref(0.0).pos_w), START, atol=1e-12)
    np.testing.assert_allclose(np.asarray(ref(p.duration).pos_w), GOAL, atol=1e-12)
    assert float(ref.yaw) == 0.0


def _segment_derivatives(ref: PiecewisePolynomial, k: int, u: float, order: int) -> np.ndarray:
    """Derivative of segment ``k`` at normalised time ``u``, from its coefficients (numpy)."""
    c = np.asarray(ref.coeffs[k])
    span = float(ref.knots[k + 1] - ref.knots[k])
    poly = [np.polynomial.Polynomial(c[:, i]) for i in range(3)]
    return np.array([p.deriv(order)(u) if order else p(u) for p in poly]) / span**order


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_the_reference_is_continuous_up_to_snap_at_the_knots(slot_plan):
    ref = slot_plan.reference
    for k in range(ref.coeffs.shape[0] - 1):
        for order in range(5):
            left = _segment_derivatives(ref, k, 1.0, order)
            right = _segment_derivatives(ref, k + 1, 0.0, order)
            # relative to the largest value of the derivative (rounding in the KKT solve)
            scale = max(1.0, np.abs(left).max())
            np.testing.assert_allclose(
                left, right, atol=1e-8 * scale, err_msg=f"knot {k}, order {order}"
            )


def test_min_snap_rest_to_rest_is_the_degree_7_polynomial():
    # rest to rest with velocity, acceleration and jerk zero and the snap free: the Euler-
    # Lagrange equation p^(8) = 0 gives 35 u^4 - 84 u^5 + 70 u^6 - 20 u^7 (exact)
    d = np.array([2.0, -1.0, 0.5])
    c = min_snap(np.stack([np.zeros(3), d]), [1.7], np.zeros((3, 3)), np.zeros((3, 3)))
    expected = np.zeros(10)
    expected[4:8] = [35.0, -84.0, 70.0, -20.0]
    # coefficients up to 84 |d| = 168; the degree-9 solve's rounding is ~1e-11 of that
    np.testing.assert_allclose(c[0], expected[:, None] * d, atol=1e-8)


def test_min_snap_two_segments_against_an_independent_optimisation():
    # independent: each segment is the degree-9 polynomial fixed by position and derivatives
    # 1..4 at its ends; minimise over the interior knot's derivatives (the cost recovered from evaluations), the snap
    # integrated by Gauss-Legendre quadrature
    w = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, -0.5], [3.0, 1.0, 0.0]])
    t = np.array([1.2, 2.0])
    zero = np.zeros((4, 3))
    c = min_snap(w, t, zero, zero)
    x, g = np.polynomial.legendre.leggauss(20)
    u = 0.5 * (x + 1)

    def segment(p0, d0, p1, d1, span):
        rows, rhs = [], []
        for m in range(5):
            for uu, val in ((0.0, p0 if m == 0 else d0[m - 1]), (1.0, p1 if m == 0 else d1[m - 1])):
                j = np.arange(10)
                f = np.array([math.perm(int(jj), m) for jj in j], float)
                rows.append(f * uu ** np.maximum(j - m, 0) / span**m)
                rhs.append(val)
        return np.linalg.solve(np.array(rows), np.array(rhs))

    def cost(free, axis):
        mid = free.reshape(4)
        total = 0.0
        for k, (a, b) in enumerate(((w[0, axis], w[1, axis]), (w[1, axis], w[2, axis]))):
            d0 = zero[:, axis] if k == 0 else mid
            d1 = mid if k == 0 else zero[:, axis]
            co = segment(a, d0, b, d1, t[k])
            snap = np.polynomial.Polynomial(co).deriv(4)(u) / t[k] ** 4
            total += 0.5 * t[k] * np.sum(g * snap**2)
        return total

    for axis in range(3):
        # the cost is quadratic in the 4 free derivatives: recover it exactly from evaluations
        # (cost(0), cost(e_i), cost(e_i + e_j)) and solve its normal equations
        f0 = cost(np.zeros(4), axis)
        eye = np.eye(4)
        fi = np.array([cost(eye[i], axis) for i in range(4)])
        hess = np.array(
            [[cost(eye[i] + eye[j], axis) - fi[i] - fi[j] + f0 for j in range(4)] for i in range(4)]
        )
        grad = fi - f0 - 0.5 * np.diag(hess)
        best = np.linalg.solve(hess, -grad)
        ref = PiecewisePolynomial(np.r_[0, np.cumsum(t)], c)
        mine = np.array([_segment_derivatives(ref, 0, 1.0, m)[axis] for m in range(1, 5)])
        # two solves of ill-conditioned (degree-9) systems: agreement to ~1e-7 relative
        np.testing.assert_allclose(mine, best, rtol=1e-6, atol=1e-8)


def test_feasibility_refuses_an_over_aggressive_request(airframe):
    gap = Gap(WALL, 0.0, width=0.30)
    # 6 m/s through the slot from 0.4 m before the straight segment: v^2 / (2 d) > 45 m/s^2
    start = np.array([2.3, 0.0, -1.5])
    with pytest.raises(PlanningError, match="peak tilt") as info:
        plan_gap_traversal(airframe, gap, start, GOAL, speed=6.0, lead_in=0.05)
    assert info.value.reason == "dynamics" and info.value.needed > 1.0
    # the same request at 1 m/s is planned, within the limits
    p = plan_gap_traversal(airframe, gap, start - [1.0, 0, 0], GOAL)
    assert math.degrees(p.peak_tilt) <= PlanLimits().max_tilt_deg
    assert p.peak_thrust <= PlanLimits().thrust_fraction * p.thrust_max
    # a given approach time that is too short is refused
    with pytest.raises(PlanningError, match="approach"):
        plan_gap_traversal(airframe, gap, START, GOAL, approach_time=0.3)


# ------------------------------------------------------------------------------ servo timing


def _integrate_servo(af, morph, theta0, t_end, dt=1e-3):
    """The simulator's servo loop: theta += dt servo_rate(theta, morph(t + dt)), sample by sample."""
    ts = np.arange(0.0, t_end, dt)
    cmds = np.asarray(jax.vmap(morph)(jnp.asarray(ts + dt)))
    theta = np.asarray(theta0, float).copy()
    out = np.empty((ts.size + 1, 4))
    out[0] = theta
    rate_fn = jax.jit(lambda th, c: servo_rate(af, th, c, dt))
    for k in range(ts.size):
        theta = theta + dt * np.asarray(rate_fn(theta, cmds[k]))
        out[k + 1] = theta
    return np.r_[ts, t_end], out


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
@pytest.mark.parametrize("tau", [0.0, 0.05])
def test_the_morph_finishes_before_the_wall_in_the_servo_model(airframe, tau):
    af = airframe.with_options(servo_time_constant=jnp.asarray(tau))
    gap = Gap(WALL, 0.0, width=0.30)
    p = plan_gap_traversal(af, gap, START, GOAL)
    t, theta = _integrate_servo(af, p.morph, p.start_arm_angles, p.t_exit)
    err = np.abs(theta - p.shape.arm_angles).max(-1)
    tol = ServoTiming().tolerance
    # the servo has arrived (within the tolerance) by t_morph_end, settle_time before the front
    # reaches the wall; a sample of slack for the discretisation (dt = 1 ms)
    arrived = t[np.argmax(err <= tol)]
    assert arrived <= p.t_morph_end + 1e-3
    assert np.all(err[t >= p.t_morph_end + 1e-3] <= tol)
    assert p.t_morph_end + ServoTiming().settle_time <= p.t_front + 1e-12
    # the analytic arrival matches the integrated one: Euler with dt = 1 ms vs the exact lag
    # solution differ by O(dt) (here < 5 ms)
    assert abs(arrived - p.t_morph_end) < 5e-3
    # the morph back starts when the rear is clear and returns to the start shape
    assert p.t_morph_back_start == p.t_exit
    np.testing.assert_allclose(np.asarray(p.morph(p.duration)), p.end_arm_angles, atol=1e-12)


def test_servo_morph_time_by_hand(airframe):
    # 32 deg at 45 deg/s without lag: 0.7111 s; with a lag of 50 ms the end error of the ramp
    # r tau (1 - exp(-T/tau)) decays to 0.1 deg after tau ln(e / 0.1 deg)
    a, b = np.deg2rad([45.0] * 4), np.deg2rad([13.0, 77.0, 13.0, 77.0])
    servo = ServoTiming()
    cmd, arrive = servo_morph_time(airframe, a, b, servo)
    assert cmd == pytest.approx(32 / 45) and arrive == cmd
    lagged = ServoTiming(time_constant=0.05)
    cmd, arrive = servo_morph_time(airframe, a, b, lagged)
    e = math.radians(45) * 0.05 * (1 - math.exp(-cmd / 0.05))
    assert arrive == pytest.approx(cmd + 0.05 * math.log(e / math.radians(0.1)))


def test_a_morph_without_time_is_refused_with_the_numbers(airframe):
    gap = Gap(WALL, 0.0, width=0.30)
    slow = ServoTiming(rate_max=math.radians(5.0))  # 32 deg at 5 deg/s: 6.4 s
    with pytest.raises(PlanningError, match="the servo needs 6.4") as info:
        plan_gap_traversal(airframe, gap, START, GOAL, servo=slow, hold=0.0)
    assert info.value.reason == "servo"
    assert info.value.needed == pytest.approx(32 / 5, abs=0.11)  # family step 0.5 deg / 5 deg/s
    assert info.value.available < info.value.needed


def test_piecewise_morph_is_jittable_and_its_rate_is_the_derivative():
    a = np.deg2rad([[45.0] * 4, [13.0, 77.0, 13.0, 77.0], [13.0, 77.0, 13.0, 77.0], [45.0] * 4])
    for profile in ("linear", "quintic"):
        m = PiecewiseMorph([1.0, 2.0, 3.0, 3.5], a, profile)
        ts = jnp.array([0.5, 1.3, 2.5, 3.2, 4.0])
        vals = jax.jit(jax.vmap(m))(ts)
        np.testing.assert_allclose(vals[0], a[0]) and np.testing.assert_allclose(vals[-1], a[-1])
        h = 1e-6
        fd = (jax.vmap(m)(ts + h) - jax.vmap(m)(ts - h)) / (2 * h)  # central difference
        np.testing.assert_allclose(jax.vmap(m.rate)(ts), fd, atol=1e-6)


# ------------------------------------------------------------------------------ scenario


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_plan_to_scenario(slot_plan):
    s = plan_to_scenario(slot_plan, Scenario(name="gap", dt=2e-3))
    assert s.reference is slot_plan.reference and s.morph is slot_plan.morph
    assert s.initial.pos_w == tuple(START) and s.initial.euler == (0.0, 0.0, 0.0)
    assert s.duration == slot_plan.duration and s.dt == 2e-3 and s.name == "gap"


@pytest.mark.slow
def test_a_planned_slot_traversal_flown_in_closed_loop_keeps_its_clearance(airframe, slot_plan):
    # independent replay: the logged CoG, attitude and arm angles of a simulated run placed
    # dense rim points of the real discs in the world; those inside the wall's slab
    # (|x - 3| <= 0.025 m) must stay inside the 300 mm slot (|y| < 0.15 m)
    from morphquad.frames import rotmat_from_euler

    s = plan_to_scenario(slot_plan, Scenario(name="gap", dt=2e-3))
    run = mq.simulate(s)
    assert run.ok
    d = {k: np.asarray(v) for k, v in run.data.items()}
    ang = np.linspace(0.0, 2 * np.pi, 720, endpoint=False)
    circle = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], -1)
    worst = np.inf
    for k in np.flatnonzero(np.abs(d["pos_w"][:, 0] - WALL[0]) < 0.35):
        fp = footprint(airframe, d["arm_angle"][k])
        rim = (
            np.asarray(fp.disc_center)[:, None] + np.asarray(fp.disc_radius)[:, None, None] * circle
        )
        world = (
            d["pos_w"][k]
            + (rim.reshape(-1, 3) - d["cog"][k]) @ np.asarray(rotmat_from_euler(d["euler"][k])).T
        )
        inside = np.abs(world[:, 0] - WALL[0]) <= 0.025
        if inside.any():
            worst = min(worst, float(np.min(0.15 - np.abs(world[inside, 1]))))
    # the plan predicts 21.9 mm at a 5 deg tilt; the flown run keeps more than the margin
    assert slot_plan.margin < worst < 0.15


# ------------------------------------------------------------------------------ [plan] table


@pytest.mark.parametrize("name", sorted(GAP_EXAMPLES))
def test_the_built_in_gap_requests(airframe, name):
    ex = GAP_EXAMPLES[name]
    if ex.refused:
        with pytest.raises(PlanningError, match="narrowest reachable footprint"):
            plan_from_config(ex.plan, airframe, [ex.wall])
        return
    p = plan_from_config(ex.plan, airframe, [ex.wall])
    assert p.min_clearance >= p.margin
    deg = p.shape.arm_angles_deg
    assert not np.allclose(deg, 45.0)  # both need a fold: the X is 381 mm wide (by hand)
    if name == "gap-window":
        # a partial fold of the symmetric family, just narrow enough: the level half-width
        # h + l sin a + r = (0.34 - 2 x 0.01) / 2 gives a = 28.2 deg (by hand); the tilt cone
        # and the family's 0.5 deg steps move it by less than 1 deg
        a_hand = math.degrees(math.asin((0.16 - H - R) / L))
        np.testing.assert_allclose(deg, [deg[0], 90 - deg[0], deg[0], 90 - deg[0]])
        assert abs(deg[0] - a_hand) < 1.0 and FOLD_MIN_DEG < deg[0] < 45.0


def test_plan_table_keys_are_checked(airframe):
    ex = GAP_EXAMPLES["gap-slot"]
    with pytest.raises(ConfigError, match="did you mean 'margin_m'"):
        plan_from_config({**ex.plan, "margin": 0.01}, airframe, [ex.wall])
    with pytest.raises(ConfigError, match="plan.wall"):
        plan_from_config({**ex.plan, "wall": 2}, airframe, [ex.wall])
    with pytest.raises(ConfigError, match="plan.goal_m"):
        plan_from_config({"start_m": [0.0, 0.0, -1.5]}, airframe, ex.wall)
    with pytest.raises(ConfigError, match="plan.thrust_fraction"):
        plan_from_config({**ex.plan, "thrust_fraction": 1.5}, airframe, ex.wall)
    # units at the boundary: a servo of 90 deg/s halves the morph time
    fast = plan_from_config({**ex.plan, "servo_rate_deg_s": 90.0}, airframe, ex.wall)
    slow = plan_from_config(ex.plan, airframe, ex.wall)
    np.testing.assert_allclose(
        fast.t_morph_end - fast.t_morph_start, 0.5 * (slow.t_morph_end - slow.t_morph_start)
    )


def test_a_world_wall_is_accepted_as_the_gap(airframe):
    world = pytest.importorskip("morphquad.world")
    wall = world.Wall(center_ned=WALL, yaw=0.0, width=0.30, thickness=0.05, kind="vertical_slot")
    p = plan_gap_traversal(airframe, wall, START, GOAL)
    q = plan_gap_traversal(airframe, Gap(WALL, 0.0, width=0.30, thickness=0.05), START, GOAL)
    np.testing.assert_allclose(p.shape.arm_angles, q.shape.arm_angles)
    assert p.t_front == q.t_front
