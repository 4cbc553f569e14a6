"""Airframe geometry, mass properties and preset validation (morphquad.airframe)."""

from __future__ import annotations

import tomllib
from importlib import resources

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import morphquad as mq
from morphquad.airframe import arm_cog_positions, arm_directions

# ---------------------------------------------------------------------------------------------
# Reference vehicle, docs/paper-notes.md section 3, written out here independently of the preset file.
H = 0.035  # hinge offset (m)
L = 0.13  # hinge to motor axis (m)
L1 = 0.065  # hinge to arm CoG (m)
M_BODY = 0.30
J_BODY = np.diag([6.0e-4, 6.0e-4, 1.0e-3])
M_ARM = 0.020
I_ROD = M_ARM * L**2 / 12  # uniform rod of length l about its centre, transverse axes
M_MOTOR = 0.040
J_MOTOR = np.diag([3.3e-6, 3.3e-6, 3.9e-6])
HINGES = H * np.array([[1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0], [-1.0, -1.0, 0.0]])

# Inertia entries are O(1e-3) kg m^2; float64 rounding of sums of O(1e-3) terms is ~1e-19.
# atol 1e-17 lets exact zeros (off-diagonals of symmetric shapes) compare with rtol-type checks.
ATOL_J = 1e-17

arm_angle = st.floats(0.0, np.pi / 2, allow_nan=False)
arm_vec = st.tuples(arm_angle, arm_angle, arm_angle, arm_angle).map(np.asarray)


def ref_directions(theta: np.ndarray) -> np.ndarray:
    """Arm directions from the displacement terms of the paper's Eq. 3 (l1 -> l, C4)."""
    t1, t2, t3, t4 = theta
    return np.array(
        [
            [np.cos(t1), -np.sin(t1), 0.0],
            [np.sin(t2), np.cos(t2), 0.0],
            [-np.cos(t3), np.sin(t3), 0.0],
            [-np.sin(t4), -np.cos(t4), 0.0],
        ]
    )


def steiner(m: float, d: np.ndarray, diagonal: bool = False) -> np.ndarray:
    out = m * (d @ d * np.eye(3) - np.outer(d, d))
    return np.diag(np.diag(out)) if diagonal else out


def ref_mass_properties(theta: np.ndarray, diagonal: bool = False):
    """Point masses + rods, the plain way: returns mass, CoG, inertia about the CoG."""
    u = ref_directions(theta)
    motors = HINGES + L * u
    arms = HINGES + L1 * u
    mass = M_BODY + 4 * M_ARM + 4 * M_MOTOR
    cog = (M_ARM * arms.sum(0) + M_MOTOR * motors.sum(0)) / mass  # body CoG at the origin
    j = J_BODY + steiner(M_BODY, -cog, diagonal)
    for i in range(4):
        # uniform rod along u_i: I_rod (I - u u^T) about its own centre, any rotation convention
        j = j + I_ROD * (np.eye(3) - np.outer(u[i], u[i])) + steiner(M_ARM, arms[i] - cog, diagonal)
        j = j + J_MOTOR + steiner(M_MOTOR, motors[i] - cog, diagonal)
    return mass, cog, j


_mass_properties = jax.jit(mq.mass_properties)  # compiled once per airframe option set: fast


def props(af, theta):
    mp = _mass_properties(af, jnp.asarray(theta, float))
    return float(mp.mass), np.asarray(mp.cog), np.asarray(mp.inertia)


# ---------------------------------------------------------------------------------------------
# Preset values


def test_default_preset_is_the_reference_vehicle(af):
    # source: docs/paper-notes.md section 3
    np.testing.assert_allclose(np.asarray(af.hinge_b), HINGES, rtol=1e-15)
    np.testing.assert_allclose(np.asarray(af.motor_distance), L)
    np.testing.assert_allclose(np.asarray(af.arm_cog_distance), L1)
    np.testing.assert_allclose(np.asarray(af.arm_inertia), [[0.0, I_ROD, I_ROD]] * 4, rtol=1e-12)
    np.testing.assert_allclose(float(af.total_mass), 0.30 + 4 * 0.02 + 4 * 0.04, rtol=1e-15)
    np.testing.assert_allclose(float(af.rotor_speed_max), 2900.0)
    np.testing.assert_allclose(float(af.servo_rate_max), np.deg2rad(45.0))
    np.testing.assert_allclose(np.asarray(af.yaw_sign), [1, -1, 1, -1])


