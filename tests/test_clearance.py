"""Propeller clearance (morphquad.airframe.clearance, issue 11): exact geometry as the reference.

Every expected value is written out from plane geometry in the test (circle-circle lens,
circle segment, point-segment distance, the reference vehicle's motor positions from the arm
table of morphquad.airframe), or from an independent count on a dense grid; the library's own
helpers are never the reference.
"""

from __future__ import annotations

import copy
import tomllib
import warnings
from importlib import resources

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import morphquad as mq
from morphquad.airframe import (
    Footprint,
    disc_rectangle_area,
    footprint,
    footprint_clearance,
    lens_area,
    part_pair_name,
    propeller_clearance,
)
from morphquad.airframe.clearance import clearance_slice, overlap_map

H_SHAPE = np.deg2rad([0.0, 90.0, 0.0, 90.0])
X_SHAPE = np.deg2rad([45.0, 45.0, 45.0, 45.0])
HINGE = 0.035  # reference vehicle: hinges at (+-h, +-h), h = 35 mm (presets/default.toml)
ARM = 0.13  # reference vehicle: l = 130 mm (presets/default.toml)


# one compile per input shape (eager evaluation compiles every operation on its own: slow)
clear = eqx.filter_jit(propeller_clearance)
fclear = eqx.filter_jit(footprint_clearance)


def _lens(d: float, r1: float, r2: float) -> float:
    """Circle-circle intersection area, the textbook closed form (written out independently)."""
    if d >= r1 + r2:
        return 0.0
    if d <= abs(r1 - r2):
        return np.pi * min(r1, r2) ** 2
    a1 = r1**2 * np.arccos((d**2 + r1**2 - r2**2) / (2 * d * r1))
    a2 = r2**2 * np.arccos((d**2 + r2**2 - r1**2) / (2 * d * r2))
    k = (-d + r1 + r2) * (d + r1 - r2) * (d - r1 + r2) * (d + r1 + r2)
    return a1 + a2 - 0.5 * np.sqrt(k)


def _with(af: mq.Airframe, **fields: object) -> mq.Airframe:
    return af.with_options(**fields)


@pytest.fixture(scope="module")
def ref() -> mq.Airframe:
    """The reference vehicle without propellers, arms as lines, no body box (set per test)."""
    base = mq.load_airframe("default")
    return _with(
        base,
        rotor_radius=0.0,
        rotor_plane_offset=0.0,
        arm_width=0.0,
        body_box=jnp.zeros(3),
        body_box_center=jnp.zeros(3),
    )


def _motors(theta: np.ndarray) -> np.ndarray:
    """Motor xy of the reference vehicle from the arm table (morphquad.airframe docstring)."""
    t1, t2, t3, t4 = theta
    u = np.array(
        [
            [np.cos(t1), -np.sin(t1)],
            [np.sin(t2), np.cos(t2)],
            [-np.cos(t3), np.sin(t3)],
            [-np.sin(t4), -np.cos(t4)],
        ]
    )
    hinges = HINGE * np.array([[1.0, -1.0], [1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0]])
    return hinges + ARM * u


def _footprint(
    centers: object,
    radius: object,
    *,
    box: object = (0.0, 0.0, 0.0),
    box_center: object = (0.0, 0.0, 0.0),
    thickness: float = 0.01,
) -> Footprint:
    """A hand-built footprint: four discs, arms far away (x = 10 m), the given box."""
    c = jnp.asarray(centers, float)
    far = jnp.array([[10.0, 0.0, 0.0]] * 4)
    return Footprint(
        disc_center=c,
        disc_radius=jnp.broadcast_to(jnp.asarray(radius, float), (4,)),
        disc_thickness=jnp.asarray(thickness),
        arm_start=far,
        arm_end=far + jnp.array([0.1, 0.0, 0.0]),
        arm_width=jnp.asarray(0.0),
        body_box_center=jnp.asarray(box_center, float),
        body_box_size=jnp.asarray(box, float),
    )


# --------------------------------------------------------------------------------------------
# Lens areas


