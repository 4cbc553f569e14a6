"""Contract tests over every implementation of every component interface (tests/helpers.py).

For each registry entry (an implementation and the function that exercises its interface on a
representative input ``x``) the tests check the promises of the interfaces' rule 'pure and
jit/vmap/grad-able' (and that the simulator's scalarised layout computes the same thing):

1. ``jit == eager``: the compiled call, with the implementation's arrays traced, equals the
   op-by-op call.
2. ``vmap == loop``: the call vmapped over three inputs equals a Python loop over them.
3. ``scalarised == plain``: :func:`morphquad.scalarize.scalarize` of the call equals the call;
   the part that runs inside the time loop needs no whole-array fallback (strict mode).
4. Gradients of a scalar function of the output, with respect to the input (time,
   measurement, state) and to the implementation's float parameters (``eqx.filter_grad``
   leaves): the same under ``jit`` and scalarised, equal to a central finite difference of the
   eager function along a random direction, and (``-m slow``: reverse mode op by op costs about
   3 s an entry) equal to the eager gradient.

Source of every expected value: an independent evaluation of the same function (eager, looped,
unscalarised), or a finite difference of the eager function for the gradients.

Run time: the default run (one instance of every class of the light interfaces) takes about
35 s on 2 cores, most of it in the eager references (every primitive is compiled on its first
op-by-op use); the integrators, the allocators and the option variants run with ``-m slow``
(tests/helpers.py, ``SLOW``).
"""

from __future__ import annotations

import functools
import importlib
import inspect
import pkgutil

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import morphquad
from helpers import ENTRIES, ENTRY_BY_NAME, INTERFACES, SLOW, Entry, has_parameters
from morphquad.scalarize import COMPILER_OPTIONS, scalarize

RTOL = 1e-12
"""jit/vmap/scalarised against eager: the same operations in float64, reordered only by XLA's
fusion and (scalarised) pairwise sums, so they agree to a few ulps; errors are measured against
the largest entry of each leaf (an entry that is a cancellation of larger terms carries their
rounding)."""

FD_STEP = 1e-6
"""Central difference step along a direction scaled to each input (``max(|x|, 1)``) or
parameter (``|p|``): truncation ``h^2 f''' / 6 ~ 1e-13`` for functions that vary on the scale of
their inputs, rounding ``eps / h ~ 2e-10`` relative to the (normalised, order one) loss."""
FD_RTOL = 1e-6
"""Finite difference against the AD directional derivative: 4 orders above the FD error bound
above; a wrong derivative (a missing term, a stop_gradient, a wrong sign) is off by order one."""


def _id(e):
    return e.name if hasattr(e, "name") else e.values[0].name


def _param(e):
    return pytest.param(e, marks=pytest.mark.slow) if e.name in SLOW else e


ALL = [_param(e) for e in ENTRIES]
KNOWN_FAILURES: dict[str, str] = {}
"""Parameter-gradient contract failures of the package: strict xfails, so that a fix shows up
as an unexpected pass. (ServoStep's zero derivative in ``end`` for an arm that stays put was
one; morphing.ServoStep now clips instead of sign * min.)"""


def _param_grad(e):
    if e.name in KNOWN_FAILURES:
        return pytest.param(e, marks=pytest.mark.xfail(reason=KNOWN_FAILURES[e.name], strict=True))
    return _param(e)


PARAM_ENTRIES = [_param_grad(e) for e in ENTRIES if has_parameters(e)]
entries = pytest.mark.parametrize("entry", ALL, ids=[_id(e) for e in ALL])


# ------------------------------------------------------------------------------ utilities


def assert_close(actual, expected, rtol=RTOL, what=""):
    """Same tree structure; inexact leaves within ``rtol`` of the leaf's largest entry, others
    exactly equal."""
    a_leaves, a_def = jax.tree_util.tree_flatten(actual)
    e_leaves, e_def = jax.tree_util.tree_flatten(expected)
    assert a_def == e_def, f"{what}: tree structures differ: {a_def} vs {e_def}"
    for i, (a, e) in enumerate(zip(a_leaves, e_leaves, strict=True)):
        a, e = np.asarray(a), np.asarray(e)
        assert a.shape == e.shape, f"{what}: leaf {i} shape {a.shape} vs {e.shape}"
        assert a.dtype == e.dtype, f"{what}: leaf {i} dtype {a.dtype} vs {e.dtype}"
        if np.issubdtype(e.dtype, np.inexact):
            assert np.all(np.isfinite(e)), f"{what}: leaf {i} of the reference is not finite"
            scale = float(np.max(np.abs(e), initial=0.0))
            np.testing.assert_allclose(
                a, e, rtol=rtol, atol=rtol * scale, err_msg=f"{what}: leaf {i}"
            )
        else:
            np.testing.assert_array_equal(a, e, err_msg=f"{what}: leaf {i}")


def stack(trees):
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *trees)


