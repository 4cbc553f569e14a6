"""Signed distances between vehicle parts and the world's solids, on plain arrays.

Solids: oriented boxes (every wall piece and every obstacle box) and the ground half-space.
Parts: discs (propellers), capsules (arms: a segment and a radius) and oriented boxes (body).

Definitions (docs/decisions.md, "World and collisions"):

* The signed distance of a part ``A`` to a solid ``B`` is ``min over x in A of sdf_B(x)``, where
  ``sdf_B`` is the point's signed distance to ``B`` (negative inside). When ``A`` and ``B`` are
  apart this is their Euclidean distance; when they overlap it is minus the depth of ``A``'s
  deepest point inside ``B``; it is zero exactly when they touch. Box-box is the exception:
  overlapping boxes report minus their penetration depth (the separating-axis value).
* A box is ``(center, rot, half)``: centre (m, shape (..., 3)), ``rot`` (shape (..., 3, 3)) whose
  columns are the box's axes in the frame of the centre, half sizes (m, shape (..., 3)).
* The ground is the half-space ``z >= ground_z`` of the NED world (z down): a point at ``z`` has
  signed distance ``ground_z - z`` (positive above the ground).

Numerics: sdf_B is convex, so the minimum along a segment is found by golden-section search
(exact to ``2e-13`` of the segment's length after :data:`SEGMENT_ITERATIONS`); on a disc the rim is
sampled at :data:`RIM_SAMPLES` angles and the best :data:`RIM_REFINED` sampled local minima are
refined by golden section on the tangent of the angle from the sample (no sine or cosine per
step; the reparametrisation is monotone, so unimodality is kept), and the interior minimiser over the disc's plane (the
projection of the box's support point, exact in closed form) is a candidate too. Every
candidate is a point of the part, so a value is never below the true one. Search locations are
computed on stopped gradients and the distance is evaluated at them with live inputs: by the
envelope theorem that is the exact gradient of the minimum where the minimiser is unique.

All functions broadcast over leading axes and are jit-, vmap- and grad-able.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

__all__ = [
    "RIM_REFINED",
    "RIM_SAMPLES",
    "SEGMENT_ITERATIONS",
    "box_box_distance",
    "box_ground_distance",
    "box_support",
    "capsule_box_distance",
    "capsule_ground_distance",
    "capsule_support",
    "disc_box_distance",
    "disc_ground_distance",
    "disc_support",
    "point_box_distance",
    "segment_segment_distance",
]

SEGMENT_ITERATIONS = 60
"""Golden-section iterations along a segment: the bracket shrinks by 0.618^60 = 2.8e-13."""
RIM_SAMPLES = 48
"""Angles sampled on a disc's rim before refinement."""
RIM_REFINED = 2
"""Sampled local minima on the rim refined by golden section."""
RIM_ITERATIONS = 40
"""Golden-section iterations on ``t``, the tangent of the angle from the sampled minimum, over
``|t| <= tan(2 pi / RIM_SAMPLES)``: the bracket 0.263 x 0.618^40 = 1.2e-9 bounds the angle's
error (``|d atan(t) / dt| <= 1``), i.e. 1e-10 m of rim on a 0.1 m propeller."""

_INVPHI = (math.sqrt(5.0) - 1.0) / 2.0
_sg = jax.lax.stop_gradient


def _norm(v: Array) -> Array:
    """Euclidean norm over the last axis, with a zero (not NaN) gradient at 0."""
    sq = jnp.sum(v * v, -1)
    ok = sq > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, sq, 1.0)), 0.0)


def _local(p: Array, center: Array, rot: Array) -> Array:
    """Coordinates of ``p`` in the box frame: ``rot^T (p - center)``."""
    return jnp.einsum("...ji,...j->...i", rot, p - center)


def _dir_local(d: Array, rot: Array) -> Array:
    return jnp.einsum("...ji,...j->...i", rot, d)


def _sdf_local(q: Array, half: Array) -> Array:
    """Signed distance of box-frame points ``q`` (..., 3) to the box ``|q_i| <= half_i``."""
    e = jnp.abs(q) - half
    return _norm(jnp.maximum(e, 0.0)) + jnp.minimum(jnp.max(e, -1), 0.0)