@pytest.mark.parametrize(
    ("d", "r1", "r2"),
    [
        (1.0, 1.0, 1.0),  # equal radii
        (0.9, 1.0, 0.5),  # unequal radii, centre of the small one inside the large one
        (1.3, 1.0, 0.5),  # unequal radii, centres outside each other
        (1.5, 1.0, 0.5),  # tangent: 0
        (0.2, 1.0, 0.5),  # contained: pi r2^2
        (0.5, 1.0, 0.5),  # internally tangent: pi r2^2
        (2.0, 1.0, 0.5),  # disjoint: 0
        (0.0, 0.7, 0.7),  # coincident: pi r^2
    ],
)
def test_lens_area_closed_form(d: float, r1: float, r2: float) -> None:
    # source: the textbook lens formula, written out in _lens
    assert float(lens_area(d, r1, r2)) == pytest.approx(_lens(d, r1, r2), abs=1e-14)
    assert float(lens_area(d, r2, r1)) == pytest.approx(_lens(d, r1, r2), abs=1e-14)


def test_lens_area_equal_radii_special_value() -> None:
    # source: two unit circles one radius apart overlap in 2 pi / 3 - sqrt(3) / 2 (exact)
    assert float(lens_area(1.0, 1.0, 1.0)) == pytest.approx(2 * np.pi / 3 - np.sqrt(3) / 2, 1e-14)


@pytest.mark.parametrize(("d", "r1", "r2"), [(1.0, 1.0, 1.0), (1.3, 1.0, 0.5), (0.9, 1.0, 0.5)])
def test_lens_area_against_grid_count(d: float, r1: float, r2: float) -> None:
    # source: an independent count of the cells of a 2000 x 2000 grid inside both circles
    n = 2000
    xs = np.linspace(-r1, r1, n, endpoint=False) + r1 / n
    x, y = np.meshgrid(xs, xs, indexing="ij")
    inside = (x**2 + y**2 <= r1**2) & ((x - d) ** 2 + y**2 <= r2**2)
    counted = inside.sum() * (2 * r1 / n) ** 2
    # the grid count errs by about (perimeter x cell size) / 2 at most: 2 pi (r1 + r2) 1e-3
    assert float(lens_area(d, r1, r2)) == pytest.approx(counted, abs=2 * np.pi * (r1 + r2) * 1e-3)


def test_lens_area_gradient_is_minus_the_chord() -> None:
    # source: dA/dd = -(chord length) = -2 sqrt(r^2 - (d/2)^2) for equal radii; 0 at tangency
    g = jax.grad(lambda d: lens_area(d, 1.0, 1.0))(1.0)
    assert float(g) == pytest.approx(-2 * np.sqrt(1 - 0.25), 1e-12)
    for d in (2.0, 0.0, 2.5):  # tangent, coincident, disjoint: finite
        assert np.isfinite(float(jax.grad(lambda d: lens_area(d, 1.0, 1.0))(d)))
    assert float(jax.grad(lambda d: lens_area(d, 1.0, 0.5))(0.5)) == 0.0  # internal tangency


# --------------------------------------------------------------------------------------------
# The reference vehicle in the H and X shapes


@pytest.mark.parametrize(("radius", "quoted"), [(0.0381, 0.028), (0.0508, 0.20), (0.0635, 0.34)])
def test_h_shape_neighbours(ref: mq.Airframe, radius: float, quoted: float) -> None:
    c = clear(_with(ref, rotor_radius=radius), H_SHAPE)
    # source: in H motors 1, 2 sit at (h + l, -+h): 2 h = 70 mm apart (arm table)
    assert float(c.disc_disc[0, 1]) == pytest.approx(0.070 - 2 * radius, abs=1e-12)
    assert float(c.disc_disc[2, 3]) == pytest.approx(0.070 - 2 * radius, abs=1e-12)
    lens = _lens(0.070, radius, radius)
    # source: the lens formula; the 2.8 %, 20 %, 34 % (3, 4, 5 inch propellers) are
    # one disc's fraction overlapped by its one neighbour: lens / (pi r^2), here rounded
    assert float(c.overlap_area[0, 1]) == pytest.approx(lens, rel=1e-12)
    np.testing.assert_allclose(c.overlap_fraction, lens / (np.pi * radius**2), rtol=1e-12)
    # the quoted figures are rounded to 2 significant digits: half a unit of the last digit
    assert float(c.overlap_fraction[0]) == pytest.approx(
        quoted, abs=0.5 * 10 ** np.floor(np.log10(quoted) - 1)
    )
    assert bool(c.overlaps) and part_pair_name(int(c.closest)) == "disc 1 - disc 2"
    assert float(c.min_clearance) == pytest.approx(0.070 - 2 * radius, abs=1e-12)