def test_all_presets_load():
    names = mq.list_airframes()
    assert "default" in names
    for name in names:
        assert mq.load_airframe(name).name == name


# ---------------------------------------------------------------------------------------------
# Independent computations


@given(arm_vec)
def test_mass_properties_match_independent_computation(af, theta):
    mass, cog, j = props(af, theta)
    m_ref, cog_ref, j_ref = ref_mass_properties(theta)
    np.testing.assert_allclose(mass, m_ref, rtol=1e-12)
    np.testing.assert_allclose(cog, cog_ref, rtol=1e-12, atol=1e-17)  # atol: exact-zero z
    np.testing.assert_allclose(j, j_ref, rtol=1e-12, atol=ATOL_J)


@given(arm_vec)
def test_diagonal_inertia_model_matches_independent_computation(af, theta):
    # paper Eq. 10 "length diagonal matrices": only the diagonal of the Steiner terms (C6)
    _, _, j = props(af.with_options(inertia_model="diagonal"), theta)
    _, _, j_ref = ref_mass_properties(theta, diagonal=True)
    np.testing.assert_allclose(j, j_ref, rtol=1e-12, atol=ATOL_J)


def test_inertia_matches_discretised_rods(af):
    # independent: each arm as N equal point masses at the midpoints of N equal pieces of the
    # rod hinge -> hinge + l u, everything summed directly about the total CoG.
    # The midpoint rule gives a rod moment (m l^2/12)(1 - 1/N^2): the error per element is at
    # most 4 rods * I_rod / N^2, used as the tolerance.
    n = 2000
    rng = np.random.default_rng(42)
    for theta in rng.uniform(0, np.pi / 2, (5, 4)):
        u = ref_directions(theta)
        pts = [np.zeros(3)]
        ms = [M_BODY]
        for i in range(4):
            s = (np.arange(n) + 0.5) * L / n
            pts.extend(HINGES[i] + s[:, None] * u[i])
            ms.extend([M_ARM / n] * n)
            pts.append(HINGES[i] + L * u[i])
            ms.append(M_MOTOR)
        pts, ms = np.asarray(pts), np.asarray(ms)
        cog = ms @ pts / ms.sum()
        d = pts - cog
        j = J_BODY + 4 * J_MOTOR
        j = j + np.einsum("k,kij->ij", ms, (d * d).sum(1)[:, None, None] * np.eye(3))
        j = j - np.einsum("k,ki,kj->ij", ms, d, d)
        mass, cog_mq, j_mq = props(af, theta)
        np.testing.assert_allclose(mass, ms.sum(), rtol=1e-12)
        np.testing.assert_allclose(cog_mq, cog, atol=1e-15)  # summing 8000 terms: ~1e-16 m
        np.testing.assert_allclose(j_mq, j, rtol=0, atol=4 * I_ROD / n**2 * 1.01 + 1e-16)


# ---------------------------------------------------------------------------------------------
# Symmetries


def test_x_shape_symmetry(af, x_theta):
    # symmetry: the X shape is invariant under the 90 deg rotation about z (up to motor labels)
    # -> CoG = 0, J diagonal, Jxx = Jyy
    _, cog, j = props(af, x_theta)
    np.testing.assert_allclose(cog, 0.0, atol=1e-17)
    np.testing.assert_allclose(j - np.diag(np.diag(j)), 0.0, atol=ATOL_J)
    np.testing.assert_allclose(j[0, 0], j[1, 1], rtol=1e-14)


def test_h_shape_symmetry(af, h_theta):
    # symmetry: H is mirror-symmetric about the x and y axes -> CoG 0, J diagonal;
    # all arms along x, so Jyy > Jxx (the vehicle is long in x)
    _, cog, j = props(af, h_theta)
    np.testing.assert_allclose(cog, 0.0, atol=1e-17)
    np.testing.assert_allclose(j - np.diag(np.diag(j)), 0.0, atol=ATOL_J)
    assert j[1, 1] > 5 * j[0, 0]


