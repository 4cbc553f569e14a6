"""Scalarisation: evaluate a JAX function with its small arrays split into scalars.

Why: the simulator is written with small per-run arrays (3-vectors, quaternions, 3x3 inertia
and 4x4 effectiveness matrices). Under ``jax.vmap`` they become arrays with a tiny minor axis
(``[N, 3]``, ``[N, 4, 4]``), and XLA's CPU back end compiles them into hundreds of kernels that
stack, transpose and reduce over that axis, and recompute shared sines and cosines inside each
of them. Profiled on the closed loop, those kernels took most of the run time.

:func:`scalarize` traces the function to a jaxpr and evaluates it again with every array of
at most ``max_size`` elements held as a NumPy object array of scalar JAX values: slicing,
reshaping, broadcasting, stacking and transposing become bookkeeping (no operation at all),
elementwise operations act on one scalar at a time, and reductions and matrix products are
written out as sums of products. Under ``vmap`` every remaining operation then acts on
contiguous ``[N]`` arrays, which XLA fuses into vectorised loops.

The result is the same function: the same operations on the same values, except that sums
(``reduce_sum``, ``dot_general``) are taken in a pairwise order, so results agree to rounding.
Its derivatives are those of the function too: ``custom_jvp``/``custom_vjp`` calls keep their
rules (their primal body is scalarised, their derivative is the original rule's). Operations
it does not know (``while``, ``cond``, long scans, gathers, ...), arrays larger than
``max_size`` and PRNG keys are evaluated as they are, on whole arrays; strict mode
(:func:`strict`, ``MORPHQUAD_SCALARIZE_STRICT=1``) makes the first two an error on small
arrays, so that model code cannot lose the speed-up unnoticed.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any, cast

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.custom_derivatives import SymbolicZero as _SymbolicZero
from jax.extend import core as jcore

__all__ = [
    "COMPILER_OPTIONS",
    "FAST_COMPILE_OPTIONS",
    "STRICT_ENV",
    "ScalarizeFallbackError",
    "jit_with_barriers",
    "scalarize",
    "scan_scalarized",
    "strict",
]

_ELEMENTWISE = frozenset(
    [
        "abs",
        "acos",
        "acosh",
        "add",
        "add_any",
        "and",
        "asin",
        "asinh",
        "atan",
        "atan2",
        "atanh",
        "cbrt",
        "ceil",
        "clamp",
        "conj",
        "copy",
        "cos",
        "cosh",
        "digamma",
        "div",
        "eq",
        "eq_to",
        "erf",
        "erf_inv",
        "erfc",
        "exp",
        "exp2",
        "expm1",
        "floor",
        "ge",
        "gt",
        "imag",
        "integer_pow",
        "is_finite",
        "le",
        "le_to",
        "lgamma",
        "log",
        "log1p",
        "logistic",
        "lt",
        "lt_to",
        "max",
        "min",
        "mul",
        "ne",
        "neg",
        "nextafter",
        "not",
        "or",
        "pow",
        "real",
        "reduce_precision",
        "rem",
        "round",
        "rsqrt",
        "select_n",
        "shift_left",
        "shift_right_arithmetic",
        "shift_right_logical",
        "sign",
        "sin",
        "sinh",
        "sqrt",
        "square",
        "stop_gradient",
        "sub",
        "tan",
        "tanh",
        "xor",
        "convert_element_type",
        "population_count",
    ]
)
_REDUCERS: dict[str, Callable[[Any, Any], Any]] = {
    # the lax functions, not ``prim.bind``: they fill in the primitives' default parameters
    # (``mul`` has ``out_dtype``, whose absence breaks its transpose rule under ``jax.grad``)
    "reduce_sum": lax.add,
    "reduce_max": lax.max,
    "reduce_min": lax.min,
    "reduce_prod": lax.mul,
    "reduce_and": lax.bitwise_and,
    "reduce_or": lax.bitwise_or,
}
_IDENTITY = frozenset({"optimization_barrier", "sharding_constraint"})
_INLINE = {"jit": "jaxpr", "closed_call": "call_jaxpr", "call": "call_jaxpr", "remat2": "jaxpr"}
"""Call-like primitives evaluated by evaluating their body (name -> parameter holding it).
``remat2`` (:func:`jax.checkpoint`) is inlined too: that changes what a gradient of the result
stores, not what it computes. ``custom_jvp_call`` and ``custom_vjp_call`` are not here: their
derivative rules must survive (:meth:`_Evaluator.custom_derivative`)."""
_CUSTOM_DERIVATIVES = frozenset({"custom_jvp_call", "custom_vjp_call"})
_UNROLL_MAX = 8
"""Scans on small arrays of at most this many steps are unrolled (``jnp.searchsorted`` over
waypoint times runs ``ceil(log2(n + 1))`` steps); longer ones fall back."""

_FALLBACK_OK: dict[str, str] = {
    "custom_vmap_call": (
        "the wall clearance's gate (morphquad.sim.collision): under vmap it decides for the "
        "batch which runs take the exact step, which needs its operands as whole arrays; the "
        "bounds before it are scalarised"
    ),
    "reshard": (
        "a sharding change inside jax.shard_map (the PPO example's data-parallel update): on "
        "the small arrays of one device's block it moves no data, and evaluated as it is it "
        "keeps its meaning"
    ),
}
"""Primitives that strict mode (:func:`strict`) lets fall back to whole-array evaluation on
small operands (name -> why that is acceptable). Every other primitive the shipped models use
on small arrays has a rule (checked by tests/test_scalarize.py in strict mode). Operations on
large arrays (over ``max_size``) or on extended dtypes (PRNG keys) run whole by design and are
never reported. Any other primitive on small operands without a rule, or whose rule declines
(a scan longer than ``_UNROLL_MAX``, a ``while`` loop, a width-changing bitcast), is an error
in strict mode: it would silently lose the speed-up. Add an entry only with its reason."""


class _FallbackError(Exception):
    """A rule declines these operands: evaluate the operation on whole arrays."""


class ScalarizeFallbackError(RuntimeError):
    """Strict mode: an operation on small arrays would be evaluated on whole arrays."""


_STRICT: contextvars.ContextVar[bool | None] = contextvars.ContextVar(
    "morphquad_scalarize_strict", default=None
)
STRICT_ENV = "MORPHQUAD_SCALARIZE_STRICT"
"""Environment variable that turns strict mode on (``1``, ``true``, ``yes``, ``on``) where neither
:func:`strict` nor ``scalarize(..., strict=...)`` decides; the test suite sets it."""


@contextlib.contextmanager
def strict(enabled: bool = True) -> Iterator[None]:
    """Within the block, :func:`scalarize` raises on an operation without a scalar rule.

    It raises :class:`ScalarizeFallbackError` when an operation on small arrays has no scalar
    rule and is not in ``_FALLBACK_OK``.

    Strict mode is checked while tracing; a function already compiled is not traced again.
    """
    token = _STRICT.set(bool(enabled))
    try:
        yield
    finally:
        _STRICT.reset(token)


def _strict_now(explicit: bool | None) -> bool:
    if explicit is not None:
        return explicit
    ctx = _STRICT.get()
    if ctx is not None:
        return ctx
    return os.environ.get(STRICT_ENV, "").strip().lower() in ("1", "true", "yes", "on")


def _where(eqn: Any) -> str:
    try:
        from jax._src import source_info_util as siu

        frame = siu.user_frame(eqn.source_info.traceback)
        return f" at {frame.file_name}:{frame.start_line}" if frame is not None else ""
    except (ImportError, AttributeError, TypeError):  # pragma: no cover - JAX internals moved
        return ""


def _source_context(eqn: Any) -> Any:
    """Re-emit an equation under its original name scope.

    ``jax.named_scope`` names then survive in profiles of scalarised code. Uses JAX internals;
    without them, no names.
    """
    try:
        from jax._src import source_info_util as siu

        info = eqn.source_info
        return siu.user_context(
            info.traceback, name_stack=siu.current_name_stack() + info.name_stack
        )
    except (ImportError, AttributeError, TypeError):  # pragma: no cover - JAX internals moved
        return contextlib.nullcontext()


def _is_sc(v: Any) -> bool:
    return isinstance(v, np.ndarray) and v.dtype == object


def _is_const(x: Any) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _plain_dtype(aval: Any) -> bool:
    return not jnp.issubdtype(aval.dtype, jax.dtypes.extended)


class _Evaluator:
    def __init__(self, max_size: int, strict: bool = False) -> None:
        self.max_size = max_size
        self.strict = strict

    # -- representation changes ----------------------------------------------------------
    def to_sc(self, v: Any) -> np.ndarray:
        """Object array of scalars from an array (or an object array, unchanged)."""
        if _is_sc(v):
            return cast("np.ndarray", v)
        shape = np.shape(v)
        out = np.empty(shape, dtype=object)
        if not shape:
            out[()] = v
            return out
        if _is_const(v):
            arr = np.asarray(v)
            for idx in np.ndindex(shape):
                out[idx] = arr[idx]
            return out
        flat = lax.reshape(v, (int(np.prod(shape, dtype=int)),))
        for i, idx in enumerate(np.ndindex(shape)):
            out[idx] = lax.index_in_dim(flat, i, keepdims=False)
        return out

    @staticmethod
    def to_arr(v: Any, aval: Any) -> Any:
        """Array from an object array of scalars (or an array, unchanged)."""
        if not _is_sc(v):
            return v
        items = [v[idx] for idx in np.ndindex(v.shape)]
        if all(_is_const(x) for x in items):
            return np.asarray([np.asarray(x) for x in items], dtype=aval.dtype).reshape(v.shape)
        items = [lax.convert_element_type(x, aval.dtype) for x in items]
        if not v.shape:
            return items[0]
        return lax.reshape(jnp.stack(items), v.shape)

    def small(self, aval: Any) -> bool:
        return (
            hasattr(aval, "shape")
            and int(np.prod(aval.shape, dtype=int)) <= self.max_size
            and _plain_dtype(aval)
        )

    # -- evaluation ----------------------------------------------------------------------
    def eval_jaxpr(self, jaxpr: Any, consts: Sequence[Any], args: Sequence[Any]) -> list[Any]:
        env: dict[Any, Any] = {}

        def read(a: Any) -> Any:
            if isinstance(a, jcore.Literal):
                return np.asarray(a.val, dtype=a.aval.dtype)  # type: ignore[attr-defined]
            return env[a]

        for var, val in zip(jaxpr.constvars, consts, strict=True):
            env[var] = val
        for var, val in zip(jaxpr.invars, args, strict=True):
            env[var] = val
        for eqn in jaxpr.eqns:
            invals = [read(a) for a in eqn.invars]
            with _source_context(eqn):
                outs = self.eval_eqn(eqn, invals)
            for var, val in zip(eqn.outvars, outs, strict=True):
                if not isinstance(var, jcore.DropVar):
                    env[var] = val
        return [read(a) for a in jaxpr.outvars]

    def eval_eqn(self, eqn: Any, invals: list[Any]) -> list[Any]:
        name = eqn.primitive.name
        params = eqn.params
        if name in _INLINE and _INLINE[name] in params:
            sub = params[_INLINE[name]]
            if isinstance(sub, jcore.ClosedJaxpr):
                return self.eval_jaxpr(sub.jaxpr, sub.consts, invals)
            return self.eval_jaxpr(sub, [], invals)
        if name in _IDENTITY:
            return list(invals)
        if name in _CUSTOM_DERIVATIVES:
            return self.custom_derivative(eqn, invals)
        avals_in = [a.aval for a in eqn.invars]
        avals_out = [v.aval for v in eqn.outvars]
        all_small = all(self.small(a) for a in avals_in + avals_out)
        if name == "scan" and all_small and 0 < params["length"] <= _UNROLL_MAX:
            return self.unroll_scan(eqn, invals)
        if all_small:
            rule = _RULES.get(name)
            if rule is None and name in _ELEMENTWISE:
                rule = _elementwise
            if rule is not None:
                sc_in = [self.to_sc(v) for v in invals]
                try:
                    out = rule(eqn.primitive, sc_in, params, avals_out)
                except _FallbackError:
                    pass
                else:
                    return out if eqn.primitive.multiple_results else [out]
            if self.strict and name not in _FALLBACK_OK:
                shapes = ", ".join(str(a.str_short()) for a in avals_in)
                raise ScalarizeFallbackError(
                    f"scalarize (strict): primitive {name!r} on small operands ({shapes}){_where(eqn)} "
                    "has no scalar rule and would run on whole arrays, losing the speed-up. "
                    "Add a rule to _RULES or _ELEMENTWISE in morphquad/scalarize.py, or add the "
                    f"name to _FALLBACK_OK with the reason; or turn strict mode off ({STRICT_ENV}=0)"
                )
        # anything else: evaluate on whole arrays
        arrs = [self.to_arr(v, a) for v, a in zip(invals, avals_in, strict=True)]
        out = eqn.primitive.bind(*arrs, **eqn.primitive.get_bind_params(params))
        return list(out) if eqn.primitive.multiple_results else [out]

    def unroll_scan(self, eqn: Any, invals: list[Any]) -> list[Any]:
        """A short scan on small arrays (``jnp.searchsorted`` is one), unrolled.

        The same operations in the same order, each step's body scalarised.
        """
        p = eqn.params
        body, nc, nk, n = p["jaxpr"], p["num_consts"], p["num_carry"], p["length"]
        sc = [self.to_sc(v) for v in invals]
        consts, carry, xs = sc[:nc], sc[nc : nc + nk], sc[nc + nk :]
        steps: list[list[np.ndarray]] = [[] for _ in range(n)]
        for i in reversed(range(n)) if p["reverse"] else range(n):
            outs = self.eval_jaxpr(
                body.jaxpr, body.consts, [*consts, *carry, *(x[i, ...] for x in xs)]
            )
            outs = [self.to_sc(o) for o in outs]
            carry, steps[i] = outs[:nk], outs[nk:]
        ys = [np.stack([steps[i][j] for i in range(n)]) for j in range(len(steps[0]))]
        return [*carry, *ys]

    # -- custom derivatives ----------------------------------------------------------------
    def custom_derivative(self, eqn: Any, invals: list[Any]) -> list[Any]:
        """A ``custom_jvp_call`` / ``custom_vjp_call``: scalarised primal, original rules.

        The call is bound again as a :func:`jax.custom_jvp` / :func:`jax.custom_vjp` function
        of the scalars of its small operands (large operands stay arrays; constants are closed
        over, so rules that need constant operands still see them). Its primal is the
        scalarised body; its derivative is JAX's derivative of the original equation bound
        whole (``jax.jvp`` / ``jax.vjp`` of it), so the user's rule applies exactly as without
        scalarisation. Inlining the body instead would differentiate the primal: ``relu`` at 0
        would get 0.5 instead of 0, and a clipping ``custom_vjp`` would be ignored.
        """
        prim, params = eqn.primitive, eqn.params
        call = params["call_jaxpr"]
        ins = _Operands([v.aval for v in eqn.invars], self)
        outs = _Operands(list(call.out_avals), self)

        def whole(*arrs: Any) -> list[Any]:
            return list(prim.bind(*arrs, **prim.get_bind_params(params)))

        flat_in = ins.flatten(invals)
        traced = [not _is_const(x) for x in flat_in]

        def merge(args: Sequence[Any], fill: Callable[[Any], Any] = lambda x: x) -> list[Any]:
            it = iter(args)
            return [next(it) if t else fill(x) for x, t in zip(flat_in, traced, strict=True)]

        def primal(*args: Any) -> tuple[Any, ...]:
            res = self.eval_jaxpr(call.jaxpr, call.consts, ins.unflatten(merge(args)))
            return tuple(outs.typed(outs.flatten(res)))

        args = [x for x, t in zip(flat_in, traced, strict=True) if t]
        if not args:  # all operands constant: nothing to differentiate
            return outs.unflatten(list(primal()))
        if prim.name == "custom_jvp_call":
            f = jax.custom_jvp(primal)

            def jvp_rule(primals: Any, tangents: Any) -> Any:
                xs = ins.arrays(merge(primals))
                zero = lambda x: np.zeros((), np.result_type(x))  # noqa: E731  (a constant)
                ts = ins.tangents(merge(tangents, zero))
                out_p, out_t = jax.jvp(whole, xs, ts)
                return tuple(outs.typed(outs.flatten(out_p))), tuple(outs.flat_tangents(out_t))

            f.defjvp(jvp_rule)
            flat_out = f(*args)
        else:
            g = jax.custom_vjp(primal)

            def fwd(*args: Any) -> Any:
                xs = ins.arrays(merge([a.value for a in args]))
                per_scalar = ins.unflatten(merge([a.perturbed for a in args], lambda _: False))
                # an operand is differentiated where any of its scalars is perturbed
                idx = [
                    i
                    for i, (p, a) in enumerate(zip(per_scalar, ins.avals, strict=True))
                    if _differentiable(a) and any(np.ravel(np.asarray(p, dtype=object)))
                ]

                def part(*d_args: Any) -> list[Any]:
                    full = list(xs)
                    for i, v in zip(idx, d_args, strict=True):
                        full[i] = v
                    return whole(*full)

                if not idx:  # nothing to differentiate
                    return tuple(outs.typed(outs.flatten(whole(*xs)))), jax.tree_util.Partial(
                        functools.partial(_expand, idx, len(xs)), None
                    )
                out, vjp_fn = jax.vjp(part, *[xs[i] for i in idx])
                pullback = jax.tree_util.Partial(functools.partial(_expand, idx, len(xs)), vjp_fn)
                return tuple(outs.typed(outs.flatten(out))), pullback

            def bwd(pullback: Any, cts: Any) -> Any:
                cts_in = pullback(outs.cotangents(cts))
                flat = ins.flat_cotangents(cts_in)
                return tuple(c for c, t in zip(flat, traced, strict=True) if t)

            g.defvjp(fwd, bwd, symbolic_zeros=True)
            flat_out = g(*args)
        return outs.unflatten(list(flat_out))


def _differentiable(aval: Any) -> bool:
    return bool(jnp.issubdtype(aval.dtype, jnp.inexact))


def _expand(idx: list[int], n: int, vjp_fn: Any, cts: Any) -> list[Any]:
    """Cotangents of all ``n`` operands from those of the differentiated ones (``idx``)."""
    if vjp_fn is None:
        return [None] * n
    got = dict(zip(idx, vjp_fn(cts), strict=True))
    return [got.get(i) for i in range(n)]


class _Operands:
    """The operands (or results) of a custom-derivative call as a flat list.

    Each small one as its scalars (C order), each large one as one array.
    """

    def __init__(self, avals: list[Any], ev: _Evaluator) -> None:
        self.avals = avals
        self.ev = ev
        self.small = [ev.small(a) for a in avals]
        self.sizes = [
            int(np.prod(a.shape, dtype=int)) if s else 1
            for a, s in zip(avals, self.small, strict=True)
        ]

    def flatten(self, vals: Sequence[Any]) -> list[Any]:
        flat: list[Any] = []
        for v, a, sm in zip(vals, self.avals, self.small, strict=True):
            if sm:
                sc = self.ev.to_sc(v)
                flat.extend(sc[idx] for idx in np.ndindex(a.shape))
            else:
                flat.append(self.ev.to_arr(v, a))
        return flat

    def unflatten(self, flat: Sequence[Any]) -> list[Any]:
        out: list[Any] = []
        pos = 0
        for a, sm, n in zip(self.avals, self.small, self.sizes, strict=True):
            if sm:
                arr = np.empty(a.shape, dtype=object)
                for k, idx in enumerate(np.ndindex(a.shape)):
                    arr[idx] = flat[pos + k]
                out.append(arr)
            else:
                out.append(flat[pos])
            pos += n
        return out

    def typed(self, flat: Sequence[Any]) -> list[Any]:
        dtypes = [a.dtype for a, n in zip(self.avals, self.sizes, strict=True) for _ in range(n)]
        return [lax.convert_element_type(x, d) for x, d in zip(flat, dtypes, strict=True)]

    def arrays(self, flat: Sequence[Any]) -> list[Any]:
        return [self.ev.to_arr(v, a) for v, a in zip(self.unflatten(flat), self.avals, strict=True)]

    def tangents(self, flat: Sequence[Any]) -> list[Any]:
        """Tangent arrays from per-scalar tangents (float0 zeros for integer operands)."""
        return [
            self.ev.to_arr(v, a) if _differentiable(a) else np.zeros(a.shape, jax.dtypes.float0)
            for v, a in zip(self.unflatten(flat), self.avals, strict=True)
        ]

    def cotangents(self, flat: Sequence[Any]) -> list[Any]:
        """Cotangent arrays from per-scalar ones (symbolic zeros made zeros)."""
        zero = lambda c: np.zeros(c.aval.shape, c.aval.dtype)  # noqa: E731
        return self.tangents([zero(c) if isinstance(c, _SymbolicZero) else c for c in flat])

    def flat_tangents(self, arrs: Sequence[Any]) -> list[Any]:
        """Per-scalar tangents (float0 zeros for integer results) from tangent arrays."""
        flat: list[Any] = []
        for t, a, sm, n in zip(arrs, self.avals, self.small, self.sizes, strict=True):
            if not _differentiable(a):
                shape = () if sm else a.shape
                flat.extend(np.zeros(shape, jax.dtypes.float0) for _ in range(n))
            elif sm:
                sc = self.ev.to_sc(t)
                flat.extend(lax.convert_element_type(sc[i], a.dtype) for i in np.ndindex(a.shape))
            else:
                flat.append(t)
        return flat

    def flat_cotangents(self, arrs: Sequence[Any]) -> list[Any]:
        """Per-scalar cotangents (None: zero) from cotangent arrays (None: zero)."""
        flat: list[Any] = []
        for c, a, sm, n in zip(arrs, self.avals, self.small, self.sizes, strict=True):
            if c is None or not _differentiable(a):
                flat.extend([None] * n)
            elif sm:
                sc = self.ev.to_sc(c)
                flat.extend(lax.convert_element_type(sc[i], a.dtype) for i in np.ndindex(a.shape))
            else:
                flat.append(c)
        return flat


# -- rules on object arrays (inputs already object arrays) ----------------------------------


def _bind(prim: Any, *xs: Any, **params: Any) -> Any:
    return prim.bind(*xs, **params)


def _elementwise(prim: Any, xs: list[np.ndarray], params: dict[str, Any], avals: list[Any]) -> Any:
    shape = avals[0].shape
    xs = [np.broadcast_to(x, shape) for x in xs]  # clamp takes scalar bounds
    out = np.empty(shape, dtype=object)
    for idx in np.ndindex(shape):
        out[idx] = _bind(prim, *(x[idx] for x in xs), **params)
    return out


def _pairwise(op: Callable[[Any, Any], Any], items: list[Any]) -> Any:
    while len(items) > 1:
        nxt = [op(items[i], items[i + 1]) for i in range(0, len(items) - 1, 2)]
        if len(items) % 2:
            nxt.append(items[-1])
        items = nxt
    return items[0]


def _reduce(prim: Any, xs: list[np.ndarray], params: dict[str, Any], avals: list[Any]) -> Any:
    (x,) = xs
    axes = tuple(params["axes"])
    keep = [d for d in range(x.ndim) if d not in axes]
    moved = np.transpose(x, keep + list(axes))
    out_shape = tuple(x.shape[d] for d in keep)
    moved = moved.reshape(out_shape + (-1,))
    out = np.empty(out_shape, dtype=object)
    op = _REDUCERS[prim.name]
    for idx in np.ndindex(out_shape):
        out[idx] = _pairwise(op, list(moved[idx]))
    return out


def _argminmax(prim: Any, xs: list[np.ndarray], params: dict[str, Any], avals: list[Any]) -> Any:
    """``argmin``/``argmax`` as a pairwise tree of compare-and-select on (value, index) pairs.

    The lower index wins ties and the first NaN wins over numbers, as in :func:`jax.numpy.argmin`.
    """
    (x,) = xs
    (axis,) = params["axes"]
    dtype = params["index_dtype"]
    better = lax.lt if prim.name == "argmin" else lax.gt
    moved = np.moveaxis(x, axis, -1)
    out = np.empty(moved.shape[:-1], dtype=object)

    def pick(a: tuple[Any, Any], b: tuple[Any, Any]) -> tuple[Any, Any]:
        # a holds the lower indices: b wins if strictly better, or NaN where a is not
        va, vb = jnp.asarray(a[0]), jnp.asarray(b[0])
        take_b = better(vb, va) | ((vb != vb) & (va == va))
        return lax.select(take_b, vb, va), lax.select(take_b, b[1], a[1])

    for idx in np.ndindex(out.shape):
        items = [(v, jnp.asarray(i, dtype)) for i, v in enumerate(moved[idx])]
        out[idx] = _pairwise(pick, items)[1]
    return out


def _dot_general(prim: Any, xs: list[np.ndarray], params: dict[str, Any], avals: list[Any]) -> Any:
    lhs, rhs = xs
    (lc, rc), (lb, rb) = params["dimension_numbers"]
    lfree = [d for d in range(lhs.ndim) if d not in lc and d not in lb]
    rfree = [d for d in range(rhs.ndim) if d not in rc and d not in rb]
    bshape = tuple(lhs.shape[d] for d in lb)
    lshape = tuple(lhs.shape[d] for d in lfree)
    rshape = tuple(rhs.shape[d] for d in rfree)
    lm = np.transpose(lhs, list(lb) + lfree + list(lc)).reshape(bshape + lshape + (-1,))
    rm = np.transpose(rhs, list(rb) + rfree + list(rc)).reshape(bshape + rshape + (-1,))
    dtype = avals[0].dtype
    out = np.empty(bshape + lshape + rshape, dtype=object)
    for b in np.ndindex(bshape):
        for i in np.ndindex(lshape):
            for j in np.ndindex(rshape):
                terms = [
                    lax.mul(lax.convert_element_type(u, dtype), lax.convert_element_type(v, dtype))
                    for u, v in zip(lm[b + i], rm[b + j], strict=True)
                ]
                out[b + i + j] = _pairwise(lax.add, terms) if terms else np.zeros((), dtype=dtype)
    return out


def _broadcast_in_dim(
    prim: Any, xs: list[np.ndarray], params: dict[str, Any], avals: list[Any]
) -> Any:
    (x,) = xs[:1]
    shape = tuple(params["shape"])
    expanded = [1] * len(shape)
    for i, d in enumerate(params["broadcast_dimensions"]):
        expanded[d] = x.shape[i]
    return np.broadcast_to(x.reshape(expanded), shape).copy()


def _reshape(prim: Any, xs: list[np.ndarray], params: dict[str, Any], avals: list[Any]) -> Any:
    x = xs[0]
    if params.get("dimensions") is not None:  # a transposing reshape: transpose first
        x = np.transpose(x, params["dimensions"])
    return x.reshape(tuple(params["new_sizes"])).copy()


def _squeeze(prim: Any, xs: list[np.ndarray], params: dict[str, Any], avals: list[Any]) -> Any:
    return xs[0].reshape(avals[0].shape)


def _transpose(prim: Any, xs: list[np.ndarray], params: dict[str, Any], avals: list[Any]) -> Any:
    return np.transpose(xs[0], params["permutation"]).copy()


def _slice(prim: Any, xs: list[np.ndarray], params: dict[str, Any], avals: list[Any]) -> Any:
    strides = params["strides"] or (1,) * xs[0].ndim
    idx = tuple(
        slice(s, e, k)
        for s, e, k in zip(params["start_indices"], params["limit_indices"], strides, strict=True)
    )
    return xs[0][idx].copy()


def _concatenate(prim: Any, xs: list[np.ndarray], params: dict[str, Any], avals: list[Any]) -> Any:
    return np.concatenate(xs, axis=params["dimension"])


def _stack(prim: Any, xs: list[np.ndarray], params: dict[str, Any], avals: list[Any]) -> Any:
    return np.stack(xs, axis=params["axis"])


def _dynamic_slice(
    prim: Any, xs: list[np.ndarray], params: dict[str, Any], avals: list[Any]
) -> Any:
    x, idx = xs[0], xs[1:]
    for d, (i, k) in enumerate(zip(idx, params["slice_sizes"], strict=True)):
        n, start = x.shape[d], cast(Any, i[()])
        if _is_const(start):  # e.g. x[jnp.array(1)]: a plain slice, clamped like XLA's
            a = min(max(int(np.asarray(start)), 0), n - k)
            x = np.take(x, range(a, a + k), axis=d)
            continue
        # a traced start (x[k]): one select per candidate start and element, exact (and so
        # its derivative) like XLA's dynamic slice, whose clamping it repeats
        dt = start.dtype
        start = lax.clamp(
            lax.convert_element_type(0, dt), start, lax.convert_element_type(n - k, dt)
        )
        out = np.take(x, range(0, k), axis=d)
        for a in range(1, n - k + 1):
            hit = lax.eq(start, lax.convert_element_type(a, dt))
            cand = np.take(x, range(a, a + k), axis=d)
            new = np.empty(out.shape, dtype=object)
            for e in np.ndindex(out.shape):
                new[e] = lax.select_n(hit, *_same_dtype(out[e], cand[e]))
            out = new
        x = out
    return np.asarray(x, dtype=object).copy()


def _same_dtype(a: Any, b: Any) -> tuple[Any, Any]:
    dt = jnp.result_type(a, b)
    return lax.convert_element_type(a, dt), lax.convert_element_type(b, dt)


def _bitcast_convert_type(
    prim: Any, xs: list[np.ndarray], params: dict[str, Any], avals: list[Any]
) -> Any:
    (x,) = xs
    if x.shape != avals[0].shape:  # a change of width adds or removes an axis
        raise _FallbackError
    return _elementwise(prim, xs, params, avals)


def _rev(prim: Any, xs: list[np.ndarray], params: dict[str, Any], avals: list[Any]) -> Any:
    return np.flip(xs[0], axis=tuple(params["dimensions"])).copy()


def _split(prim: Any, xs: list[np.ndarray], params: dict[str, Any], avals: list[Any]) -> Any:
    cuts = np.cumsum(params["sizes"])[:-1]
    return [p.copy() for p in np.split(xs[0], cuts, axis=params["axis"])]


def _iota(prim: Any, xs: list[np.ndarray], params: dict[str, Any], avals: list[Any]) -> Any:
    shape, dim = tuple(params["shape"]), params["dimension"]
    vals = np.broadcast_to(
        np.arange(shape[dim], dtype=params["dtype"]).reshape(
            [shape[dim] if d == dim else 1 for d in range(len(shape))]
        ),
        shape,
    )
    out = np.empty(shape, dtype=object)
    for idx in np.ndindex(shape):
        out[idx] = np.asarray(vals[idx])
    return out


_RULES: dict[str, Callable[..., Any]] = {
    "dot_general": _dot_general,
    "broadcast_in_dim": _broadcast_in_dim,
    "reshape": _reshape,
    "squeeze": _squeeze,
    "transpose": _transpose,
    "slice": _slice,
    "concatenate": _concatenate,
    "stack": _stack,
    "dynamic_slice": _dynamic_slice,
    "bitcast_convert_type": _bitcast_convert_type,
    "rev": _rev,
    "split": _split,
    "iota": _iota,
    "argmin": _argminmax,
    "argmax": _argminmax,
    **{k: _reduce for k in _REDUCERS},
}


_EXPENSIVE = {
    **{
        k: 20
        for k in [
            "sin",
            "cos",
            "tan",
            "asin",
            "acos",
            "atan",
            "atan2",
            "sinh",
            "cosh",
            "tanh",
            "asinh",
            "acosh",
            "atanh",
        ]
    },
    **{
        k: 20
        for k in [
            "exp",
            "exp2",
            "expm1",
            "log",
            "log1p",
            "logistic",
            "pow",
            "erf",
            "erfc",
            "erf_inv",
            "lgamma",
        ]
    },
    **{k: 5 for k in ["div", "rem", "sqrt", "rsqrt", "cbrt"]},
}


def _eval_materialized(
    jaxpr: Any, consts: Sequence[Any], args: Sequence[Any], cost_min: int
) -> list[Any]:
    """Evaluate a (scalar) jaxpr, keeping costly values used twice or more in memory.

    A value that costs at least ``cost_min`` operations to compute goes through an XLA
    optimisation barrier: otherwise XLA fuses its whole expression into each consumer and
    recomputes it there.
    """
    uses: dict[Any, int] = {}
    for eqn in jaxpr.eqns:
        for v in eqn.invars:
            if not isinstance(v, jcore.Literal):
                uses[v] = uses.get(v, 0) + 1
    env: dict[Any, Any] = dict(zip(jaxpr.constvars, consts, strict=True))
    env.update(zip(jaxpr.invars, args, strict=True))
    cost: dict[Any, int] = {}
    # values XLA could constant-fold get no barrier (it cannot compile a folded barrier)
    live = {v for v, c in zip(jaxpr.constvars, consts, strict=True) if not _is_const(c)}
    live.update(v for v, a in zip(jaxpr.invars, args, strict=True) if not _is_const(a))

    def read(a: Any) -> Any:
        return a.val if isinstance(a, jcore.Literal) else env[a]

    for eqn in jaxpr.eqns:
        with _source_context(eqn):
            outs = eqn.primitive.bind(
                *(read(a) for a in eqn.invars), **eqn.primitive.get_bind_params(eqn.params)
            )
        outs = list(outs) if eqn.primitive.multiple_results else [outs]
        c = _EXPENSIVE.get(eqn.primitive.name, 1) + sum(
            cost.get(a, 0) for a in eqn.invars if not isinstance(a, jcore.Literal)
        )
        is_live = any(a in live for a in eqn.invars if not isinstance(a, jcore.Literal))
        for var, val in zip(eqn.outvars, outs, strict=True):
            if isinstance(var, jcore.DropVar):
                continue
            if is_live:
                live.add(var)
            if is_live and uses.get(var, 0) >= 2 and c >= cost_min and var.aval.shape == ():
                val = lax.optimization_barrier(val)
                cost[var] = 0
            else:
                cost[var] = min(c, 1 << 20)
            env[var] = val
    return [read(a) for a in jaxpr.outvars]


COMPILER_OPTIONS = {"xla_disable_hlo_passes": "cse_barrier_expander"}
"""``jax.jit(..., compiler_options=...)`` that keeps the barriers :func:`scalarize` inserts
(XLA's CPU pipeline otherwise removes optimisation barriers before fusion). Use it through
:func:`jit_with_barriers`, which falls back to the default pipeline if XLA cannot compile it."""


FAST_COMPILE_OPTIONS = {
    **COMPILER_OPTIONS,
    "xla_cpu_use_fusion_emitters": False,
    "xla_backend_optimization_level": 1,
}
"""For single runs: XLA's older fusion code generator at LLVM -O1. Measured on the closed loop:
compile 2.6 s instead of 3.9 s, the same steps/s; batches ran 7 % slower with it, so they keep
:data:`COMPILER_OPTIONS`."""


def jit_with_barriers(fun: Callable[..., Any], fast_compile: bool = False) -> Callable[..., Any]:
    """``equinox.filter_jit(fun)`` compiled with :data:`COMPILER_OPTIONS` where XLA can.

    Keeping optimisation barriers is outside XLA's usual CPU pipeline, and some programs (a
    barrier XLA decides to fuse, seen on scalar loops) fail to compile with "Unhandled opcode
    ... opt-barrier". Those are compiled again with the default pipeline, which removes the
    barriers: the same results, without the speed-up; a warning says so. ``fast_compile``
    uses :data:`FAST_COMPILE_OPTIONS`.
    """
    import warnings

    import equinox as eqx

    options = FAST_COMPILE_OPTIONS if fast_compile else COMPILER_OPTIONS
    fast = eqx.filter_jit(fun, compiler_options=options)  # type: ignore[call-overload]
    safe = eqx.filter_jit(fun)

    failed: set[Any] = set()  # call signatures that failed once go straight to ``safe``

    def signature(args: Any, kwargs: Any) -> Any:
        leaves, treedef = jax.tree_util.tree_flatten((args, kwargs))
        parts = tuple(
            (jnp.shape(x), str(jnp.result_type(x))) if eqx.is_array(x) else x for x in leaves
        )
        try:
            hash(parts)
        except TypeError:
            return treedef
        return treedef, parts

    @functools.wraps(fun)
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        key = signature(args, kwargs)
        if key in failed:
            return safe(*args, **kwargs)
        try:
            return fast(*args, **kwargs)
        except (jax.errors.JaxRuntimeError, ValueError) as exc:
            if not any(k in str(exc) for k in ("opt-barrier", *options)):
                raise
            failed.add(key)
            warnings.warn(
                f"{getattr(fun, '__name__', 'function')}: XLA could not keep the optimisation "
                "barriers; compiled without them (same results, slower)",
                RuntimeWarning,
                stacklevel=2,
            )
            return safe(*args, **kwargs)

    return wrapped


def scalarize(
    fun: Callable[..., Any],
    max_size: int = 64,
    materialize: int | None = 12,
    *,
    strict: bool | None = None,
) -> Callable[..., Any]:
    """``fun`` evaluated with its arrays of at most ``max_size`` elements split into scalars.

    The returned function takes and returns the same pytrees as ``fun``; it is meant to be
    traced (inside ``jit``/``vmap``/``scan``), where it changes how the computation is laid out,
    not what it computes (see the module docstring). ``materialize``: scalars used more than
    once whose expressions cost at least this many operations are kept in memory instead of
    being recomputed in every fused kernel (None: leave fusion to XLA); compile with
    :data:`COMPILER_OPTIONS` for that to take effect.

    ``strict``: raise :class:`ScalarizeFallbackError` (while tracing) when an operation on
    small arrays has no scalar rule and is not in ``_FALLBACK_OK`` (None: as the enclosing
    :func:`strict` block says, else the ``MORPHQUAD_SCALARIZE_STRICT`` environment variable).

    Derivatives: ``jax.grad``/``jax.jvp`` of the returned function equal those of ``fun``
    (to rounding), ``custom_jvp``/``custom_vjp`` rules included.
    """

    @functools.wraps(fun)
    def wrapped(*args: Any) -> Any:
        flat, _ = jax.tree_util.tree_flatten(args)
        closed, out_shape = jax.make_jaxpr(fun, return_shape=True)(*args)
        ev = _Evaluator(max_size, _strict_now(strict))
        outvars = closed.jaxpr.outvars

        def scalar_fun(*xs: Any) -> list[Any]:
            outs = ev.eval_jaxpr(closed.jaxpr, closed.consts, xs)
            return [ev.to_arr(o, v.aval) for o, v in zip(outs, outvars, strict=True)]

        if materialize is None:
            arrs = scalar_fun(*flat)
        else:
            sj = jax.make_jaxpr(scalar_fun)(*flat)
            arrs = _eval_materialized(sj.jaxpr, sj.consts, flat, materialize)
        return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(out_shape), arrs)

    return wrapped


def scan_scalarized(
    body: Callable[[Any, Any], tuple[Any, Any]],
    init: Any,
    xs: Any,
    max_size: int = 64,
    materialize: int | None = 12,
    *,
    strict: bool | None = None,
) -> tuple[Any, Any]:
    """``jax.lax.scan(body, init, xs)`` with the carry held as scalars between iterations.

    Each carry leaf of at most ``max_size`` elements travels through the loop as its separate
    scalar elements (under ``vmap``: one contiguous ``[N]`` array each), and the body is
    :func:`scalarize`-d, so no per-iteration stacking or unstacking is compiled. ``strict``: as
    in :func:`scalarize`. Differentiable like :func:`jax.lax.scan`.
    """
    leaves, treedef = jax.tree_util.tree_flatten(init)
    leaves = [jnp.asarray(x) for x in leaves]
    split = [x.size <= max_size and x.ndim > 0 for x in leaves]

    def to_flat(ls: Sequence[Any]) -> list[Any]:
        out: list[Any] = []
        for x, s in zip(ls, split, strict=True):
            if s:
                flat = jnp.reshape(x, (-1,))
                out.extend(flat[i] for i in range(flat.shape[0]))
            else:
                out.append(x)
        return out

    def from_flat(flat: Sequence[Any]) -> Any:
        ls, pos = [], 0
        for x, s in zip(leaves, split, strict=True):
            if s:
                ls.append(jnp.reshape(jnp.stack(flat[pos : pos + x.size]), x.shape))
                pos += x.size
            else:
                ls.append(flat[pos])
                pos += 1
        return jax.tree_util.tree_unflatten(treedef, ls)

    def inner(flat: list[Any], x: Any) -> tuple[list[Any], Any]:
        new, y = body(from_flat(flat), x)
        new_leaves = jax.tree_util.tree_leaves(new)
        new_leaves = [
            lax.convert_element_type(n, o.dtype) for n, o in zip(new_leaves, leaves, strict=True)
        ]
        return to_flat(new_leaves), y

    step = scalarize(inner, max_size, materialize, strict=strict)
    final, ys = lax.scan(step, to_flat(leaves), xs)
    return from_flat(final), ys