def test_x_shape_distances(ref: mq.Airframe) -> None:
    r = 0.0508
    c = clear(_with(ref, rotor_radius=r), X_SHAPE)
    # source: in X motor i is at distance R = sqrt(2) h + l from the centre at 90 deg steps
    big_r = np.sqrt(2) * HINGE + ARM
    adjacent, diagonal = np.sqrt(2) * big_r - 2 * r, 2 * big_r - 2 * r
    expect = np.full((4, 4), adjacent)
    expect[[0, 1, 2, 3], [2, 3, 0, 1]] = diagonal
    np.fill_diagonal(expect, np.inf)
    np.testing.assert_allclose(c.disc_disc, expect, atol=1e-12)
    np.testing.assert_array_equal(c.overlap_area, 0.0)
    assert not bool(c.overlaps)
    # source: disc 1 at (R/sqrt2)(1, -1); arm 2 runs along x = y from (h, h): nearest point is
    # the hinge, |(R/sqrt2 - h, -R/sqrt2 - h)| away
    m = big_r / np.sqrt(2)
    assert float(c.disc_arm[0, 1]) == pytest.approx(np.hypot(m - HINGE, m + HINGE) - r, abs=1e-12)


def test_radius_zero_gives_point_distances(ref: mq.Airframe) -> None:
    c = clear(ref, H_SHAPE)
    assert not bool(c.radius_given)
    # source: the motor positions of the arm table
    m = _motors(H_SHAPE)
    assert float(c.disc_disc[0, 1]) == pytest.approx(np.linalg.norm(m[0] - m[1]), abs=1e-12)
    np.testing.assert_array_equal(c.overlap_fraction, 0.0)
    np.testing.assert_array_equal(c.disc_body, np.inf)  # no box
    assert bool(clear(_with(ref, rotor_radius=0.01), H_SHAPE).radius_given)


def test_rotation_by_arm_angles_permutes(ref: mq.Airframe) -> None:
    # source: symmetry: hinge i+1 = Rz(90 deg) hinge i and heading_{i+1} = heading_i + 90 deg,
    # so theta' = (t4, t1, t2, t3) is the vehicle turned by 90 deg: part i -> part i+1
    af = _with(
        ref,
        rotor_radius=jnp.array([0.05, 0.06, 0.055, 0.045]),
        arm_width=0.012,
        body_box=jnp.array([0.1, 0.1, 0.04]),
        rotor_plane_offset=jnp.array([-0.02, 0.0, -0.015, 0.01]),
    )
    theta = np.deg2rad([10.0, 75.0, 30.0, 60.0])
    turned = np.roll(theta, 1)
    af_turned = _with(
        af,
        rotor_radius=jnp.roll(af.rotor_radius, 1),
        rotor_plane_offset=jnp.roll(af.rotor_plane_offset, 1),
    )
    a, b = clear(af, theta), clear(af_turned, turned)
    perm = np.roll(np.arange(4), -1)  # new index of old part i is i + 1
    for name in ("disc_disc", "vertical_gap", "overlap_area", "disc_arm"):
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        np.testing.assert_allclose(y[np.ix_(perm, perm)], x, atol=1e-12, err_msg=name)
    for name in ("overlap_fraction", "disc_body", "body_overlap_fraction"):
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        np.testing.assert_allclose(y[perm], x, atol=1e-12, err_msg=name)
    assert float(a.min_clearance) == pytest.approx(float(b.min_clearance), abs=1e-12)