def test_mirror_symmetric_morph_path(af):
    # docs/paper-notes.md section 4: theta = (45 - a, 45 + a, 45 - a, 45 + a) keeps the shape symmetric
    # about both body axes (motor 2 mirrors 1 in y, motor 4 mirrors 1 in x), so CoG = 0 and
    # Jxy = 0 all along the path from X to H
    for a in np.linspace(0.0, 45.0, 10):
        theta = np.deg2rad([45 - a, 45 + a, 45 - a, 45 + a])
        _, cog, j = props(af, theta)
        np.testing.assert_allclose(cog, 0.0, atol=1e-17)
        np.testing.assert_allclose(j[0, 1], 0.0, atol=ATOL_J)
        np.testing.assert_allclose(j[[0, 1, 0, 2], [2, 2, 1, 0]], 0.0, atol=ATOL_J)


def test_folding_one_arm_breaks_symmetry(af):
    theta = np.deg2rad([0.0, 45.0, 45.0, 45.0])
    _, cog, j_full = props(af, theta)
    _, _, j_diag = props(af.with_options(inertia_model="diagonal"), theta)
    # arm 1 swings from (+x, -y) to +x: the CoG moves forward and towards +y
    assert cog[0] > 1e-3 and cog[1] > 1e-3
    # the diagonal-only model drops the Steiner off-diagonals: its Jxy is only the rods' own
    # product of inertia, -I_rod sum(ux uy) over the arms (headings 0, 45, 135, -135 deg) = -I/2
    np.testing.assert_allclose(j_diag[0, 1], -I_ROD / 2, rtol=1e-12)
    assert abs(j_full[0, 1]) > 10 * abs(j_diag[0, 1])
    # the diagonal entries agree: both keep the diagonal of the Steiner term, |d|^2 - d_k^2
    np.testing.assert_allclose(np.diag(j_full), np.diag(j_diag), rtol=1e-14)


def test_diagonal_model_equals_full_in_x_shape(af, x_theta):
    # symmetry: the Steiner off-diagonals cancel in the X shape, so both models agree there
    _, _, j_full = props(af, x_theta)
    _, _, j_diag = props(af.with_options(inertia_model="diagonal"), x_theta)
    np.testing.assert_allclose(j_full, j_diag, rtol=1e-13, atol=ATOL_J)


# ---------------------------------------------------------------------------------------------
# Physical validity over the arm range


@given(arm_vec)
def test_inertia_symmetric_positive_definite_triangle(af, theta):
    _, _, j = props(af, theta)
    # symmetric up to rounding: R D R^T of the rotated rods is symmetric only to ~1 ulp
    np.testing.assert_allclose(j, j.T, rtol=0, atol=ATOL_J)
    a, b, c = np.linalg.eigvalsh(j)
    assert a > 0
    # triangle inequalities of the principal moments (any physical body); margin for rounding
    assert a + b >= c * (1 - 1e-12)
    assert a + c >= b and b + c >= a


@given(arm_vec)
def test_total_mass_independent_of_arm_angles(af, theta):
    np.testing.assert_allclose(props(af, theta)[0], 0.54, rtol=1e-14)  # 0.30 + 4 (0.02 + 0.04)


# ---------------------------------------------------------------------------------------------
# Motor numbering and geometry


def test_motor_numbering_x_shape(af, x_theta):
    # docs/paper-notes.md section 1: motor 1 (+x, -y), 2 (+x, +y), 3 (-x, +y), 4 (-x, -y)
    r = np.asarray(mq.rotor_positions(af, x_theta))
    np.testing.assert_array_equal(np.sign(r[:, :2]), [[1, -1], [1, 1], [-1, 1], [-1, -1]])
    # exact: distance from the hinge is l along the diagonal
    c = H + L / np.sqrt(2)
    np.testing.assert_allclose(np.abs(r[:, :2]), c, rtol=1e-14)


