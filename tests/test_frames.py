"""Quaternion, rotation-matrix and Euler-angle helpers (morphquad.frames)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from hypothesis import assume, given
from hypothesis import strategies as st

from morphquad import frames

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
quats = (
    st.tuples(finite, finite, finite, finite)
    .filter(lambda q: np.linalg.norm(q) > 0.1)
    .map(lambda q: np.asarray(q) / np.linalg.norm(q))
)
# pitch kept away from +-pi/2 (gimbal lock: the ZYX angles are not unique there)
eulers = st.tuples(st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1)).map(np.asarray)
omegas = st.tuples(st.floats(-5.0, 5.0), st.floats(-5.0, 5.0), st.floats(-5.0, 5.0)).map(np.asarray)


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _hat(w: np.ndarray) -> np.ndarray:
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


@given(quats)
def test_rotmat_is_proper_orthonormal(q):
    # exact: a unit quaternion gives R in SO(3), R R^T = I and det R = +1
    r = np.asarray(frames.quat_to_rotmat(q))
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-14)


@given(quats, quats)
def test_quat_multiply_composes_rotations(p, q):
    # exact: R(p * q) = R(p) R(q) for the Hamilton product
    r_pq = np.asarray(frames.quat_to_rotmat(frames.quat_multiply(p, q)))
    r_p = np.asarray(frames.quat_to_rotmat(p))
    r_q = np.asarray(frames.quat_to_rotmat(q))
    np.testing.assert_allclose(r_pq, r_p @ r_q, atol=1e-14)


@given(eulers)
def test_rotmat_from_euler_equals_rz_ry_rx(e):
    # independent: R = Rz(yaw) Ry(pitch) Rx(roll) built with numpy (frames docstring, ZYX)
    roll, pitch, yaw = e
    expected = _rz(yaw) @ _ry(pitch) @ _rx(roll)
    np.testing.assert_allclose(np.asarray(frames.rotmat_from_euler(e)), expected, atol=1e-14)


@given(eulers)
def test_euler_round_trip(e):
    # exact: euler_from_quat inverts quat_from_euler away from gimbal lock
    back = np.asarray(frames.euler_from_quat(frames.quat_from_euler(e)))
    # atol 1e-9: arcsin near |pitch| = 1.5 amplifies rounding by 1/cos(pitch) ~ 14
    np.testing.assert_allclose(back, e, atol=1e-9)


@given(quats)
def test_quat_euler_quat_round_trip_up_to_sign(q):
    # exact: q and -q are the same rotation, so compare rotation matrices
    q2 = frames.quat_from_euler(frames.euler_from_quat(q))
    np.testing.assert_allclose(
        np.asarray(frames.quat_to_rotmat(q2)), np.asarray(frames.quat_to_rotmat(q)), atol=1e-7
    )  # atol 1e-7: near gimbal lock the arcsin of the pitch loses about half the digits


def test_euler_signs_ned():
    # exact: positive roll tilts body +y (right) down to world +z; positive pitch raises the nose
    r_roll = np.asarray(frames.rotmat_from_euler(np.array([0.3, 0.0, 0.0])))
    assert r_roll[2, 1] > 0
    r_pitch = np.asarray(frames.rotmat_from_euler(np.array([0.0, 0.3, 0.0])))
    assert r_pitch[2, 0] < 0  # body x (nose) gets a negative (up) world z component


@given(eulers)
def test_euler_rate_matrix_times_inverse_is_identity(e):
    w = np.asarray(frames.euler_rate_matrix(e))
    winv = np.asarray(frames.euler_rate_matrix_inv(e))
    # atol 1e-11: W contains 1/cos(pitch) up to ~14 at |pitch| = 1.5
    np.testing.assert_allclose(w @ winv, np.eye(3), atol=1e-11)
    np.testing.assert_allclose(winv @ w, np.eye(3), atol=1e-11)


@given(quats)
def test_euler_rate_matrix_inv_from_quat_equals_the_angle_route(q):
    # reference: W^-1 at the Euler angles of q (sin/cos of the angles), an independent route;
    # within 1e-6 of gimbal lock cos(asin(x)) loses digits there (that case is tested below)
    assume(abs(float(frames.euler_from_quat(q)[1])) < np.pi / 2 - 1e-6)
    expected = np.asarray(frames.euler_rate_matrix_inv(frames.euler_from_quat(q)))
    got = np.asarray(frames.euler_rate_matrix_inv_from_quat(q))
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9)


def test_euler_rate_matrix_inv_from_quat_at_gimbal_lock():
    q = frames.quat_from_euler(jnp.array([0.0, np.pi / 2, 0.3]))  # pitch = 90 deg: roll := 0
    np.testing.assert_allclose(
        frames.euler_rate_matrix_inv_from_quat(q), [[1, 0, -1], [0, 1, 0], [0, 0, 0]], atol=1e-7
    )


@given(st.tuples(st.floats(-3.0, 3.0), st.floats(-1.2, 1.2), st.floats(-3.0, 3.0)), omegas)
def test_euler_rate_matrix_matches_finite_difference(e, omega):
    # independent: d/dt euler(R(t)) with R' = R hat(omega) (body rates), central difference
    e = np.asarray(e)
    r0 = _rz(e[2]) @ _ry(e[1]) @ _rx(e[0])
    h = 1e-6
    from scipy.linalg import expm

    def euler_of(r):
        # ZYX angles of a numpy rotation matrix
        return np.array(
            [np.arctan2(r[2, 1], r[2, 2]), -np.arcsin(r[2, 0]), np.arctan2(r[1, 0], r[0, 0])]
        )

    fd = (euler_of(r0 @ expm(_hat(omega) * h)) - euler_of(r0 @ expm(-_hat(omega) * h))) / (2 * h)
    expected = np.asarray(frames.euler_rate_matrix(e)) @ omega
    # atol 1e-6: truncation O(h^2 |omega|^3) ~ 1e-10 plus rounding eps / h ~ 1e-10, amplified by
    # 1/cos(pitch) <= 2.8; |yaw|, |roll| <= 3 keep the h-step away from the +-pi wrap
    np.testing.assert_allclose(fd, expected, atol=1e-6)


@given(quats, omegas)
def test_quat_derivative_matches_rotation_finite_difference(q, omega):
    # independent: the body-rate kinematics R' = R hat(omega_b); central difference of R along q'
    qdot = np.asarray(frames.quat_derivative(q, omega))
    h = 1e-6
    r_plus = np.asarray(frames.quat_to_rotmat(q + h * qdot))
    r_minus = np.asarray(frames.quat_to_rotmat(q - h * qdot))
    fd = (r_plus - r_minus) / (2 * h)
    r = np.asarray(frames.quat_to_rotmat(q))
    # atol 1e-8: rounding eps / h ~ 1e-10 times |omega| <= 9; the O(h^2) norm drift cancels
    np.testing.assert_allclose(fd, r @ _hat(omega), atol=1e-8)
    # exact: q' is orthogonal to q (the norm is preserved)
    np.testing.assert_allclose(np.dot(q, qdot), 0.0, atol=1e-14)


@given(quats, omegas)
def test_quat_derivative_matches_exact_small_rotation(q, omega):
    # independent: q(t) = q0 * [cos(|w| t/2), sin(|w| t/2) w/|w|] for constant body rate
    t = 1e-5
    n = np.linalg.norm(omega)
    if n < 1e-9:
        return
    dq = np.concatenate([[np.cos(n * t / 2)], np.sin(n * t / 2) * omega / n])
    q_t = np.asarray(frames.quat_multiply(q, dq))
    fd = (q_t - q) / t
    # atol 1e-4: forward difference error t |q''| / 2 ~ t |omega|^2 / 8 <= 1e-4
    np.testing.assert_allclose(fd, np.asarray(frames.quat_derivative(q, omega)), atol=1e-4)


def test_batched_leading_axes():
    # batched equals looped
    rng = np.random.default_rng(1)
    e = rng.uniform(-1.0, 1.0, (5, 2, 3))
    r = np.asarray(frames.rotmat_from_euler(e))
    assert r.shape == (5, 2, 3, 3)
    for i in range(5):
        for j in range(2):
            np.testing.assert_allclose(r[i, j], np.asarray(frames.rotmat_from_euler(e[i, j])))
    w = np.asarray(frames.euler_rate_matrix(e))
    assert w.shape == (5, 2, 3, 3)


def test_rot_z_and_wrap():
    # exact values
    np.testing.assert_allclose(np.asarray(frames.rot_z(0.4)), _rz(0.4), atol=1e-15)
    np.testing.assert_allclose(
        np.asarray(frames.wrap_angle(jnp.array([3 * np.pi / 2, -3 * np.pi / 2, 0.5]))),
        [-np.pi / 2, np.pi / 2, 0.5],
        atol=1e-14,
    )