def test_staggered_planes_are_not_a_collision(ref: mq.Airframe) -> None:
    r = 0.0508
    af = _with(ref, rotor_radius=r, rotor_plane_offset=jnp.array([0.0, -0.03, 0.0, -0.03]))
    c = clear(af, H_SHAPE)
    assert not bool(c.coplanar[0, 1]) and bool(c.coplanar[0, 2])
    assert float(c.vertical_gap[0, 1]) == pytest.approx(0.03, abs=1e-15)
    np.testing.assert_array_equal(c.overlap_fraction, 0.0)
    # source: the lens of the two 70 mm apart discs, now stacked
    lens = _lens(0.070, r, r)
    np.testing.assert_allclose(c.stacked_overlap_fraction, lens / (np.pi * r**2), rtol=1e-12)
    # source: disc 1 (plane z = 0, slab +-5 mm) lies 70 mm - r in plan from arm 2 (a line at
    # z = 0): the closest parts; the stacked pair 1-2 is 30 - 10 = 20 mm apart vertically
    assert float(c.min_clearance) == pytest.approx(0.070 - r, abs=1e-12)
    assert part_pair_name(int(c.closest)) == "disc 1 - arm 2"
    assert c.describe() == "disc 1 - arm 2: 19.2 mm"
    assert not bool(c.overlaps)


# --------------------------------------------------------------------------------------------
# Disc - body and disc - arm


def test_disc_body_distance_cases() -> None:
    box = (0.1, 0.1, 0.04)  # half sizes 50, 50, 20 mm
    centers = [
        [0.08, 0.0, 0.0],  # overlaps the box's side in plan by 20 mm, same height
        [0.0, 0.12, -0.05],  # above and beside
        [0.0, 0.0, -0.05],  # right above
        [0.2, 0.2, 0.0],  # beside a corner
    ]
    c = fclear(_footprint(centers, 0.05, box=box))
    # source: plan gap = distance to the rectangle - r, vertical gap = |dz| - 20 - 5 mm
    g1 = (0.03 - 0.05, -0.025)  # both inside: the larger (less negative)
    g2 = (0.07 - 0.05, 0.05 - 0.025)  # both outside: the hypotenuse
    g3 = (-0.05 - 0.05, 0.025)  # above: the vertical gap
    g4 = (np.hypot(0.15, 0.15) - 0.05, -0.025)
    expect = [max(g1), np.hypot(*g2), g3[1], g4[0]]
    np.testing.assert_allclose(c.disc_body, expect, atol=1e-12)
    assert np.isinf(np.asarray(fclear(_footprint(centers, 0.05)).disc_body)).all()


def test_body_overlap_fraction_analytic() -> None:
    box = (0.1, 0.1, 0.04)
    r = 0.05
    centers = [[0.08, 0.0, 0.0], [0.05, 0.05, 0.0], [0.0, 0.0, 0.0], [0.3, 0.0, 0.0]]
    c = fclear(_footprint(centers, [r, 0.02, 0.08, r], box=box))
    # source: disc 1 reaches 30 mm past the box edge x = 0.05 (|y| <= r inside the box):
    # the circle segment at distance 0.03 from the centre, r^2 acos(s/r) - s sqrt(r^2 - s^2)
    s = 0.03
    seg = r**2 * np.arccos(s / r) - s * np.sqrt(r**2 - s**2)
    expect = [
        seg / (np.pi * r**2),
        0.25,  # a disc centred on a corner, inside the box's quadrant: a quarter (symmetry)
        0.01 / (np.pi * 0.08**2),  # a disc over the whole box (r > half diagonal): box area
        0.0,  # disjoint
    ]
    np.testing.assert_allclose(c.body_overlap_fraction, expect, atol=1e-12)
    assert float(np.max(fclear(_footprint(centers, r)).body_overlap_fraction)) == 0