def test_h_shape_arms_along_x(af, h_theta):
    # docs/paper-notes.md section 1: H shape (0, 90, 0, 90) has every arm along +-x
    u = np.asarray(arm_directions(h_theta))
    np.testing.assert_allclose(u, [[1, 0, 0], [1, 0, 0], [-1, 0, 0], [-1, 0, 0]], atol=1e-15)
    r = np.asarray(mq.rotor_positions(af, h_theta))
    expected = np.array([[H + L, -H, 0], [H + L, H, 0], [-H - L, H, 0], [-H - L, -H, 0]])
    np.testing.assert_allclose(r, expected, atol=1e-15)


@given(arm_vec)
def test_positions_match_eq3(af, theta):
    # independent: paper Eq. 3 displacement terms with l (C4)
    np.testing.assert_allclose(
        np.asarray(mq.rotor_positions(af, theta)), HINGES + L * ref_directions(theta), atol=1e-16
    )
    np.testing.assert_allclose(
        np.asarray(arm_cog_positions(af, theta)), HINGES + L1 * ref_directions(theta), atol=1e-16
    )


# ---------------------------------------------------------------------------------------------
# Paper options


def test_motor_offset_paper_puts_motor_at_l1(af, x_theta):
    # docs/paper-notes.md C4: the paper's Eq. 3 uses l1 for the motor
    r = np.asarray(mq.rotor_positions(af.with_options(motor_offset="paper"), x_theta))
    np.testing.assert_allclose(r, HINGES + L1 * ref_directions(x_theta), atol=1e-16)
    # motors closer in: smaller Jxx than the default
    j_paper = props(af.with_options(motor_offset="paper"), x_theta)[2]
    j = props(af, x_theta)[2]
    assert j_paper[0, 0] < j[0, 0]


def test_arm_rotation_paper_h_shape(af, h_theta):
    # docs/paper-notes.md C5: Rz(theta_i) turns arms 2 and 4 (theta = 90 deg) to lie along y, while they
    # physically lie along x; their rod moments move from Jyy to Jxx: dJ = diag(2I, -2I, 0)
    j = props(af, h_theta)[2]
    j_paper = props(af.with_options(arm_rotation="paper"), h_theta)[2]
    np.testing.assert_allclose(j_paper - j, np.diag([2 * I_ROD, -2 * I_ROD, 0.0]), atol=ATOL_J)


def test_arm_rotation_paper_x_shape(af, x_theta):
    # Rz(45 deg) for every arm: each rod's product of inertia -I sin cos = -I/2, total -2I,
    # where the true headings (-45, 45, 135, -135 deg) cancel to 0
    j = props(af, x_theta)[2]
    j_paper = props(af.with_options(arm_rotation="paper"), x_theta)[2]
    np.testing.assert_allclose(j[0, 1], 0.0, atol=ATOL_J)
    np.testing.assert_allclose(j_paper[0, 1], -2 * I_ROD, rtol=1e-12)


# ---------------------------------------------------------------------------------------------
# Batching, jit, gradients


def test_batched_equals_looped(af):
    rng = np.random.default_rng(3)
    theta = rng.uniform(0, np.pi / 2, (3, 2, 4))
    mp = mq.mass_properties(af, theta)
    assert mp.mass.shape == (3, 2) and mp.cog.shape == (3, 2, 3)
    assert mp.inertia.shape == (3, 2, 3, 3)
    for i in range(3):
        for k in range(2):
            one = _mass_properties(af, jnp.asarray(theta[i, k]))
            np.testing.assert_allclose(np.asarray(mp.inertia[i, k]), np.asarray(one.inertia))
            np.testing.assert_allclose(np.asarray(mp.cog[i, k]), np.asarray(one.cog))
    r = np.asarray(mq.rotor_positions(af, theta))
    assert r.shape == (3, 2, 4, 3)
    np.testing.assert_allclose(r[2, 1], np.asarray(mq.rotor_positions(af, theta[2, 1])))


