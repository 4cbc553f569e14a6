"""Clearance to the world at every control sample: cheap bounds, exact where it matters.

The exact signed distances of :mod:`morphquad.world` (discs, arm capsules and the body box
against every wall piece and box) cost about 0.4 ms per pose, ten times a whole control
sample. The simulator therefore computes, per sample (:func:`sample_clearance`):

1. a **lower bound** of every part-piece distance: the part's bounding box in the piece's
   frame (a disc of radius ``r`` and unit normal ``n`` reaches ``r sqrt(1 - n_i^2)`` along
   axis ``i``; a capsule its segment's half extent plus its radius; the body box the sum of its
   half sizes times ``|R_ij|``) against the piece: the signed distance of the bounding box's
   centre to the piece grown by the bounding box's half sizes. Two boxes with the same axes
   are apart by exactly that, and the part lies inside its bounding box, so the value is never
   above the part's true signed distance (negative values included: docs/decisions.md);
2. where any bound is below :data:`EXACT_WITHIN` (m; ``exact_within`` of
   :func:`sample_clearance`), the **exact** distance
   (:func:`morphquad.world.disc_box_distance`, :func:`~morphquad.world.capsule_box_distance`,
   :func:`~morphquad.world.box_box_distance`) of each part to those of its
   :data:`REFINED_PIECES` nearest pieces by bound whose bound is below the threshold;
3. the ground (closed forms, exact) for every part.

The logged minimum is therefore exact whenever the vehicle is within :data:`EXACT_WITHIN`
of an obstacle and the closest pair is among the refined ones, and a lower bound otherwise
(never above the exact value of :func:`morphquad.world.vehicle_clearance`). Every threshold
``>= 0`` finds the same contacts (a negative exact distance has a negative bound, so it is
refined): a smaller one only makes the logged value a bound over more of the flight, and
costs less (MorphGap uses 0, ``MorphGapParams.exact_clearance_within``). In a single run the
exact step is skipped (``lax.cond``) on the samples where every bound exceeds the threshold.
Under ``vmap`` (a batch of ``B``) only the wanted pairs are computed: for each kind of part
(discs, arms, body) they are gathered in passes of ``ceil(B k REFINED_PIECES /``
:data:`PAIR_DIVISOR` ``)`` slots, computed and scattered back; none wanted, nothing runs. Each
env gets the very value a single run would (the same functions on the same inputs).

Everything is jit-, vmap- and grad-able with respect to the vehicle's and the walls' parameters.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array

from ..airframe import Airframe, footprint, mass_properties
from ..config.validators import NONNEG, check_number
from ..frames import quat_to_rotmat
from ..world import (
    Parts,
    World,
    box_box_distance,
    box_ground_distance,
    capsule_box_distance,
    capsule_ground_distance,
    disc_box_distance,
    disc_ground_distance,
    pieces,
    vehicle_parts,
)

__all__ = [
    "EXACT_WITHIN",
    "PAIR_DIVISOR",
    "REFINED_PIECES",
    "SampleClearance",
    "clearance_bounds",
    "sample_clearance",
    "state_clearance",
]

EXACT_WITHIN = 0.5
"""Distance (m) below which the clearance is computed exactly (above it: the lower bound)."""
REFINED_PIECES = 2
"""Nearest pieces (by bound) of each part whose exact distance is computed."""
PAIR_DIVISOR = 16
"""Under ``vmap`` over ``B`` envs, the wanted part-piece pairs of each kind of part (``B k
REFINED_PIECES`` candidates) are refined in passes of ``ceil(candidates / PAIR_DIVISOR)``
gathered slots."""
SEGMENT_ITERATIONS = 24
"""Golden-section iterations along an arm: within ``L 0.618^24 = 9.6e-6 L`` of the minimum
(2 um on a 0.2 m arm)."""
RIM_SAMPLES = 16
"""Angles sampled on a propeller's rim."""
RIM_REFINED = 1
"""Sampled rim minima refined."""
RIM_ITERATIONS = 21
"""Golden-section iterations on the rim (on the tangent of the angle from the sample,
:func:`morphquad.world.disc_box_distance`): ``2 tan(2 pi / 16) 0.618^21 = 3.4e-5`` rad, 2.2 um
on a 0.0635 m propeller (within the 3 um that 20 steps on the angle itself gave)."""

_sg = jax.lax.stop_gradient