def point_box_distance(p: ArrayLike, center: ArrayLike, rot: ArrayLike, half: ArrayLike) -> Array:
    """Signed distance of points to oriented boxes (negative inside).

    Args:
        p: points (m), shape (..., 3).
        center: box centres (m), shape (..., 3), same frame as ``p``.
        rot: box axes as columns, shape (..., 3, 3).
        half: half sizes (m), shape (..., 3).

    Returns:
        Signed distance (m), shape (...).
    """
    p, center, rot, half = map(jnp.asarray, (p, center, rot, half))
    return _sdf_local(_local(p, center, rot), half)


def _golden(f: Callable[[Array], Array], lo: Array, hi: Array, iters: int) -> Array:
    """Minimiser of ``f`` (elementwise, unimodal on each bracket) on ``[lo, hi]``."""
    x1 = hi - _INVPHI * (hi - lo)
    x2 = lo + _INVPHI * (hi - lo)
    state = (lo, hi, x1, x2, f(x1), f(x2))

    def body(_: int, s: tuple[Array, ...]) -> tuple[Array, ...]:
        lo, hi, x1, x2, f1, f2 = s
        left = f1 <= f2  # the minimum lies in [lo, x2]
        lo_n = jnp.where(left, lo, x1)
        hi_n = jnp.where(left, x2, hi)
        x1_n = jnp.where(left, hi_n - _INVPHI * (hi_n - lo_n), x2)
        x2_n = jnp.where(left, x1, lo_n + _INVPHI * (hi_n - lo_n))
        f_new = f(jnp.where(left, x1_n, x2_n))
        f1_n = jnp.where(left, f_new, f2)
        f2_n = jnp.where(left, f1, f_new)
        return lo_n, hi_n, x1_n, x2_n, f1_n, f2_n

    _, _, x1, x2, f1, f2 = jax.lax.fori_loop(0, iters, body, state)
    return jnp.where(f1 <= f2, x1, x2)


# --------------------------------------------------------------------------------------------
# Capsules (arms)


@functools.partial(jax.jit, static_argnames="iterations")
def capsule_box_distance(
    p0: ArrayLike,
    p1: ArrayLike,
    radius: ArrayLike,
    center: ArrayLike,
    rot: ArrayLike,
    half: ArrayLike,
    *,
    iterations: int = SEGMENT_ITERATIONS,
) -> Array:
    """Signed distance of capsules (segment ``p0``-``p1`` swept by a ball) to oriented boxes.

    Exact: the box's signed distance is convex along the segment, so golden-section search
    (:data:`SEGMENT_ITERATIONS`) plus both end points finds its minimum.

    Args:
        p0: segment starts (m), shape (..., 3).
        p1: segment ends (m), shape (..., 3).
        radius: capsule radius (m), shape (...); 0 = the bare segment.
        center: box centres (m), shape (..., 3).
        rot: box axes as columns, shape (..., 3, 3).
        half: box half sizes (m), shape (..., 3).
        iterations: golden-section iterations (static); the value found exceeds the minimum
            by at most ``|p1 - p0| 0.618^iterations`` (the box's signed distance is 1-Lipschitz).

    Returns:
        Signed distance (m), shape (...).
    """
    p0, p1, radius, center, rot, half = map(jnp.asarray, (p0, p1, radius, center, rot, half))
    a = _local(p0, center, rot)
    b = _local(p1, center, rot)
    a_s, b_s, h_s = _sg(a), _sg(b), _sg(half)

    def f(t: Array) -> Array:
        return _sdf_local(a_s + t[..., None] * (b_s - a_s), h_s)

    shape = jnp.broadcast_shapes(a.shape[:-1], half.shape[:-1])
    t = _golden(f, jnp.zeros(shape, a.dtype), jnp.ones(shape, a.dtype), iterations)
    ts = jnp.stack([jnp.zeros_like(t), jnp.ones_like(t), t], -1)[..., None]
    pts = a[..., None, :] + ts * (b - a)[..., None, :]
    return jnp.min(_sdf_local(pts, half[..., None, :]), -1) - radius


def capsule_ground_distance(
    p0: ArrayLike, p1: ArrayLike, radius: ArrayLike, ground_z: ArrayLike
) -> Array:
    """Signed height of capsules above the ground plane ``z = ground_z`` (NED, m), shape (...)."""
    p0, p1 = jnp.asarray(p0), jnp.asarray(p1)
    return jnp.asarray(ground_z) - jnp.maximum(p0[..., 2], p1[..., 2]) - jnp.asarray(radius)