def test_vmap_equals_batched(af):
    rng = np.random.default_rng(4)
    theta = jnp.asarray(rng.uniform(0, np.pi / 2, (6, 4)))
    vm = jax.jit(jax.vmap(lambda t: mq.mass_properties(af, t).inertia))(theta)
    for i in range(6):
        np.testing.assert_allclose(np.asarray(vm[i]), props(af, theta[i])[2], rtol=1e-14)


def test_jit_equals_eager(af):
    theta = jnp.deg2rad(jnp.array([10.0, 70.0, 33.0, 85.0]))
    eager = mq.mass_properties(af, theta)
    jitted = jax.jit(mq.mass_properties)(af, theta)
    np.testing.assert_allclose(np.asarray(jitted.inertia), np.asarray(eager.inertia), rtol=1e-14)
    np.testing.assert_allclose(np.asarray(jitted.cog), np.asarray(eager.cog), rtol=1e-14)


def test_grad_of_jxx_matches_finite_difference(af):
    theta0 = np.deg2rad([10.0, 70.0, 33.0, 85.0])
    jxx = jax.jit(jax.grad(lambda t: mq.mass_properties(af, t).inertia[0, 0]))
    g = np.asarray(jxx(jnp.asarray(theta0)))
    h = 1e-6
    fd = np.zeros(4)
    for i in range(4):
        e = np.zeros(4)
        e[i] = h
        fd[i] = (
            ref_mass_properties(theta0 + e)[2][0, 0] - ref_mass_properties(theta0 - e)[2][0, 0]
        ) / (2 * h)
    # rtol 1e-6: central difference truncation ~h^2 and rounding ~1e-19 / 1e-6 on O(1e-4) values
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-13)
    assert np.all(np.abs(g) > 1e-6)  # every arm moves Jxx (non-trivial gradient)


def test_inertia_rate_matches_finite_difference(af):
    theta0 = np.deg2rad([10.0, 70.0, 33.0, 85.0])
    rates = np.array([0.7, -0.3, 0.2, -0.9])
    dj = np.asarray(mq.inertia_rate(af, theta0, rates))
    h = 1e-6
    fd = (
        ref_mass_properties(theta0 + h * rates)[2] - ref_mass_properties(theta0 - h * rates)[2]
    ) / (2 * h)
    # atol 1e-12: central difference error h^2 |J'''| ~ 1e-15 plus rounding 1e-19/1e-6 = 1e-13
    np.testing.assert_allclose(dj, fd, rtol=1e-6, atol=1e-12)
    assert np.abs(dj).max() > 1e-5
    # exact: linear in the rates
    np.testing.assert_allclose(
        np.asarray(mq.inertia_rate(af, theta0, 2 * rates)), 2 * dj, rtol=1e-14, atol=1e-20
    )


def test_internal_angular_momentum_single_arm(af, x_theta):
    # independent: only arm 1 turning at rate r (heading rate -r); about the CoG,
    # H = sum m d x d' + I_rod (I - u u^T)(-r e_z), with d' from the moving CoG too.
    theta = np.asarray(x_theta, float)
    rate = np.array([0.8, 0.0, 0.0, 0.0])
    h_mq = np.asarray(mq.internal_angular_momentum(af, theta, rate))
    eps = 1e-6

    def parts(t):
        u = ref_directions(t)
        _, cog, _ = ref_mass_properties(t)
        return HINGES + L1 * u - cog, HINGES + L * u - cog, u

    d_arm, d_mot, u = parts(theta)
    pa, pm, _ = parts(theta + eps * rate)
    ma_, mm_, _ = parts(theta - eps * rate)
    v_arm, v_mot = (pa - ma_) / (2 * eps), (pm - mm_) / (2 * eps)
    h = M_ARM * np.cross(d_arm, v_arm).sum(0) + M_MOTOR * np.cross(d_mot, v_mot).sum(0)
    h = h + I_ROD * (np.eye(3) - np.outer(u[0], u[0])) @ np.array([0, 0, -rate[0]])
    # atol 1e-12: central difference of the velocities, error ~h^2 and rounding ~1e-10 * 1e-4
    np.testing.assert_allclose(h_mq, h, rtol=1e-7, atol=1e-12)
    assert h_mq[2] < 0  # an arm turning clockwise seen from above (-z) about body z