class SampleClearance(eqx.Module):
    """The vehicle's clearance to the world at one sample.

    Attributes:
        minimum: least signed distance of any part to any obstacle (m), negative = contact,
            shape (...); ``inf`` when nothing can be reached.
        part: index of the closest part (:meth:`morphquad.world.Parts.labels`), int32, (...).
        obstacle: index of the closest obstacle (:meth:`morphquad.world.World.obstacle_labels`),
            int32, (...).
    """

    minimum: Array
    part: Array
    obstacle: Array


def _safe_sqrt(x: Array) -> Array:
    ok = x > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, x, 1.0)), 0.0)


def _sdf(q: Array, half: Array) -> Array:
    """Signed distance of piece-frame points ``q`` to boxes ``|q_i| <= half_i`` (m)."""
    e = jnp.abs(q) - half
    pos = jnp.maximum(e, 0.0)
    sq = jnp.sum(pos * pos, -1)
    ok = sq > 0
    outside = jnp.where(ok, jnp.sqrt(jnp.where(ok, sq, 1.0)), 0.0)
    return outside + jnp.minimum(jnp.max(e, -1), 0.0)


def _arm_radius(parts: Parts) -> Array:
    return jnp.broadcast_to(jnp.asarray(parts.arm_radius), parts.disc_radius.shape)


def _in_axes(rt: Array, v: Array) -> Array:
    """``v`` in every piece's axes: ``rt[p] @ v[..., p, :]`` (m), shape (n, P, 3).

    ``rt`` (P, 3, 3) holds each piece's axes as rows, ``v`` is (n, 3) (the same vectors for
    every piece) or (n, P, 3). Written as three products and sums rather than an ``einsum``:
    under ``vmap`` a batched contraction of 3-vectors becomes a dot of tiny matrices, which
    XLA's CPU backend runs several times slower than the elementwise form.
    """
    if v.ndim == 2:
        v = v[:, None, :]
    return (
        rt[None, :, :, 0] * v[..., 0:1]
        + rt[None, :, :, 1] * v[..., 1:2]
        + rt[None, :, :, 2] * v[..., 2:3]
    )


def clearance_bounds(parts: Parts, center: Array, rot: Array, half: Array) -> Array:
    """Lower bounds (m) of every part's signed distance to every piece (see the module doc).

    Args:
        parts: one vehicle's parts, world frame (no batch axes: ``k`` discs and arms).
        center: piece centres (m), shape (P, 3).
        rot: piece axes as columns, shape (P, 3, 3).
        half: piece half sizes (m), shape (P, 3).

    Returns:
        Shape (2 k + 1, P): rows discs, arms, body.
    """
    rt = jnp.swapaxes(rot, -1, -2)  # (P, 3, 3): rows = the piece's axes

    def local(p: Array) -> Array:  # (n, 3) world points -> (n, P, 3) piece coordinates
        return _in_axes(rt, p[:, None, :] - center)

    n_loc = _in_axes(rt, parts.disc_normal)
    e_disc = parts.disc_radius[:, None, None] * _safe_sqrt(1.0 - n_loc * n_loc)
    mid = 0.5 * (parts.arm_start + parts.arm_end)
    e_arm = jnp.abs(_in_axes(rt, 0.5 * (parts.arm_end - parts.arm_start)))
    e_arm = e_arm + _arm_radius(parts)[:, None, None]
    # row k of r_body: the body's axis k in the pieces' axes, (3, P, 3)
    r_body = _in_axes(rt, jnp.swapaxes(parts.body_rot, -1, -2))
    e_body = jnp.sum(jnp.abs(r_body) * parts.body_half[:, None, None], 0)  # (P, 3)
    d_disc = _sdf(local(parts.disc_center), half + e_disc)
    d_arm = _sdf(local(mid), half + e_arm)
    d_body = _sdf(local(parts.body_center[None]), half + e_body[None])
    return jnp.concatenate([d_disc, d_arm, d_body], 0)