def make_loss(reference_output):
    """A scalar function of an output: a fixed weighted sum of every float leaf, each leaf
    divided by (1 + its largest entry at the reference point) so that every leaf counts.
    Returns ``(loss, cotangent)``: the loss is linear, so its gradient with respect to the
    output is the constant ``cotangent`` (weights; None at non-float leaves)."""
    leaves, treedef = jax.tree_util.tree_flatten(reference_output)
    weights = []
    for leaf in leaves:
        leaf = np.asarray(leaf)
        if np.issubdtype(leaf.dtype, np.inexact):
            w = np.cos(1.0 + np.arange(leaf.size)).reshape(leaf.shape)
            weights.append(jnp.asarray(w / (1.0 + np.max(np.abs(leaf), initial=0.0)), leaf.dtype))
        else:
            weights.append(None)

    def loss(output):
        out_leaves = treedef.flatten_up_to(output)
        total = jnp.zeros(())
        for leaf, w in zip(out_leaves, weights, strict=True):
            if w is not None:
                total = total + jnp.sum(w * leaf)
        return total

    return loss, jax.tree_util.tree_unflatten(treedef, weights)


def direction(tree, seed, relative):
    """A random direction over the float leaves of ``tree`` (None elsewhere), scaled to each
    entry: ``|p|`` (relative: zeros stay zero, positive parameters stay positive) or
    ``max(|x|, 1)``."""
    rng = np.random.default_rng(seed)

    def leaf(a):
        a = np.asarray(a)
        scale = np.abs(a) if relative else np.maximum(np.abs(a), 1.0)
        scale = np.where(np.isfinite(a), scale, 0.0)  # an open window's t_end = inf stays
        return jnp.asarray(rng.normal(size=a.shape) * scale, a.dtype)

    return jax.tree_util.tree_map(leaf, eqx.filter(tree, eqx.is_inexact_array))


def dot(grads, d):
    parts = jax.tree_util.tree_map(lambda g, v: jnp.sum(g * v), eqx.filter(grads, eqx.is_array), d)
    return float(sum(jax.tree_util.tree_leaves(parts)))


def central_difference(fun, tree, d):
    def at(s):
        return float(fun(eqx.apply_updates(tree, jax.tree_util.tree_map(lambda v: s * v, d))))

    return (at(FD_STEP) - at(-FD_STEP)) / (2 * FD_STEP)


# ------------------------------------------------------------------------ registry complete


def _package_classes():
    """Every class defined in a module of the morphquad package (all submodules imported)."""
    seen = {}
    modules = [morphquad]
    for info in pkgutil.walk_packages(morphquad.__path__, "morphquad."):
        if info.name.rsplit(".", 1)[-1] == "__main__":
            continue  # running it is what importing it does
        try:
            modules.append(importlib.import_module(info.name))
        except ImportError:  # an optional extra (dask, matplotlib, ...) not installed
            continue
    for mod in modules:
        for _, obj in inspect.getmembers(mod, inspect.isclass):
            if obj.__module__.startswith("morphquad"):
                seen[(obj.__module__, obj.__qualname__)] = obj
    return seen


def _subclasses(cls):
    out = set()
    for sub in cls.__subclasses__():
        out.add(sub)
        out |= _subclasses(sub)
    return out


def _key(cls):
    return (cls.__module__, cls.__qualname__)


def test_registry_is_complete():
    """Every abstract interface of the package has an interface in the registry, and every
    concrete implementation in the package or the examples has an entry there."""
    abstract = {
        k: c
        for k, c in _package_classes().items()
        if c.__name__.startswith("Abstract") and issubclass(c, eqx.Module)
    }
    assert abstract, "no Abstract* interfaces found in morphquad"
    bases = {_key(itf.base): itf for itf in INTERFACES if itf.base is not None}
    missing_interfaces = sorted(".".join(k) for k in abstract if k not in bases)
    assert not missing_interfaces, f"interfaces without a registry entry: {missing_interfaces}"
    covered = {_key(type(e.impl)) for e in ENTRIES}
    missing = []
    for base in abstract.values():
        for sub in _subclasses(base):
            in_scope = sub.__module__.startswith("morphquad") or sub.__module__.startswith(
                "example_"
            )
            if in_scope and not inspect.isabstract(sub) and _key(sub) not in covered:
                missing.append(f"{'.'.join(_key(sub))} ({base.__name__})")
    assert not missing, f"implementations without a contract entry in tests/helpers.py: {missing}"


def test_registry_entries_match_their_interface():
    # each instance implements the interface it is listed under (source: the registry itself)
    for e in ENTRIES:
        if e.interface.base is not None:
            assert isinstance(e.impl, e.interface.base), e.name
    example_modules = {type(e.impl).__module__ for e in ENTRIES} | {
        type(getattr(e.impl, "observer", None)).__module__ for e in ENTRIES
    }
    assert {"example_custom_observer", "example_custom_controller"} <= example_modules


# ------------------------------------------------------------------------- the contracts
# Each entry is evaluated eagerly once (cached, shared by the tests) and compiled twice in all
# (plain and scalarised), each compiled function returning everything the tests compare.