# ---------------------------------------------------------------------------------------------
# Validation


def default_text() -> str:
    return (resources.files("morphquad") / "presets" / "default.toml").read_text()


def edited(tmp_path, old: str, new: str) -> str:
    text = default_text()
    assert text.count(old) == 1, old  # the edit must hit exactly one place
    path = tmp_path / "edited.toml"
    path.write_text(text.replace(old, new))
    return str(path)


def test_unedited_copy_loads(tmp_path, af):
    # positive control for the edits below
    path = tmp_path / "copy.toml"
    path.write_text(default_text())
    af2 = mq.load_airframe(path)
    np.testing.assert_array_equal(np.asarray(af2.body_inertia), np.asarray(af.body_inertia))


def test_negative_mass(tmp_path):
    p = edited(tmp_path, "mass = 0.30 ", "mass = -0.30 ")
    with pytest.raises(mq.ConfigError, match=r"body\.mass.*positive"):
        mq.load_airframe(p)


def test_non_positive_definite_body_inertia(tmp_path):
    p = edited(
        tmp_path, "inertia = [6.0e-4, 6.0e-4, 1.0e-3]", "inertia = [6.0e-4, -6.0e-4, 1.0e-3]"
    )
    with pytest.raises(mq.ConfigError, match=r"body\.inertia.*positive-definite"):
        mq.load_airframe(p)


def test_non_symmetric_body_inertia():
    data = tomllib.loads(default_text())
    data["body"]["inertia"] = [[6e-4, 1e-5, 0], [0, 6e-4, 0], [0, 0, 1e-3]]
    with pytest.raises(mq.ConfigError, match=r"body\.inertia.*symmetric"):
        mq.airframe_from_dict(data)


def test_triangle_inequality_violation(tmp_path):
    # 1e-4 + 1e-4 < 1e-3: no mass distribution has these principal moments
    p = edited(tmp_path, "inertia = [6.0e-4, 6.0e-4, 1.0e-3]", "inertia = [1.0e-4, 1.0e-4, 1.0e-3]")
    with pytest.raises(mq.ConfigError, match=r"body\.inertia.*triangle inequality"):
        mq.load_airframe(p)


def test_motor_inertia_triangle_violation():
    data = tomllib.loads(default_text())
    data["motors"]["inertia"] = [1e-6, 1e-6, 3.9e-6]
    with pytest.raises(mq.ConfigError, match=r"motors\.inertia.*triangle"):
        mq.airframe_from_dict(data)


def test_zero_hinge_offset_is_singular(tmp_path):
    # docs/paper-notes.md section 1: with h = 0 motors 1 and 2 coincide in the H shape (det M = 0)
    p = edited(tmp_path, "hinge_offset = 0.035", "hinge_offset = 0.0")
    with pytest.raises(mq.ConfigError, match=r"arms\.hinge_offset.*non-singular"):
        mq.load_airframe(p)


def test_zero_hinge_offset_ok_with_narrow_arm_range():
    # the singularity is only at the H shape: limiting the arms to 20..70 deg avoids it
    data = tomllib.loads(default_text())
    data["arms"].update(hinge_offset=0.0, min_deg=20.0, max_deg=70.0)
    assert float(mq.airframe_from_dict(data).hinge_b[0, 0]) == 0.0


def test_unordered_rotor_limits(tmp_path):
    p = edited(tmp_path, "speed_min = 0.0 ", "speed_min = 3000.0 ")
    with pytest.raises(mq.ConfigError, match=r"rotors\.speed_min.*less than rotors\.speed_max"):
        mq.load_airframe(p)


def test_unordered_arm_limits(tmp_path):
    p = edited(tmp_path, "min_deg = 0.0", "min_deg = 95.0")
    with pytest.raises(mq.ConfigError, match=r"arms\.min_deg.*less than arms\.max_deg"):
        mq.load_airframe(p)


def test_arm_limits_out_of_range():
    data = tomllib.loads(default_text())
    data["arms"]["max_deg"] = 200.0
    with pytest.raises(mq.ConfigError, match=r"within \[-180, 180\]"):
        mq.airframe_from_dict(data)