def _nearest(bound: Array, n_pieces: int) -> tuple[Array, Array]:
    """Each part's :data:`REFINED_PIECES` nearest pieces by bound: indices and bounds.

    Both of shape (..., 2 k + 1, n_ref); the nearest first, ties to the lower index. Found by
    repeated ``argmin`` over the pieces (a handful): ``lax.top_k`` costs about a tenth of a
    whole batched env step on the CPU.
    """
    n_ref = min(REFINED_PIECES, n_pieces)
    b = _sg(bound)
    pieces_ = jnp.arange(n_pieces)
    picked = []
    for _ in range(n_ref):
        i = jnp.argmin(b, -1)
        picked.append(i)
        b = jnp.where(pieces_ == i[..., None], jnp.inf, b)
    idx = jnp.stack(picked, -1)
    return idx, jnp.take_along_axis(bound, idx, -1)


def _disc_exact(center: Array, normal: Array, radius: Array, c: Array, r: Array, h: Array) -> Array:
    d: Array = disc_box_distance(
        center,
        normal,
        radius,
        c,
        r,
        h,
        rim_samples=RIM_SAMPLES,
        rim_refined=RIM_REFINED,
        rim_iterations=RIM_ITERATIONS,
    )
    return d


def _arm_exact(start: Array, end: Array, radius: Array, c: Array, r: Array, h: Array) -> Array:
    d: Array = capsule_box_distance(start, end, radius, c, r, h, iterations=SEGMENT_ITERATIONS)
    return d


def _refine(
    parts: Parts, center: Array, rot: Array, half: Array, bound: Array, within: float
) -> Array:
    """``bound`` with each part's :data:`REFINED_PIECES` nearest pieces made exact.

    Only the pairs whose bound is below ``within`` (m); every other pair keeps its bound.
    """
    k = parts.disc_center.shape[0]
    idx, b_sel = _nearest(bound, center.shape[0])
    c, r, h = center[idx], rot[idx], half[idx]
    d_disc = _disc_exact(
        parts.disc_center[:, None, :],
        parts.disc_normal[:, None, :],
        parts.disc_radius[:, None],
        c[:k],
        r[:k],
        h[:k],
    )
    d_arm = _arm_exact(
        parts.arm_start[:, None, :],
        parts.arm_end[:, None, :],
        _arm_radius(parts)[:, None],
        c[k : 2 * k],
        r[k : 2 * k],
        h[k : 2 * k],
    )
    d_body = box_box_distance(
        parts.body_center[None, :],
        parts.body_rot[None],
        parts.body_half[None, :],
        c[-1],
        r[-1],
        h[-1],
    )
    exact = jnp.concatenate([d_disc, d_arm, d_body[None]], 0)
    # the exact value is never below the bound; the maximum keeps a lower bound if rounding
    # of the search ever put it a hair under
    value = jnp.where(b_sel < within, jnp.maximum(exact, b_sel), b_sel)
    rows = jnp.arange(bound.shape[0])[:, None]
    return bound.at[rows, idx].set(value)


_Args = tuple[Parts, Array, Array, Array, Array]


def _near(args: _Args, within: float) -> Array:
    return jnp.min(_sg(args[-1])) < within


def _cond_refine(args: _Args, within: float) -> Array:
    """The exact step where a bound is within ``within`` (m), skipped elsewhere."""
    out: Array = jax.lax.cond(
        _near(args, within),
        lambda a: _refine(a[0], a[1], a[2], a[3], a[4], within),
        lambda a: a[-1],
        args,
    )
    return out