def capsule_support(p0: ArrayLike, p1: ArrayLike, radius: ArrayLike, d: ArrayLike) -> Array:
    """Support ``max over the capsule of d . x`` for unit directions ``d`` (..., 3); m, (...)."""
    d = jnp.asarray(d)
    s0 = jnp.sum(jnp.asarray(p0) * d, -1)
    s1 = jnp.sum(jnp.asarray(p1) * d, -1)
    return jnp.maximum(s0, s1) + jnp.asarray(radius)


# --------------------------------------------------------------------------------------------
# Discs (propellers)


def _basis(n: Array) -> tuple[Array, Array]:
    """Two unit vectors completing unit ``n`` (..., 3) to an orthonormal basis.

    Duff, Burgess, Christensen, Hery, Kensler, Liani and Villemin, "Building an orthonormal
    basis, revisited", Journal of Computer Graphics Techniques 6(1), 2017, Listing 3. The basis
    flips at ``n_z = 0``; a disc is the same set in either basis, so distances do not.
    """
    x, y, z = n[..., 0], n[..., 1], n[..., 2]
    s = jnp.where(z >= 0, 1.0, -1.0)
    a = -1.0 / (s + z)
    b = x * y * a
    u = jnp.stack([1.0 + s * x * x * a, s * b, -s * x], -1)
    v = jnp.stack([b, s + y * y * a, -y], -1)
    return u, v


def _rim_ab(ab0: Array, t: Array) -> Array:
    """Disc coordinates (..., 2) of the rim point at angle ``atan(t)`` past unit ``ab0``."""
    inv = 1.0 / jnp.sqrt(1.0 + t * t)
    return jnp.stack(
        [(ab0[..., 0] - t * ab0[..., 1]) * inv, (ab0[..., 1] + t * ab0[..., 0]) * inv], -1
    )


def _rim_dir(ab0: Array, t: Array, u: Array, v: Array) -> Array:
    """Unit direction (..., 3) from a disc's centre to the rim point of :func:`_rim_ab`."""
    ab = _rim_ab(ab0, t)
    return ab[..., :1] * u + ab[..., 1:] * v


def _disc_candidates(
    c: Array,
    n: Array,
    r: Array,
    half: Array,
    samples: int = RIM_SAMPLES,
    refined: int = RIM_REFINED,
    iterations: int = RIM_ITERATIONS,
) -> Array:
    """Disc coordinates ``(alpha, beta)``, ``alpha^2 + beta^2 <= 1``, of the candidate points.

    All in the box frame, on stopped inputs: the best rim sample, :data:`RIM_REFINED` refined
    rim minima, the centre and the projection of the box's support point onto the disc's plane
    (pulled onto the disc if outside). Shape (..., refined + 3, 2); ``samples``, ``refined``
    and ``iterations`` default to :data:`RIM_SAMPLES`, :data:`RIM_REFINED`, :data:`RIM_ITERATIONS`.
    """
    u, v = _basis(n)
    ang = jnp.arange(samples) * (2 * math.pi / samples)
    cs = jnp.stack([jnp.cos(ang), jnp.sin(ang)], -1)  # (N, 2)

    def rim(phi: Array) -> Array:
        x = c + r[..., None] * (jnp.cos(phi)[..., None] * u + jnp.sin(phi)[..., None] * v)
        return _sdf_local(x, half)

    pts = c[..., None, :] + r[..., None, None] * (
        cs[:, :1] * u[..., None, :] + cs[:, 1:] * v[..., None, :]
    )
    f = _sdf_local(pts, half[..., None, :])  # (..., N)
    local_min = (f <= jnp.roll(f, 1, -1)) & (f <= jnp.roll(f, -1, -1))
    _, idx = jax.lax.top_k(jnp.where(local_min, -f, -jnp.inf), refined)
    step = 2 * math.pi / samples
    out = [cs[jnp.argmin(f, -1)]]
    for k in range(refined):
        if samples > 4:
            # on t = tan(angle from the sample), |t| <= tan(step): no sine or cosine per step
            ab0 = cs[idx[..., k]]
            reach = jnp.full(f.shape[:-1], math.tan(step), f.dtype)

            def rim_t(t: Array, ab0: Array = ab0) -> Array:
                return _sdf_local(c + r[..., None] * _rim_dir(ab0, t, u, v), half)

            out.append(_rim_ab(ab0, _golden(rim_t, -reach, reach, iterations)))
        else:
            phi0 = idx[..., k] * step
            phi = _golden(rim, phi0 - step, phi0 + step, iterations)
            out.append(jnp.stack([jnp.cos(phi), jnp.sin(phi)], -1))
    out.append(jnp.zeros_like(out[0]))
    # the box point nearest the disc's plane (or a point of their intersection), projected
    nc = jnp.sum(n * c, -1)
    spread = jnp.sum(half * jnp.abs(n), -1)
    lam = jnp.clip(nc / jnp.where(spread > 0, spread, 1.0), -1.0, 1.0)
    q = lam[..., None] * half * jnp.sign(n)
    rel = q - c
    ab = (
        jnp.stack([jnp.sum(rel * u, -1), jnp.sum(rel * v, -1)], -1)
        / jnp.where(r > 0, r, 1.0)[..., None]
    )
    length = _norm(ab)
    out.append(ab / jnp.maximum(length, 1.0)[..., None])
    return jnp.stack(out, -2)