@functools.cache
def eager(name):
    """Eager (op-by-op) references at the entry's points: the outputs and the loss."""
    e = ENTRY_BY_NAME[name]
    points = e.points()
    outs = [e.call(p) for p in points]
    loss, cotangent = make_loss(outs[0])
    return {"points": points, "outs": outs, "loss": loss, "cotangent": cotangent}


def _bundle(call, cotangent, batched):
    def bundle(impl, x, xs):
        # one reverse pass gives the gradients of the (linear) loss in the input and in the
        # implementation's float parameters
        out, vjp = eqx.filter_vjp(call, impl, x)
        grad_p, grad_x = vjp(cotangent)
        res = {"out": out, "grad_x": grad_x, "grad_p": grad_p}
        if batched:
            res["vmap"] = jax.vmap(lambda p: call(impl, p))(xs)
        return res

    return bundle


@functools.cache
def compiled(name, scalarized):
    """Output, vmapped outputs and gradients from one compiled function, with the
    implementation's arrays traced (plain), or of the scalarised call (``scalarized``, strict
    where the whole call runs in the time loop, with the barrier-keeping compiler options of
    the Monte-Carlo batches)."""
    e, ref = ENTRY_BY_NAME[name], eager(name)
    call = e.interface.call
    if scalarized:
        call = scalarize(call, strict=e.interface.loop_call is None)
    fun = eqx.filter_jit(
        _bundle(call, ref["cotangent"], not scalarized),
        compiler_options=COMPILER_OPTIONS if scalarized else None,
    )
    return fun(e.impl, ref["points"][0], stack(ref["points"]))


@entries
def test_jit_equals_eager(entry: Entry):
    expected = eager(entry.name)["outs"][0]  # source: the eager (op-by-op) evaluation
    assert_close(compiled(entry.name, False)["out"], expected, what=f"{entry.name}: jit")


@entries
def test_vmap_equals_loop(entry: Entry):
    # vmapped inside the compiled bundle; jit == eager is checked above
    expected = stack(eager(entry.name)["outs"])  # source: a Python loop, eager
    assert_close(compiled(entry.name, False)["vmap"], expected, what=f"{entry.name}: vmap")


@entries
def test_scalarized_equals_plain(entry: Entry):
    expected = eager(entry.name)["outs"][0]  # source: the plain (unscalarised) evaluation
    got = compiled(entry.name, True)["out"]
    assert_close(got, expected, what=f"{entry.name}: scalarised")


@entries
def test_loop_part_scalarizes_strictly(entry: Entry):
    """The part of the interface that runs inside the time loop (where the Monte-Carlo batch
    scalarises it) has a scalar rule for every operation: strict mode raises otherwise. Where
    the whole call is that part, the scalarised bundle above ran strict already."""
    if entry.interface.loop_call is None:
        compiled(entry.name, True)
        return
    fun, x = entry.loop()
    got = jax.jit(scalarize(fun, strict=True), compiler_options=COMPILER_OPTIONS)(x)
    assert_close(got, fun(x), what=f"{entry.name}: strict scalarised")  # source: plain eval


def _check_gradient(entry, which, fun, tree, relative):
    what = f"{entry.name}: {which}"
    g = compiled(entry.name, False)[which]  # checked against a finite difference below
    # reverse-mode sums reassociated by the scalarised transpose rules: a few more ulps
    assert_close(compiled(entry.name, True)[which], g, rtol=1e-10, what=f"{what} scalarised")
    d = direction(tree, seed=0 if which == "grad_x" else 1, relative=relative)
    ad = dot(g, d)
    fd = central_difference(fun, tree, d)  # source: central difference of the eager function
    # the loss is a sum of order-one terms (make_loss), so 1 is its scale
    assert abs(fd - ad) <= FD_RTOL * (abs(ad) + 1.0), f"{what}: AD {ad!r} vs FD {fd!r}"


@entries
def test_gradient_wrt_input(entry: Entry):
    ref, call = eager(entry.name), entry.interface.call
    x = ref["points"][0]
    _check_gradient(entry, "grad_x", lambda x: ref["loss"](call(entry.impl, x)), x, False)


@pytest.mark.parametrize("entry", PARAM_ENTRIES, ids=[_id(e) for e in PARAM_ENTRIES])
def test_gradient_wrt_parameters(entry: Entry):
    ref, call = eager(entry.name), entry.interface.call
    x = ref["points"][0]
    _check_gradient(entry, "grad_p", lambda impl: ref["loss"](call(impl, x)), entry.impl, True)


@pytest.mark.slow  # reverse mode op by op: about 3 s an entry
@pytest.mark.parametrize("entry", ENTRIES, ids=[e.name for e in ENTRIES])
def test_eager_gradient_equals_jit(entry: Entry):
    ref, call = eager(entry.name), entry.interface.call
    x = ref["points"][0]
    grad_p, grad_x = eqx.filter_grad(lambda t: ref["loss"](call(*t)))((entry.impl, x))
    got = compiled(entry.name, False)
    assert_close(got["grad_x"], grad_x, what=f"{entry.name}: grad_x jit vs eager")
    assert_close(got["grad_p"], grad_p, what=f"{entry.name}: grad_p jit vs eager")