def _slots(batch: int, divisor: int) -> int:
    """Slots of one pass of the compacted exact step: ``ceil(batch / divisor)``, at least 1."""
    return max(1, -(-batch // divisor))


# one kind of part under the pair compaction: (first row, rows, the exact distance of flat
# pairs from the batched parts at env e and part j, and the piece's centre, axes, half sizes)
_PairKind = tuple[int, int, Callable[[Parts, Array, Array, Array, Array, Array], Array]]


def _pair_kinds(k: int) -> tuple[_PairKind, ...]:
    def disc(pa: Parts, e: Array, j: Array, c: Array, r: Array, h: Array) -> Array:
        return _disc_exact(
            pa.disc_center[e, j], pa.disc_normal[e, j], pa.disc_radius[e, j], c, r, h
        )

    def arm(pa: Parts, e: Array, j: Array, c: Array, r: Array, h: Array) -> Array:
        return _arm_exact(pa.arm_start[e, j], pa.arm_end[e, j], pa.arm_radius[e, j], c, r, h)

    def body(pa: Parts, e: Array, j: Array, c: Array, r: Array, h: Array) -> Array:
        d: Array = box_box_distance(pa.body_center[e], pa.body_rot[e], pa.body_half[e], c, r, h)
        return d

    return ((0, k, disc), (k, k, arm), (2 * k, 1, body))


def _pair_pass(kind: _PairKind, args: _Args, idx: Array, want: Array, out: Array) -> Array:
    """The exact distances of one kind's wanted pairs, scattered into ``out`` (B, 2 k + 1, P).

    Every leaf of ``args`` has the batch axis first (the arm radius as (B, k)). ``idx`` and
    ``want`` (B, 2 k + 1, n_ref): each part's nearest pieces and whether the pair is refined.
    The wanted pairs are gathered into passes of ``ceil(pairs /`` :data:`PAIR_DIVISOR` ``)``
    slots (a loop of ``ceil(count / slots)`` trips); the fill slots are dropped on scatter.
    """
    row0, n, fn = kind
    parts, center, rot, half, bound = args
    size, _, n_ref = idx.shape
    m = want[:, row0 : row0 + n, :].reshape(-1)
    total = m.shape[0]
    slots = _slots(total, PAIR_DIVISOR)
    count = jnp.sum(m.astype(jnp.int32))
    (order,) = jnp.nonzero(m, size=total + slots, fill_value=total)

    def one(i: Array, acc: Array) -> Array:
        flat = jax.lax.dynamic_slice_in_dim(order, i * slots, slots)
        f = jnp.minimum(flat, total - 1)
        e, j, sl = f // (n * n_ref), (f // n_ref) % n, f % n_ref
        row = row0 + j
        piece = idx[e, row, sl]
        d = fn(parts, e, j, center[e, piece], rot[e, piece], half[e, piece])
        value = jnp.maximum(d, bound[e, row, piece])
        e = jnp.where(flat < total, e, size)  # out of range: dropped
        return acc.at[e, row, piece].set(value, mode="drop")

    result: Array = jax.lax.fori_loop(0, (count + slots - 1) // slots, one, out)
    return result


def _compacted(axis_size: int, in_batched: Any, args: _Args, within: float) -> tuple[Array, bool]:
    """Under ``vmap``: the exact step for the wanted pairs only (compaction).

    A plain ``lax.cond`` would become a select running the exact step for every env. Here
    each part's :data:`REFINED_PIECES` nearest pieces are found for every env, and the pairs
    whose bound is under ``within`` are counted per kind of part (discs, arms, body): none,
    the bounds are returned; otherwise the wanted pairs are gathered, computed and scattered
    back (:func:`_pair_pass`). Every row is :func:`_refine`'s value on that env's inputs if
    it is near and its bounds otherwise, as :func:`_cond_refine` gives it.
    """
    batched = [bool(b) for b in jax.tree_util.tree_leaves(in_batched)]
    leaves, tree = jax.tree_util.tree_flatten(args)
    full = [
        x if b else jnp.broadcast_to(x, (axis_size, *jnp.shape(x)))
        for x, b in zip(leaves, batched, strict=True)
    ]
    parts, center, rot, half, bound = jax.tree_util.tree_unflatten(tree, full)
    k = parts.disc_center.shape[1]
    r = jnp.asarray(parts.arm_radius)
    parts = eqx.tree_at(
        lambda q: q.arm_radius,
        parts,
        jnp.broadcast_to(r.reshape(r.shape + (1,) * (2 - r.ndim)), (axis_size, k)),
    )
    idx, b_sel = jax.vmap(lambda b: _nearest(b, center.shape[1]))(bound)
    want = b_sel < within
    a = (parts, center, rot, half, bound)

    def refine(out: Array) -> Array:
        for kind in _pair_kinds(k):
            out = _pair_pass(kind, a, idx, want, out)
        return out

    out: Array = jax.lax.cond(jnp.any(want), refine, lambda o: o, bound)
    return out, True


@functools.cache
def _gate(within: float) -> Callable[[_Args], Array]:
    """:func:`_cond_refine` at threshold ``within`` (m), batched by :func:`_compacted`.

    One function per threshold (cached), so that the threshold is a constant of the traced
    program. ``custom_vmap`` has no reverse-mode rule, so a ``custom_jvp`` differentiates the
    plain conditional instead: the tangent is the exact step's where the bound is near and
    the bound's elsewhere, as a select (a ``lax.cond`` there cannot be transposed once vmapped
    inside ``grad``: JAX 0.10.2).
    """

    @jax.custom_batching.custom_vmap
    def batched_gate(args: _Args) -> Array:
        return _cond_refine(args, within)

    @batched_gate.def_vmap
    def rule(axis_size: int, in_batched: Any, args: _Args) -> tuple[Array, bool]:
        return _compacted(axis_size, in_batched, args, within)

    @jax.custom_jvp
    def gated(args: _Args) -> Array:
        out: Array = batched_gate(args)
        return out

    @gated.defjvp
    def gated_jvp(primals: tuple[_Args], tangents: tuple[_Args]) -> tuple[Array, Array]:
        out = gated(*primals)
        _, tan_exact = jax.jvp(
            lambda a: _refine(a[0], a[1], a[2], a[3], a[4], within), primals, tangents
        )
        tan = jnp.where(_near(primals[0], within), tan_exact, tangents[0][-1])
        return out, tan

    return gated


def _within(exact_within: Any) -> float:
    """``exact_within`` checked: a finite number of metres, at least 0 (a static constant)."""
    return check_number(exact_within, "exact_within", NONNEG, unit="m")


def sample_clearance(
    world: World, parts: Parts, exact_within: float = EXACT_WITHIN
) -> SampleClearance:
    """The clearance of one vehicle to ``world`` at one sample (module docstring).

    Args:
        world: the obstacles (walls, boxes, ground); not empty.
        parts: the vehicle's parts in the world frame, no batch axes.
        exact_within: the exact step runs where a bound is below this (m, a Python number,
            at least 0; default :data:`EXACT_WITHIN`). Any value >= 0 detects every contact
            the exact distances give: a negative exact distance has a negative bound, which
            is below the threshold, so the pair is refined. Above it the minimum is a bound.

    Returns:
        The minimum (m), and the indices of the closest part and obstacle.
    """
    within = _within(exact_within)
    pc = pieces(world)
    cols = []
    if pc.labels:
        bound = clearance_bounds(parts, pc.center, pc.rot, pc.half)
        d = _gate(within)((parts, pc.center, pc.rot, pc.half, bound))
        cols.append(d)
    if world.ground_z is not None:
        g = world.ground_z
        ground = jnp.concatenate(
            [
                disc_ground_distance(parts.disc_center, parts.disc_normal, parts.disc_radius, g),
                capsule_ground_distance(parts.arm_start, parts.arm_end, _arm_radius(parts), g),
                box_ground_distance(parts.body_center, parts.body_rot, parts.body_half, g)[None],
            ]
        )
        cols.append(ground[:, None])
    d = jnp.concatenate(cols, -1)
    present = jnp.concatenate(
        [
            parts.disc_radius > 0,
            jnp.ones(parts.disc_radius.shape, bool),
            jnp.any(parts.body_half > 0, -1)[None],
        ]
    )
    d = jnp.where(present[:, None], d, jnp.inf)
    flat = d.reshape(-1)
    i = jnp.argmin(flat)
    n_obs = d.shape[-1]
    return SampleClearance(
        jnp.min(flat), (i // n_obs).astype(jnp.int32), (i % n_obs).astype(jnp.int32)
    )


def state_clearance(
    world: World,
    airframe: Airframe,
    pos_w: Array,
    quat_wb: Array,
    arm_angle: Array,
    cog: Array | None = None,
    exact_within: float = EXACT_WITHIN,
) -> SampleClearance:
    """The clearance of the plant state's vehicle (CoG ``pos_w``) to ``world``.

    The plant's position is the CoG's; the footprint is given about the body frame's origin,
    which lies at ``pos_w - R cog_b`` with ``cog_b`` the CoG at the arm angles.

    Args:
        world: the obstacles (not empty).
        airframe: the vehicle.
        pos_w: CoG position (m), NED world frame, (3,).
        quat_wb: attitude, scalar first, body FRD to world NED, (4,).
        arm_angle: arm angles (rad), (4,).
        cog: the CoG at ``arm_angle`` (m, FRD body frame, (3,)) if already known; None:
            computed (:func:`morphquad.airframe.mass_properties`).
        exact_within: the threshold of the exact step (m, :func:`sample_clearance`).
    """
    fp = footprint(airframe, arm_angle)
    if cog is None:
        cog = mass_properties(airframe, arm_angle).cog
    origin = pos_w - quat_to_rotmat(quat_wb) @ cog
    return sample_clearance(world, vehicle_parts(fp, origin, quat_wb), exact_within)