@functools.partial(jax.jit, static_argnames=("rim_samples", "rim_refined", "rim_iterations"))
def disc_box_distance(
    center: ArrayLike,
    normal: ArrayLike,
    radius: ArrayLike,
    box_center: ArrayLike,
    box_rot: ArrayLike,
    box_half: ArrayLike,
    *,
    rim_samples: int = RIM_SAMPLES,
    rim_refined: int = RIM_REFINED,
    rim_iterations: int = RIM_ITERATIONS,
) -> Array:
    """Signed distance of discs (zero thickness) to oriented boxes.

    Args:
        center: disc centres (m), shape (..., 3).
        normal: unit normals of the discs' planes, shape (..., 3).
        radius: disc radii (m), shape (...).
        box_center: box centres (m), shape (..., 3).
        box_rot: box axes as columns, shape (..., 3, 3).
        box_half: box half sizes (m), shape (..., 3).
        rim_samples: angles sampled on the rim (static, default :data:`RIM_SAMPLES`).
        rim_refined: sampled local minima refined (static, default :data:`RIM_REFINED`).
        rim_iterations: golden-section iterations of each refinement (static, default
            :data:`RIM_ITERATIONS`): the angle is found to ``2 tan(2 pi / rim_samples)
            0.618^rim_iterations`` rad (``(4 pi / rim_samples) 0.618^rim_iterations`` for
            ``rim_samples <= 4``, searched on the angle itself), i.e. ``r`` times that on the
            rim.

    Returns:
        Signed distance (m), shape (...): exact when apart (the minimum on the rim is found by
        sampling and refinement, the interior one in closed form) and never below the truth;
        negative whenever the disc's rim or centre or the box's support point is inside.
    """
    center, normal, radius = map(jnp.asarray, (center, normal, radius))
    box_center, box_rot, box_half = map(jnp.asarray, (box_center, box_rot, box_half))
    c = _local(center, box_center, box_rot)
    n = _dir_local(normal, box_rot)
    shape = jnp.broadcast_shapes(c.shape[:-1], radius.shape, box_half.shape[:-1])
    c, n = jnp.broadcast_to(c, (*shape, 3)), jnp.broadcast_to(n, (*shape, 3))
    r = jnp.broadcast_to(radius, shape)
    half = jnp.broadcast_to(box_half, (*shape, 3))
    ab = _sg(
        _disc_candidates(
            _sg(c), _sg(n), _sg(r), _sg(half), rim_samples, rim_refined, rim_iterations
        )
    )
    u, v = _basis(n)
    pts = c[..., None, :] + r[..., None, None] * (
        ab[..., :1] * u[..., None, :] + ab[..., 1:] * v[..., None, :]
    )
    return jnp.min(_sdf_local(pts, half[..., None, :]), -1)


def disc_support(center: ArrayLike, normal: ArrayLike, radius: ArrayLike, d: ArrayLike) -> Array:
    """Support ``max over the disc of d . x`` for unit directions ``d`` (..., 3); m, (...).

    ``d . c + r |d - (d . n) n|``: a disc tilted by ``a`` from ``d``'s normal plane reaches
    ``r cos(a)`` along ``d``.
    """
    center, normal, d = map(jnp.asarray, (center, normal, d))
    perp = d - jnp.sum(d * normal, -1, keepdims=True) * normal
    return jnp.sum(center * d, -1) + jnp.asarray(radius) * _norm(perp)