@pytest.mark.parametrize(
    ("center", "radius"),
    [((0.06, 0.03), 0.05), ((0.0, 0.0), 0.06), ((-0.04, 0.07), 0.045), ((0.01, -0.02), 0.03)],
)
def test_disc_rectangle_area_against_grid_count(center: tuple, radius: float) -> None:
    # source: an independent count on a 2000 x 2000 grid over the disc's bounding square
    lo, hi = np.array([-0.05, -0.05]), np.array([0.05, 0.05])
    n = 2000
    h = 2 * radius / n
    xs = np.arange(n) * h + h / 2 - radius
    x, y = np.meshgrid(xs + center[0], xs + center[1], indexing="ij")
    inside = ((x - center[0]) ** 2 + (y - center[1]) ** 2 <= radius**2) & (
        (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1])
    )
    counted = inside.sum() * h * h
    area = float(disc_rectangle_area(jnp.array(center), radius, lo, hi))
    # boundary cells: at most about (circle + rectangle perimeter) x h / 2 in error
    assert area == pytest.approx(counted, abs=(2 * np.pi * radius + 0.4) * h)


def test_disc_arm_when_an_arm_passes_under_a_disc(ref: mq.Airframe) -> None:
    # In H, arm 2 runs from (h, h) to (h + l, h) at z = 0: 70 mm from disc 1's centre in plan.
    w = 0.01
    for r, offset, expect in [
        # source: plan gap 70 - r - w/2, vertical gap |offset| - w/2 - 5 mm (slab), combined by
        # the extrusion rule: both > 0 -> hypot; plan < 0 -> the vertical gap; both < 0 -> max
        (0.06, -0.03, np.hypot(0.07 - 0.06 - 0.005, 0.03 - 0.005 - 0.005)),
        (0.09, -0.03, 0.03 - 0.005 - 0.005),  # the arm passes under the disc, 20 mm below it
        (0.09, 0.0, max(0.07 - 0.09 - 0.005, -0.005 - 0.005)),  # the disc cuts the arm
    ]:
        af = _with(ref, rotor_radius=r, rotor_plane_offset=offset, arm_width=w)
        c = clear(af, H_SHAPE)
        assert float(c.disc_arm[0, 1]) == pytest.approx(expect, abs=1e-12)
        assert np.isinf(np.diag(np.asarray(c.disc_arm))).all()  # own arm


# --------------------------------------------------------------------------------------------
# Batching, jit, gradients


@pytest.fixture(scope="module")
def full(ref: mq.Airframe) -> mq.Airframe:
    return _with(
        ref,
        rotor_radius=0.0508,
        arm_width=0.01,
        rotor_plane_offset=jnp.array([-0.02, -0.02, -0.025, -0.02]),
        body_box=jnp.array([0.09, 0.07, 0.04]),
        body_box_center=jnp.array([0.005, 0.0, 0.0]),
    )


def test_batched_equals_looped_and_vmapped(full: mq.Airframe) -> None:
    rng = np.random.default_rng(0)
    theta = rng.uniform(0, np.pi / 2, (2, 3, 4))
    batched = clear(full, theta)
    vmapped = eqx.filter_jit(jax.vmap(jax.vmap(propeller_clearance, (None, 0)), (None, 0)))(
        full, theta
    )
    for i in range(2):
        for j in range(3):
            one = clear(full, theta[i, j])
            for leaf_b, leaf_1, leaf_v in zip(
                jax.tree.leaves(batched),
                jax.tree.leaves(one),
                jax.tree.leaves(vmapped),
                strict=True,
            ):
                b, v = (x if np.ndim(x) == 0 else x[i, j] for x in (leaf_b, leaf_v))
                # batched vs looped vs vmap: the same operations, rounding only
                np.testing.assert_allclose(b, leaf_1, rtol=1e-12, atol=1e-15)
                np.testing.assert_allclose(v, leaf_1, rtol=1e-12, atol=1e-15)
    assert batched.min_clearance.shape == (2, 3)
    assert footprint(full, theta).disc_center.shape == (2, 3, 4, 3)


@pytest.mark.slow  # eager evaluation compiles each operation on its own (~10 s)
def test_jit_equals_eager(full: mq.Airframe) -> None:
    theta = np.deg2rad([10.0, 80.0, 30.0, 60.0])
    eager = propeller_clearance(full, theta)
    for leaf_e, leaf_j in zip(
        jax.tree.leaves(eager), jax.tree.leaves(clear(full, theta)), strict=True
    ):
        # jit vs eager: the same operations, rounding only
        np.testing.assert_allclose(leaf_j, leaf_e, rtol=1e-12, atol=1e-15)