def test_missing_field(tmp_path):
    p = edited(tmp_path, "mass = 0.30 ", "# mass removed ")
    with pytest.raises(mq.ConfigError, match=r"body\.mass.*required field missing"):
        mq.load_airframe(p)


def test_missing_hinges():
    data = tomllib.loads(default_text())
    del data["arms"]["hinge_offset"]
    with pytest.raises(mq.ConfigError, match=r"arms\.hinge_offset.*required"):
        mq.airframe_from_dict(data)


def test_hinges_and_offset_both_given():
    data = tomllib.loads(default_text())
    data["arms"]["hinges"] = HINGES.tolist()
    with pytest.raises(mq.ConfigError, match=r"either arms\.hinges or arms\.hinge_offset"):
        mq.airframe_from_dict(data)


def test_explicit_hinges_equal_offset(af):
    data = tomllib.loads(default_text())
    del data["arms"]["hinge_offset"]
    data["arms"]["hinges"] = HINGES.tolist()
    np.testing.assert_array_equal(
        np.asarray(mq.airframe_from_dict(data).hinge_b), np.asarray(af.hinge_b)
    )


def test_unknown_key_with_suggestion(tmp_path):
    p = edited(tmp_path, "mass = 0.30 ", "mas = 0.30 ")
    with pytest.raises(mq.ConfigError, match=r"body\.mas.*did you mean 'mass'"):
        mq.load_airframe(p)


def test_unknown_section(tmp_path):
    p = edited(tmp_path, "[servos]", "[servo]")
    with pytest.raises(mq.ConfigError, match=r"servo.*did you mean 'servos'"):
        mq.load_airframe(p)


def test_bad_model_option(tmp_path):
    p = edited(tmp_path, 'inertia = "full"', 'inertia = "fuller"')
    with pytest.raises(mq.ConfigError, match=r"model\.inertia.*'full', 'diagonal'"):
        mq.load_airframe(p)


def test_bad_option_in_with_options(af):
    with pytest.raises(mq.ConfigError, match=r"arm_rotation.*'heading', 'paper'"):
        af.with_options(arm_rotation="rz")
    with pytest.raises(mq.ConfigError, match=r"did you mean 'inertia_model'"):
        af.with_options(inertia_modle="full")


def test_wrong_shape(tmp_path):
    p = edited(tmp_path, "heights = [0.0, 0.0, 0.0, 0.0]", "heights = [0.0, 0.0, 0.0]")
    with pytest.raises(mq.ConfigError, match=r"arms\.heights.*shape \(4,\)"):
        mq.load_airframe(p)


def test_bad_spin():
    data = tomllib.loads(default_text())
    data["rotors"]["spin"] = [1, -1, 1, 0.5]
    with pytest.raises(mq.ConfigError, match=r"rotors\.spin.*\+1 or -1"):
        mq.airframe_from_dict(data)


def test_invalid_toml(tmp_path):
    p = edited(tmp_path, "[servos]", "[servos")
    with pytest.raises(mq.ConfigError, match=r"valid TOML"):
        mq.load_airframe(p)


def test_unknown_preset_name():
    with pytest.raises(mq.ConfigError, match=r"defualt.*did you mean 'default'"):
        mq.load_airframe("defualt")


def test_non_existent_file(tmp_path):
    with pytest.raises(mq.ConfigError, match=r"nope\.toml.*an existing TOML file"):
        mq.load_airframe(tmp_path / "nope.toml")


def test_config_error_is_value_error():
    # errors.py: ConfigError subclasses ValueError so generic handlers catch it
    with pytest.raises(ValueError):
        mq.load_airframe("no-such-preset")


def test_arm_angles_of_the_wrong_shape_are_refused():
    # Source: the API contract, arm angles have shape (..., 4); the error names the parameter.
    af = mq.load_airframe("default")
    for fn in (mq.mass_properties, mq.rotor_positions, mq.effectiveness_matrix):
        with pytest.raises(mq.ConfigError, match=r"arm_angles.*\(\.\.\., 4\)"):
            fn(af, jnp.zeros(3))