def disc_ground_distance(
    center: ArrayLike, normal: ArrayLike, radius: ArrayLike, ground_z: ArrayLike
) -> Array:
    """Signed height of discs above the ground plane ``z = ground_z`` (NED, m), shape (...)."""
    c = jnp.asarray(center)
    e3 = jnp.zeros_like(c).at[..., 2].set(1.0)
    return jnp.asarray(ground_z) - disc_support(c, normal, radius, e3)


# --------------------------------------------------------------------------------------------
# Boxes (body)


def box_support(center: ArrayLike, rot: ArrayLike, half: ArrayLike, d: ArrayLike) -> Array:
    """Support ``max over the box of d . x`` for directions ``d`` (..., 3); m, shape (...)."""
    center, rot, half, d = map(jnp.asarray, (center, rot, half, d))
    return jnp.sum(center * d, -1) + jnp.sum(half * jnp.abs(_dir_local(d, rot)), -1)


def box_ground_distance(
    center: ArrayLike, rot: ArrayLike, half: ArrayLike, ground_z: ArrayLike
) -> Array:
    """Signed height of oriented boxes above the ground plane ``z = ground_z`` (NED, m)."""
    c = jnp.asarray(center)
    e3 = jnp.zeros_like(c).at[..., 2].set(1.0)
    return jnp.asarray(ground_z) - box_support(c, rot, half, e3)


def segment_segment_distance(p0: ArrayLike, p1: ArrayLike, q0: ArrayLike, q1: ArrayLike) -> Array:
    """Distance between segments ``p0``-``p1`` and ``q0``-``q1`` (m, shapes (..., 3) -> (...)).

    Closest points by Ericson, *Real-Time Collision Detection*, Morgan Kaufmann 2005, section
    5.1.9 (degenerate and parallel segments included), located on stopped gradients.
    """
    p0, p1, q0, q1 = map(jnp.asarray, (p0, p1, q0, q1))
    s, t = _segment_params(_sg(p0), _sg(p1), _sg(q0), _sg(q1))
    d = p0 + s[..., None] * (p1 - p0) - q0 - t[..., None] * (q1 - q0)
    return _norm(d)


def _segment_params(p0: Array, p1: Array, q0: Array, q1: Array) -> tuple[Array, Array]:
    d1, d2, w = p1 - p0, q1 - q0, p0 - q0
    a = jnp.sum(d1 * d1, -1)
    e = jnp.sum(d2 * d2, -1)
    b = jnp.sum(d1 * d2, -1)
    c = jnp.sum(d1 * w, -1)
    f = jnp.sum(d2 * w, -1)
    tiny = 1e-30
    a_ok, e_ok = a > tiny, e > tiny
    a_s, e_s = jnp.where(a_ok, a, 1.0), jnp.where(e_ok, e, 1.0)
    denom = a * e - b * b
    par = denom <= 1e-12 * a * e + tiny
    s = jnp.where(par, 0.0, jnp.clip((b * f - c * e) / jnp.where(par, 1.0, denom), 0.0, 1.0))
    s = jnp.where(a_ok, s, 0.0)
    t = jnp.where(e_ok, (b * s + f) / e_s, 0.0)
    s_low = jnp.where(a_ok, jnp.clip(-c / a_s, 0.0, 1.0), 0.0)
    s_high = jnp.where(a_ok, jnp.clip((b - c) / a_s, 0.0, 1.0), 0.0)
    s = jnp.where(t < 0, s_low, jnp.where(t > 1, s_high, s))
    t = jnp.clip(t, 0.0, 1.0)
    return s, t


# NumPy constants (float32: exact, and no promotion of float32 inputs): a module-level JAX
# array would start JAX's backend at import, before a user can ask for CPU devices
_CORNERS = np.array(
    [[sx, sy, sz] for sx in (-1.0, 1.0) for sy in (-1.0, 1.0) for sz in (-1.0, 1.0)],
    dtype=np.float32,
)


# the 4 edges of a box along each axis: start corners (sign -1 on that axis), shape (3, 4)
_EDGE_STARTS = np.array(
    [[k for k in range(8) if not (k >> (2 - ax)) & 1] for ax in range(3)], dtype=np.int32
)