def test_arm_angles_shape_is_checked(full: mq.Airframe) -> None:
    with pytest.raises(mq.ConfigError, match=r"arm_angles.*shape \(\.\.\., 4\)"):
        propeller_clearance(full, jnp.zeros(3))


def _central(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    out = np.zeros_like(x)
    for k in range(x.size):
        e = np.zeros_like(x)
        e.flat[k] = h
        out.flat[k] = (f(x + e) - f(x - e)) / (2 * h)
    return out


@eqx.filter_jit
def _summed(af: mq.Airframe, t: jax.Array, r: jax.Array, quantity: str) -> jax.Array:
    a = eqx.tree_at(lambda a: a.rotor_radius, af, r)
    return jnp.sum(getattr(propeller_clearance(a, t), quantity))


_summed_grad = eqx.filter_jit(jax.grad(_summed, argnums=(1, 2)))


@pytest.mark.parametrize(
    "quantity", ["min_clearance", "overlap_fraction", "body_overlap_fraction", "disc_body"]
)
def test_gradient_matches_central_differences(full: mq.Airframe, quantity: str) -> None:
    theta = np.deg2rad([5.0, 80.0, 12.0, 70.0])
    af = _with(full, body_box=jnp.array([0.3, 0.1, 0.04]))  # discs over the body: fractions > 0
    r0 = np.array([0.0508, 0.055, 0.05, 0.052])

    def f(t: np.ndarray, r: np.ndarray) -> float:
        return float(_summed(af, jnp.asarray(t), jnp.asarray(r), quantity))

    g_t, g_r = _summed_grad(af, jnp.asarray(theta), jnp.asarray(r0), quantity)
    # source: central differences (step 1e-6: truncation ~1e-12, rounding ~1e-10)
    fd_t = _central(lambda t: f(t, r0), theta)
    fd_r = _central(lambda r: f(theta, r), r0)
    assert abs(f(theta, r0)) > 0
    np.testing.assert_allclose(g_t, fd_t, rtol=1e-6, atol=1e-8)  # FD error, see above
    np.testing.assert_allclose(g_r, fd_r, rtol=1e-6, atol=1e-8)


def _everything(af: mq.Airframe, t: jax.Array, r: jax.Array) -> jax.Array:
    c = propeller_clearance(eqx.tree_at(lambda a: a.rotor_radius, af, r), t)
    return (
        c.min_clearance
        + jnp.sum(c.overlap_fraction + c.stacked_overlap_fraction + c.body_overlap_fraction)
        + jnp.sum(jnp.where(jnp.isfinite(c.disc_arm), c.disc_arm, 0.0))
        + jnp.sum(jnp.where(jnp.isfinite(c.disc_body), c.disc_body, 0.0))
        + jnp.sum(c.overlap_area)
    )


_everything_grad = eqx.filter_jit(jax.grad(_everything, argnums=(1, 2)))


@pytest.mark.parametrize(
    "theta_deg", [[0, 90, 0, 90], [45, 45, 45, 45], [0, 0, 0, 0], [90, 90, 90, 90]]
)
@pytest.mark.parametrize("radius", [0.0, 0.035, 0.0508])  # 0.035: discs tangent in H
def test_gradient_finite_everywhere(full: mq.Airframe, theta_deg: list, radius: float) -> None:
    af = _with(full, rotor_radius=radius, rotor_plane_offset=0.0)
    theta = jnp.deg2rad(jnp.array(theta_deg, float))
    g = _everything_grad(af, theta, af.rotor_radius)
    assert all(np.isfinite(np.asarray(x)).all() for x in g)


def _covered_share(centers: np.ndarray, r: float, i: int) -> float:
    """Monte-Carlo share of disc ``i`` inside any other disc (all of radius ``r``)."""
    rng = np.random.default_rng(1)
    p = rng.uniform(-r, r, (400_000, 2))
    p = p[np.sum(p**2, 1) <= r**2] + centers[i]
    covered = np.zeros(len(p), bool)
    for j in range(len(centers)):
        if j != i:
            covered |= np.sum((p - centers[j]) ** 2, 1) <= r**2
    return float(covered.mean())


def test_overlap_fraction_is_the_union_when_the_lenses_are_apart() -> None:
    r = 0.05
    # disc 1 between discs 2 and 3: its two lenses lie at x in [0.03, 0.05] and [-0.05, -0.03]
    apart = np.array([[0.0, 0.0], [0.08, 0.0], [-0.08, 0.0], [1.0, 0.0]])
    # discs 2 and 3 also overlap each other inside disc 1 (the point (0.03, 0.03) is in all 3)
    crowded = np.array([[0.0, 0.0], [0.06, 0.0], [0.0, 0.06], [1.0, 0.0]])
    fa, fc = (
        float(fclear(_footprint(np.c_[c, np.zeros(4)], r)).overlap_fraction[0])
        for c in (apart, crowded)
    )
    # source: a Monte-Carlo count of disc 1's points inside any other disc; standard error
    # sqrt(f (1 - f) / N) <= 1e-3 for N ~ 3e5: 3 sigma
    assert fa == pytest.approx(_covered_share(apart, r, 0), abs=3e-3)
    # with a triple overlap the sum counts the part inside both others twice: an upper bound,
    # union + |1 cap 2 cap 3| (inclusion-exclusion), the triple part counted by Monte Carlo
    rng = np.random.default_rng(2)
    p = rng.uniform(-r, r, (400_000, 2))
    p = p[np.sum(p**2, 1) <= r**2]
    triple = np.mean(
        (np.sum((p - crowded[1]) ** 2, 1) <= r**2) & (np.sum((p - crowded[2]) ** 2, 1) <= r**2)
    )
    assert triple > 0.02
    assert fc == pytest.approx(_covered_share(crowded, r, 0) + triple, abs=5e-3)  # 2 MC errors


def test_reference_vehicle_discs_have_one_overlapping_neighbour_at_most() -> None:
    # why the sum is exact for the reference vehicle: over the arm range (a 13^4 grid) the
    # second-nearest motor of every motor is >= 166 mm away, so discs up to r = 83 mm overlap
    # one other disc at most (source: the arm table's motor positions, counted here)
    g = np.deg2rad(np.linspace(0.0, 90.0, 13))
    shapes = np.stack(np.meshgrid(g, g, g, g, indexing="ij"), -1).reshape(-1, 4)
    second = min(
        np.sort(np.linalg.norm(m[:, None] - m[None], axis=-1) + 9 * np.eye(4), -1)[:, 1].min()
        for m in map(_motors, shapes)
    )
    assert second > 0.166


# --------------------------------------------------------------------------------------------
# Over the reachable shapes


def test_overlap_map_reference_vehicle(ref: mq.Airframe) -> None:
    r = 0.0508
    om = overlap_map(_with(ref, rotor_radius=r), n=7)
    # source: neighbouring motors come closest (2 h = 70 mm) with one arm at 0 and its
    # neighbour at 90 deg, the range's limits (H-like pairs); the other parts are farther
    assert om.worst_clearance == pytest.approx(0.070 - 2 * r, abs=1e-12)
    assert om.worst_parts.startswith("disc") and " - disc " in om.worst_parts
    # source: an independent count over the same grid from the arm table's motor positions
    grid = np.deg2rad(np.linspace(0.0, 90.0, 7))
    shapes = np.stack(np.meshgrid(grid, grid, grid, grid, indexing="ij"), -1).reshape(-1, 4)
    count = 0
    for t in shapes:
        m = _motors(t)
        d = np.linalg.norm(m[:, None] - m[None], axis=-1) + np.eye(4)
        count += bool(np.any(d < 2 * r))
    assert om.fraction_overlapping == pytest.approx(count / len(shapes), abs=1e-12)
    np.testing.assert_allclose(om.grid_deg, np.linspace(0.0, 90.0, 7), atol=1e-12)
    assert om.min_clearance.shape == (7, 7, 7, 7) and om.overlaps
    at = om.worst_arm_angles_deg
    c = clear(_with(ref, rotor_radius=r), np.deg2rad(at))
    assert float(c.min_clearance) == pytest.approx(om.worst_clearance, abs=1e-12)
    assert "reachable shapes overlap" in om.summary()


def test_clearance_slice(full: mq.Airframe) -> None:
    s = clearance_slice(full, arms=(0, 1), fixed_deg=45.0, n=9)
    assert s.min_clearance.shape == (9, 9) and s.arms == (0, 1)
    # source: the slice is the same function at the slice's shapes (a spot check)
    theta = np.deg2rad([s.angles_deg[2], s.angles_deg[7], 45.0, 45.0])
    c = clear(full, theta)
    assert s.min_clearance[2, 7] == pytest.approx(float(c.min_clearance), abs=1e-12)
    np.testing.assert_allclose(s.arm_angles_deg[2, 7], np.rad2deg(theta), atol=1e-12)
    with pytest.raises(mq.ConfigError, match="arms"):
        clearance_slice(full, arms=(1, 1))
    with pytest.raises(mq.ConfigError, match="n"):
        clearance_slice(full, n=1)


# --------------------------------------------------------------------------------------------
# The load-time check


def _default_dict(radius: float) -> dict:
    text = (resources.files("morphquad") / "presets" / "default.toml").read_text()
    data = copy.deepcopy(tomllib.loads(text))
    data["rotors"]["radius"] = radius
    data["rotors"]["plane_offset"] = 0.0
    data["arms"]["width"] = 0.0
    data["body"]["box"] = [0.0, 0.0, 0.0]
    return data


def test_load_warns_on_overlapping_propellers() -> None:
    with pytest.warns(mq.ClearanceWarning) as record:
        mq.airframe_from_dict(_default_dict(0.0508), source="test.toml")
    msg = str(record[0].message)
    # source: the H-like neighbours 70 mm apart: 70 - 2 x 50.8 = -31.6 mm
    assert "'default'" in msg and "-31.6 mm" in msg and "disc" in msg
    assert "% of the 2401 reachable shapes" in msg and "at arm angles [" in msg


def test_strict_refuses_overlapping_propellers() -> None:
    with pytest.raises(mq.ConfigError, match=r"rotors\.radius.*at arm angles \[") as err:
        mq.airframe_from_dict(_default_dict(0.0508), strict=True)
    assert "-31.6 mm" in str(err.value) and "smaller propellers" in str(err.value)


@pytest.mark.parametrize("radius", [0.0, 0.03])
def test_no_warning_without_overlap(radius: float) -> None:
    # 0.03: 70 - 2 x 30 = 10 mm between H neighbours, 40 mm to the neighbouring arm
    with warnings.catch_warnings():
        warnings.simplefilter("error", mq.ClearanceWarning)
        af = mq.airframe_from_dict(_default_dict(radius), strict=True)
    assert float(af.rotor_radius[0]) == radius


@pytest.mark.parametrize("name", ["default", "x4morf", "racer-5in", "micro"])
def test_load_check_fast_compile_gives_the_default_numbers(name: str) -> None:
    # The load check compiles its grid with XLA's fastest CPU options (LLVM -O0, no fusion
    # emitters), a combination measured to miscompile disc_rectangle_area
    # (docs/decisions.md, "Test tiers and workers"). This guards what the check reports: the
    # same grid compiled with XLA's defaults (an independent compilation) must agree.
    from morphquad.airframe import presets

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        af = mq.load_airframe(name)
    rng = np.random.default_rng(3)
    mesh = jnp.asarray(rng.uniform(0.0, np.pi / 2, (200, 4)))
    fast = presets._grid_geometry_cpu(af, mesh, True)
    ref = presets._grid_geometry_other(af, mesh, True)
    # rounding of independent compilations only (1e-12 m, 1e-12 kg m^2 and m)
    for f, r in zip(fast[:3], ref[:3], strict=True):
        np.testing.assert_allclose(np.asarray(f), np.asarray(r), rtol=1e-12, atol=1e-12)