def _in_frame(rb: Array, v: Array) -> Array:
    """``rb^T v`` for vectors ``v`` (..., 3) or matrices (..., 3, 3), products written out."""
    if v.ndim == rb.ndim:
        return jnp.sum(rb[..., :, :, None] * v[..., :, None, :], -3)
    return jnp.sum(rb * v[..., :, None], -2)


def _sat_local(c: Array, r: Array, ha: Array, hb: Array) -> Array:
    """:func:`_sat` in ``b``'s frame (m, (...)).

    ``a`` at ``c`` with axes the columns of ``r`` (a rotation), ``b`` at the origin along the
    axes. The 15 separations in closed form (Gottschalk, Lin and Manocha, "OBBTree", SIGGRAPH
    1996, the OBB overlap test): along ``b``'s axis ``j``, ``a``'s axis ``i`` and their cross
    product ``e_j x a_i``, the last divided by its length ``|e_j x a_i|``.
    """
    ar = jnp.abs(r)  # ar[j, i] = |e_j . a_i|
    gap_b = jnp.abs(c) - hb - jnp.sum(ar * ha[..., None, :], -1)
    gap_a = jnp.abs(jnp.sum(r * c[..., :, None], -2)) - ha - jnp.sum(ar * hb[..., :, None], -2)
    # rows j + 1 and j + 2, columns i + 1 and i + 2 (mod 3)
    r1, r2 = jnp.roll(r, -1, -2), jnp.roll(r, -2, -2)
    ar1, ar2 = jnp.abs(r1), jnp.abs(r2)
    c1, c2 = jnp.roll(c, -1, -1)[..., :, None], jnp.roll(c, -2, -1)[..., :, None]
    h1, h2 = jnp.roll(hb, -1, -1)[..., :, None], jnp.roll(hb, -2, -1)[..., :, None]
    g1, g2 = jnp.roll(ha, -1, -1)[..., None, :], jnp.roll(ha, -2, -1)[..., None, :]
    num = jnp.abs(c2 * r1 - c1 * r2)  # |(e_j x a_i) . c| = |(a_i x c)_j|
    rad = h1 * ar2 + h2 * ar1 + g1 * jnp.roll(ar, -2, -1) + g2 * jnp.roll(ar, -1, -1)
    length = _norm(jnp.stack([r1, r2], -1))
    ok = length > 1e-9
    gap_x = jnp.where(ok, (num - rad) / jnp.where(ok, length, 1.0), -jnp.inf)
    return jnp.maximum(
        jnp.maximum(jnp.max(gap_b, -1), jnp.max(gap_a, -1)), jnp.max(gap_x, (-2, -1))
    )


def _edge_params(p0: Array, da: Array, hb: Array) -> tuple[Array, Array]:
    """Closest-point parameters of ``a``'s 12 edges and ``b``'s 12 in ``b``'s frame.

    ``a``'s edge ``(i, m)`` starts at ``p0[..., i, m, :]`` with direction ``da[..., i, :]``,
    ``b``'s edge ``(j, n)`` at its corner ``_EDGE_STARTS[j, n]`` times ``hb`` with direction
    ``2 hb_j e_j``. The closest points of the two lines (Ericson 2005, 5.1.9), each clipped to
    its segment: exact whenever the segments' closest pair lies inside both, and otherwise a
    pair of points of the two edges (never below their distance) while the pair's distance
    is that of a vertex to the other edge, which the vertex-box distances already give (and
    parallel edges are closest at a vertex too). The per-direction products (``a``, ``b``,
    ``e``, the denominator) are formed once per axis pair. Shapes (..., 3, 4, 3, 4).
    """
    eye = jnp.eye(3, dtype=hb.dtype)
    q0 = _CORNERS[_EDGE_STARTS] * hb[..., None, None, :]  # (..., 3, 4, 3)
    db = 2.0 * hb[..., :, None] * eye  # (..., 3, 3): b's edge directions
    a = jnp.sum(da * da, -1)[..., :, None, None, None]  # (..., 3, 1, 1, 1)
    e = jnp.sum(db * db, -1)[..., None, None, :, None]  # (..., 1, 1, 3, 1)
    b = (da * 2.0 * hb[..., None, :])[..., :, None, :, None]  # d_a . d_b: (..., 3, 1, 3, 1)
    # c = d_a . (p0 - q0), f = d_b . (p0 - q0) = 2 hb_j (p0_j + hb_j) (b's starts at -hb_j)
    c = (
        jnp.sum(da[..., :, None, :] * p0, -1)[..., :, :, None, None]
        - jnp.sum(da[..., :, None, None, :] * q0[..., None, :, :, :], -1)[..., :, None, :, :]
    )
    hb3 = hb[..., None, None, :]
    f = (2.0 * hb3 * (p0 + hb3))[..., :, :, :, None]
    tiny = 1e-30
    denom = a * e - b * b
    par = denom <= 1e-12 * a * e + tiny  # parallel or degenerate: any pair of points
    inv_d = 1.0 / jnp.where(par, 1.0, denom)
    inv_e = 1.0 / jnp.where(e > tiny, e, 1.0)
    s = jnp.where(par, 0.0, jnp.clip((b * f - c * e) * inv_d, 0.0, 1.0))
    t = jnp.where(par, f * inv_e, (a * f - b * c) * inv_d)
    return s, jnp.clip(t, 0.0, 1.0)


def _box_box_local(c: Array, r: Array, ha: Array, hb: Array) -> Array:
    """:func:`box_box_distance` in ``b``'s frame (m, (...)).

    Box ``a`` at ``c`` with axes the columns of ``r``, box ``b`` at the origin along the axes.
    """
    sat = _sat_local(c, r, ha, hb)
    va = c[..., None, :] + jnp.sum(
        (_CORNERS * ha[..., None, :])[..., :, None, :] * r[..., None, :, :], -1
    )
    vb = _CORNERS * hb[..., None, :] - c[..., None, :]  # b's corners relative to a, b's frame
    vb_a = jnp.sum(r[..., None, :, :] * vb[..., :, :, None], -2)  # in a's frame
    d_vert = jnp.minimum(
        jnp.min(_sdf_local(va, hb[..., None, :]), -1),
        jnp.min(_sdf_local(vb_a, ha[..., None, :]), -1),
    )
    p0 = va[..., _EDGE_STARTS, :]  # (..., 3, 4, 3)
    da = 2.0 * ha[..., :, None] * r.swapaxes(-1, -2)  # (..., 3, 3): a's edge directions
    s, t = _edge_params(_sg(p0), _sg(da), _sg(hb))
    q0 = _CORNERS[_EDGE_STARTS] * hb[..., None, None, :]
    db = 2.0 * hb[..., :, None] * jnp.eye(3, dtype=hb.dtype)
    pa = p0[..., :, :, None, None, :] + s[..., None] * da[..., :, None, None, None, :]
    pb = q0[..., None, None, :, :, :] + t[..., None] * db[..., None, None, :, None, :]
    d_edge = jnp.min(_norm(pa - pb), (-4, -3, -2, -1))
    return jnp.where(sat > 0, jnp.minimum(d_vert, d_edge), sat)


@jax.jit
def box_box_distance(
    center_a: ArrayLike,
    rot_a: ArrayLike,
    half_a: ArrayLike,
    center_b: ArrayLike,
    rot_b: ArrayLike,
    half_b: ArrayLike,
) -> Array:
    """Signed distance between oriented boxes ``a`` and ``b`` (m, shape (...)).

    Overlapping: minus the penetration depth, the separating-axis value over the 15 axes (face
    normals of each box and the cross products of their edges), exact for boxes. Apart: the
    exact distance, the least of the 16 vertex-box distances and the 144 edge-edge distances
    (a closest pair of points always has a vertex or an edge-edge pair, Ericson 2005, 5.2).
    Everything is computed in ``b``'s frame, where ``b``'s edges lie along the axes (the
    separating-axis values in closed form, :func:`_sat_local`), so ``rot_a`` and ``rot_b``
    must be rotations; their gradients are those along rotations.
    """
    ca, ra, ha, cb, rb, hb = map(jnp.asarray, (center_a, rot_a, half_a, center_b, rot_b, half_b))
    shape = jnp.broadcast_shapes(ca.shape[:-1], ha.shape[:-1], cb.shape[:-1], hb.shape[:-1])
    ha, hb = jnp.broadcast_to(ha, (*shape, 3)), jnp.broadcast_to(hb, (*shape, 3))
    rb = jnp.broadcast_to(rb, (*shape, 3, 3))
    c = jnp.broadcast_to(_in_frame(rb, ca - cb), (*shape, 3))
    r = jnp.broadcast_to(_in_frame(rb, jnp.broadcast_to(ra, (*shape, 3, 3))), (*shape, 3, 3))
    return _box_box_local(c, r, ha, hb)
