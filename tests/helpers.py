"""Registry of every implementation of each component interface, for tests/test_contracts.py.

Modelled on diffrax's ``test/helpers.py`` (its solver list, over which every test runs): for each
interface an :class:`Interface` names the abstract class, the constructed instances (every
concrete implementation in ``src/morphquad`` and in ``examples/``), the function that exercises
the interface's methods on one representative input, and the representative inputs themselves.
A new implementation gets an entry here; tests/test_contracts.py fails until it has one.

Inputs are chosen where each implementation is differentiable (away from square-wave edges,
set-point switches, ramp ends, servo stops, the ``fal`` kink, angle wraps and rotor limits),
so that the gradient contract can be checked by central finite differences at those points.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import importlib.util
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import morphquad.allocation as allocation
import morphquad.controllers as controllers
import morphquad.disturbances as dist
import morphquad.morphing as morphing
import morphquad.observers as observers
import morphquad.references as references
from morphquad.controllers import ChannelRef
from morphquad.planning import PiecewiseMorph, PiecewisePolynomial, min_snap

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def load_example(name: str) -> Any:
    """Import ``examples/<name>.py`` by path, as ``example_<name>`` (the name test_examples.py
    uses; a module already imported under it is reused, so its classes are the same objects)."""
    mod_name = f"example_{name}"
    if mod_name in sys.modules:
        return sys.modules[mod_name]
    spec = importlib.util.spec_from_file_location(mod_name, EXAMPLES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = mod  # equinox looks the module up while building the classes
    spec.loader.exec_module(mod)
    return mod


EXAMPLE_MODULES = ("custom_observer", "custom_controller")
"""Examples that define an implementation of an interface (imported by :func:`load_example`)."""


def _optional(module: str, name: str) -> Any:
    """``module.name`` if it exists (slots other engineers are adding), else None."""
    try:
        mod = importlib.import_module(module)
    except ImportError:
        return None
    return getattr(mod, name, None)


# --------------------------------------------------------------------------------------------
# The registry


@dataclasses.dataclass(frozen=True)
class Interface:
    """One component interface and its implementations.

    Attributes:
        name: short name (test ids).
        base: the abstract class (None for the disturbance containers, which share the
            signals' ``__call__(t)`` contract without a common base class).
        instances: ``(id, instance)`` pairs; every concrete subclass of ``base`` has one.
        call: ``call(instance, x)`` runs the interface's methods on input ``x`` (a pytree of
            arrays) and returns what they return (a pytree): the function under contract.
        points: ``points(instance)`` gives three representative inputs (the first is ``x``);
            every one is away from the implementation's non-differentiable points.
        loop_call: the part of ``call`` that runs inside the simulator's time loop (where
            :func:`morphquad.scalarize.scan_scalarized` scalarises it), or None for ``call``.
        loop_input: ``loop_input(instance, x)`` turns an input of ``call`` into one of
            ``loop_call`` (evaluated eagerly: e.g. the observer's ``init``).
    """

    name: str
    base: type | None
    instances: Sequence[tuple[str, Any]]
    call: Callable[[Any, Any], Any]
    points: Callable[[Any], list[Any]]
    loop_call: Callable[[Any, Any], Any] | None = None
    loop_input: Callable[[Any, Any], Any] | None = None


@dataclasses.dataclass(frozen=True)
class Entry:
    """One implementation of one interface (the unit the contract tests are parametrised by)."""

    interface: Interface
    id: str
    impl: Any

    @property
    def name(self) -> str:
        return f"{self.interface.name}-{self.id}"

    def call(self, x: Any) -> Any:
        return self.interface.call(self.impl, x)

    def points(self) -> list[Any]:
        return _points(self)

    def loop(self) -> tuple[Callable[[Any], Any], Any]:
        """The in-loop function of the implementation and its input at the first point."""
        itf, x = self.interface, self.points()[0]
        if itf.loop_call is None:
            return self.call, x
        assert itf.loop_input is not None
        return functools.partial(itf.loop_call, self.impl), itf.loop_input(self.impl, x)


@functools.cache
def _points_cached(name: str) -> tuple[Any, ...]:
    entry = ENTRY_BY_NAME[name]
    return tuple(entry.interface.points(entry.impl))


def _points(entry: Entry) -> list[Any]:
    return list(_points_cached(entry.name))


def f64(*values: Any) -> jax.Array:
    return jnp.asarray(np.asarray(values, dtype=np.float64).squeeze())


# --------------------------------------------------------------------------------- observers


def _observer_call(obs: observers.AbstractObserver, x: dict[str, jax.Array]) -> Any:
    # init from a measurement, then two samples (the second sees the state the first left)
    s = obs.init(x["y0"])
    s = obs.step(s, x["y1"], x["u"], x["b"])
    s = obs.step(s, x["y2"], 0.5 * x["u"], 1.1 * x["b"])
    return s, obs.estimate(s)


def _observer_loop(obs: observers.AbstractObserver, x: tuple[Any, dict[str, jax.Array]]) -> Any:
    s, inp = x
    s = obs.step(s, inp["y1"], inp["u"], inp["b"])
    return s, obs.estimate(s)


def _observer_points(obs: Any) -> list[dict[str, jax.Array]]:
    # y1 - y0 = 3e-3 rad: inside the nonlinear ESO's linear zone (delta = 1e-2) and far from its
    # edge compared with the finite-difference step (1e-6); b u = 12 rad/s^2 is a typical torque
    return [
        {"y0": f64(y0), "y1": f64(y0 + 3e-3), "y2": f64(y0 + 5e-3), "u": f64(u), "b": f64(b)}
        for y0, u, b in ((0.1, 0.3, 40.0), (-0.2, -0.5, 55.0), (0.7, 0.1, 30.0))
    ]


def _custom_observer() -> Any:
    return load_example("custom_observer").PlacedESO()


OBSERVERS = Interface(
    name="observer",
    base=observers.AbstractObserver,
    instances=[
        ("gpi-zoh-m4", observers.GPIObserver()),
        ("gpi-euler-m2", observers.GPIObserver(2, 30.0, 1e-3, "euler")),
        ("gpi-zoh-gains", observers.GPIObserver(2, gains=observers.binomial_gains(2, 40.0) * 1.1)),
        ("eso", observers.ESO(60.0, 2e-3)),
        ("nonlinear-eso", observers.NonlinearESO()),
        ("example-placed-eso", _custom_observer()),
    ],
    call=_observer_call,
    points=_observer_points,
    loop_call=_observer_loop,
    loop_input=lambda obs, x: (obs.init(x["y0"]), x),
)


# ---------------------------------------------------------------------- channel controllers


def _ref(x: dict[str, jax.Array]) -> ChannelRef:
    return ChannelRef(x["ref_x"], x["ref_v"], x["ref_a"])


def _controller_call(c: controllers.AbstractChannelController, x: dict[str, jax.Array]) -> Any:
    # init from a measurement, a control sample, the applied (saturated: 90 %) input, a second
    # control sample that sees it
    s = c.init(x["y0"])
    s, u1 = c.control(s, x["y1"], x["rate1"], _ref(x), x["b"])
    s = c.applied(s, 0.9 * u1, x["b"])
    s, u2 = c.control(s, x["y2"], x["rate2"], _ref(x), 1.1 * x["b"])
    return u1, u2, c.estimate(s), s


def _controller_loop(c: Any, x: tuple[Any, dict[str, jax.Array]]) -> Any:
    s, inp = x
    s, u = c.control(s, inp["y1"], inp["rate1"], _ref(inp), inp["b"])
    s = c.applied(s, 0.9 * u, inp["b"])
    return u, c.estimate(s), s


def _controller_points(c: Any) -> list[dict[str, jax.Array]]:
    # errors of at most 0.4 rad: far from the +-pi wrap of angle channels; the example PID's
    # integral (clamped at 0.5 rad s) stays near 1e-3 rad s, far from the clamp
    return [
        {
            "y0": f64(y0),
            "y1": f64(y0 + 3e-3),
            "y2": f64(y0 + 5e-3),
            "rate1": f64(r),
            "rate2": f64(r + 0.1),
            "ref_x": f64(rx),
            "ref_v": f64(0.2),
            "ref_a": f64(-0.3),
            "b": f64(b),
        }
        for y0, r, rx, b in ((0.1, 0.5, 0.2, 40.0), (-0.2, -0.3, 0.1, 55.0), (0.3, 0.0, -0.1, 30.0))
    ]


def _custom_controller(**kw: Any) -> Any:
    return load_example("custom_controller").PIDChannel(**kw)


CONTROLLERS = Interface(
    name="controller",
    base=controllers.AbstractChannelController,
    instances=[
        ("pd", controllers.PDChannel()),
        ("pd-angle", controllers.PDChannel(50.0, 14.0, angle=True)),
        ("adrc-gpi", controllers.ADRCChannel(observers.GPIObserver())),
        (
            "adrc-eso-observer-rate-angle",
            controllers.ADRCChannel(observers.ESO(), rate_source="observer", angle=True),
        ),
        ("adrc-nonlinear-eso", controllers.ADRCChannel(observers.NonlinearESO())),
        ("adrc-example-placed-eso", controllers.ADRCChannel(_custom_observer())),
        ("example-pid", _custom_controller()),
        ("example-pid-angle", _custom_controller(angle=True)),
    ],
    call=_controller_call,
    points=_controller_points,
    loop_call=_controller_loop,
    loop_input=lambda c, x: (c.init(x["y0"]), x),
)


# --------------------------------------------------------------------------- morph schedules

_START = np.deg2rad([45.0, 45.0, 45.0, 45.0])
_END = np.deg2rad([56.0, 34.0, 79.0, 39.0])  # deltas 0.19, -0.19, 0.59, -0.10 rad
_END_STILL = np.deg2rad([56.0, 34.0, 79.0, 45.0])  # arm 4 does not move


def _schedule_call(s: morphing.AbstractMorphSchedule, t: jax.Array) -> Any:
    return s(t), s.rate(t)


SCHEDULES = Interface(
    name="schedule",
    base=morphing.AbstractMorphSchedule,
    instances=[
        ("hold", morphing.Hold(_START)),
        ("linear-ramp", morphing.LinearRamp(_START, _END, 0.2, 1.0)),
        ("quintic-ramp", morphing.QuinticRamp(_START, _END, 0.2, 1.0)),
        # arms stop at t0 + |delta| / rate: 0.39, 0.39, 0.79, 0.30 s
        ("servo-step", morphing.ServoStep(_START, _END, 0.2, 1.0)),
        # per-arm rates: stops at 0.39, 0.30, 1.39, 0.30 s
        ("servo-step-per-arm", morphing.ServoStep(_START, _END, 0.2, np.array([1, 2, 0.5, 1.0]))),
        # an arm that stays: theta_4 = start_4 = end_4 (a partial morph)
        ("servo-step-still-arm", morphing.ServoStep(_START, _END_STILL, 0.2, 1.0)),
        ("piecewise-morph", PiecewiseMorph([0.2, 0.6, 1.0], np.stack([_START, _END, _START]))),
        (
            "piecewise-morph-quintic",
            PiecewiseMorph([0.2, 0.6, 1.0], np.stack([_START, _END, _START]), "quintic"),
        ),
    ],
    call=_schedule_call,
    # t0 = 0.2 s, t1 = 1.0 s: every point is >= 0.04 s from a start, an end or a servo stop
    points=lambda s: [f64(0.5), f64(0.7), f64(0.35)],
)


# -------------------------------------------------------------------------------- references

_TIMES = [0.0, 1.0, 2.0]
_POSITIONS = [[0.0, 0.0, -1.0], [1.0, 2.0, -1.5], [3.0, 2.0, -1.0]]

REFERENCES = Interface(
    name="reference",
    base=references.AbstractReference,
    instances=[
        ("setpoints", references.Setpoints(_TIMES, _POSITIONS, [0.0, 0.3, -0.2])),
        ("waypoints", references.Waypoints(_TIMES, _POSITIONS, [0.0, 0.3, -0.2])),
        ("circle", references.Circle([1.0, 2.0, -3.0], 2.0, 4.0, 0.3)),
        (
            "piecewise-polynomial",
            PiecewisePolynomial(
                _TIMES,
                min_snap(_POSITIONS, np.diff(_TIMES), np.zeros((4, 3)), np.zeros((4, 3))),
                0.3,
            ),
        ),
    ],
    call=lambda r, t: r(t),
    # >= 0.3 s from the switch times 0, 1, 2 s; the last one after the last waypoint
    points=lambda r: [f64(0.4), f64(1.3), f64(2.5)],
)


# ------------------------------------------------------------------------------- disturbances

_SINE = dist.Sine(8.0, 2.0, 0.3, 0.1)
_SQUARE = dist.Square(2.0, 1.0, 0.3, 0.1, 0.5)  # edges at 0.1 + k s and 0.4 + k s
_STEP = dist.Step(2.0, 0.5)

SIGNALS = Interface(
    name="signal",
    base=dist.AbstractSignal,
    instances=[
        ("zero", dist.Zero()),
        ("constant", dist.Constant(1.5)),
        ("sine", _SINE),
        ("square", _SQUARE),
        ("step", _STEP),
        ("ramp", dist.Ramp(1.5, 0.5)),
        ("window", dist.Window(_SINE, 0.5, 3.0)),
        ("window-open", dist.Window(_SQUARE, 0.0)),
        ("sum", dist.Sum((_SINE, _SQUARE, _STEP))),
    ],
    call=lambda s, t: s(t),
    # >= 0.05 s from every edge: square (0.1, 0.4, 1.1, 1.4), step/ramp/window (0.5), window (3)
    points=lambda s: [f64(0.25), f64(0.7), f64(1.2)],
)

_GUST = dist.Gust([1.0, -2.0, 0.5], 0.1, 1.5)

DISTURBANCES = Interface(
    name="disturbance",
    base=None,
    instances=[
        ("channel", dist.ChannelDisturbance(roll=_SINE, pitch=_SQUARE, yaw=_STEP)),
        (
            "force-torque",
            dist.ForceTorque(
                force=(_SINE, dist.Zero(), dist.Constant(-0.5)),
                torque=(dist.Zero(), _STEP, dist.Ramp(0.1, 0.2)),
                frame="world",
            ),
        ),
        ("gust", _GUST),
        ("wind", dist.Wind([2.0, 0.5, 0.0], gust=_GUST)),
    ],
    call=lambda d, t: d(t),
    # as for the signals; the gust window [0.1, 1.6) s contains every point
    points=lambda d: [f64(0.25), f64(0.7), f64(1.2)],
)


# ------------------------------------------------------------------------------ integrators

AbstractIntegrator = _optional("morphquad.integrators", "AbstractIntegrator")
INTEGRATOR_DT = 5e-3
"""Integrator step (s): five control samples, so that the step is not a near-identity."""


@functools.cache
def airframe() -> Any:
    from morphquad.airframe import load_airframe

    return load_airframe("default")


def _integrator_call(integ: Any, x: tuple[Any, Any]) -> Any:
    state, inp = x
    return integ.step(state, inp, INTEGRATOR_DT, airframe())


def _integrator_points(integ: Any) -> list[Any]:
    from morphquad.allocation import hover_speeds
    from morphquad.plant import PlantInput, initial_state

    af = airframe()
    thetas = jnp.asarray([_START + 0.05 * k * np.array([1.0, -1.0, 0.5, 0.0]) for k in range(3)])
    hovers = jax.jit(lambda th: hover_speeds(af, th))(thetas)  # one compile, not op by op
    out = []
    for theta, hover, (euler, omega) in zip(
        thetas,
        hovers,
        (
            ([0.1, -0.2, 0.3], [0.5, -0.3, 0.2]),
            ([-0.3, 0.1, 1.2], [-0.2, 0.4, -0.6]),
            ([0.0] * 3, [0.1] * 3),
        ),
        strict=True,
    ):
        state = initial_state(
            af, theta, f64(1.0, -2.0, -3.0), f64(0.5, 0.2, -0.1), f64(*euler), f64(*omega), hover
        )
        # rotor commands 1-3 % off hover (well inside the speed limits), arms moving
        inp = PlantInput(
            hover * f64(1.01, 1.03, 0.99, 1.02),
            f64(0.3, -0.2, 0.1, 0.0),
            f64(0.1, -0.2, 0.3),
            f64(0.01, 0.0, -0.02),
            f64(0.5, -1.0, 0.2),
        )
        out.append((state, inp))
    return out


INTEGRATORS = (
    None
    if AbstractIntegrator is None
    else Interface(
        name="integrator",
        base=AbstractIntegrator,
        instances=[
            (name, cls())
            for name, cls in sorted(_optional("morphquad.integrators", "INTEGRATORS").items())
        ],
        call=_integrator_call,
        points=_integrator_points,
    )
)


# -------------------------------------------------------------------------------- allocators

AbstractAllocator = getattr(allocation, "AbstractAllocator", None)


def _allocator_call(alloc: Any, x: tuple[jax.Array, jax.Array]) -> Any:
    theta, wrench = x
    return alloc(airframe(), theta, wrench)


def _allocator_matrix_call(alloc: Any, x: tuple[jax.Array, jax.Array]) -> Any:
    # rule 1: the caller may pass the effectiveness matrix at the arm angles
    theta, wrench = x
    m = allocation.effectiveness_matrix(airframe(), theta)
    return alloc(airframe(), theta, wrench, m)


def _allocator_points(alloc: Any) -> list[Any]:
    # 3-8 % over the hover thrust with small torques: no rotor at a limit, no yaw reduction
    g = 9.81 * float(airframe().total_mass)
    return [
        (jnp.asarray(_START + d), f64(g * s, *tau))
        for d, s, tau in (
            (np.zeros(4), 1.05, (0.01, -0.02, 0.005)),
            (np.array([0.2, -0.1, 0.3, 0.0]), 1.03, (-0.02, 0.01, -0.004)),
            (np.array([-0.3, 0.2, 0.1, 0.4]), 1.08, (0.0, 0.015, 0.002)),
        )
    ]


def _allocators(matrix: bool) -> Interface | None:
    if AbstractAllocator is None:
        return None
    registry = getattr(allocation, "ALLOCATORS", {})
    return Interface(
        name="allocator-matrix" if matrix else "allocator",
        base=None if matrix else AbstractAllocator,
        instances=[(name, cls()) for name, cls in sorted(registry.items())],
        call=_allocator_matrix_call if matrix else _allocator_call,
        points=_allocator_points,
    )


# ------------------------------------------------------------------------------ accumulators

AbstractAccumulator = _optional("morphquad.sim", "AbstractAccumulator")


@functools.cache
def sim_model() -> Any:
    """A two-sample closed-loop model (only its structure matters to the accumulators)."""
    from morphquad.sim import Scenario, build_model

    return build_model(Scenario(name="contract", duration=0.002))


@functools.cache
def _log_shape() -> Any:
    """The per-sample :class:`SimLog` structure, from the simulator itself (traced, not run)."""
    from morphquad.sim import run_model

    model = sim_model()  # built outside the trace (its construction checks concrete values)
    logs = jax.eval_shape(lambda k: run_model(model, k)[0], jax.random.PRNGKey(0))
    return jax.tree_util.tree_map(lambda s: jax.ShapeDtypeStruct(s.shape[1:], s.dtype), logs)


def _synthetic_log(seed: int) -> Any:
    rng = np.random.default_rng(seed)

    def leaf(s: jax.ShapeDtypeStruct) -> jax.Array:
        if jnp.issubdtype(s.dtype, jnp.floating):
            # angles of at most 0.5 rad: far from the +-pi wrap of the attitude error
            return jnp.asarray(rng.uniform(-0.5, 0.5, s.shape), s.dtype)
        return jnp.asarray(rng.uniform(size=s.shape) < 0.5).astype(s.dtype)

    return jax.tree_util.tree_map(leaf, _log_shape())


def _accumulator_call(acc: Any, logs: tuple[Any, Any]) -> Any:
    # init, one live sample, one sample after the end of the run (rule 2: ignored)
    s = acc.init(sim_model())
    s = acc.update(s, logs[0], jnp.asarray(True))
    return acc.update(s, logs[1], jnp.asarray(False))


def _accumulators() -> Interface | None:
    if AbstractAccumulator is None:
        return None
    from morphquad.montecarlo.batch import SummaryAccumulator
    from morphquad.tuning.objective import TuneAccumulator

    return Interface(
        name="accumulator",
        base=AbstractAccumulator,
        instances=[("summary", SummaryAccumulator()), ("tune", TuneAccumulator())],
        call=_accumulator_call,
        points=lambda acc: [(_synthetic_log(2 * i), _synthetic_log(2 * i + 1)) for i in range(3)],
        loop_call=lambda acc, x: acc.update(x[0], x[1], jnp.asarray(True)),
        loop_input=lambda acc, x: (acc.init(sim_model()), x[0]),
    )


# ------------------------------------------------------------------------------------ all

INTERFACES: tuple[Interface, ...] = tuple(
    itf
    for itf in (
        OBSERVERS,
        CONTROLLERS,
        SCHEDULES,
        REFERENCES,
        SIGNALS,
        DISTURBANCES,
        INTEGRATORS,
        _allocators(matrix=False),
        _allocators(matrix=True),
        _accumulators(),
    )
    if itf is not None
)
"""Every interface with its implementations (the slots not yet in the package are left out)."""

ENTRIES: tuple[Entry, ...] = tuple(
    Entry(itf, id_, impl) for itf in INTERFACES for id_, impl in itf.instances
)
ENTRY_BY_NAME: dict[str, Entry] = {e.name: e for e in ENTRIES}
assert len(ENTRY_BY_NAME) == len(ENTRIES), "duplicate registry ids"


def has_parameters(entry: Entry) -> bool:
    """Whether the implementation has float array fields to differentiate with respect to."""
    return bool(jax.tree_util.tree_leaves(eqx.filter(entry.impl, eqx.is_inexact_array)))


HEAVY_INTERFACES = frozenset({"integrator", "allocator", "allocator-matrix"})
"""Their contracts take 10-50 s an entry on 2 cores (RK4's four inlined dynamics, the
prioritized allocator's staged solve; measured: RK4 48 s, prioritized 27 s, unbounded 7 s)."""


def _slow_entries() -> frozenset[str]:
    slow, seen = set(), set()
    for e in ENTRIES:
        key = (e.interface.name, type(e.impl))
        if e.interface.name in HEAVY_INTERFACES or key in seen:
            slow.add(e.name)
        seen.add(key)
    return frozenset(slow)


SLOW: frozenset[str] = _slow_entries()
"""Entries run only with ``-m slow``: the heavy interfaces, and every instance of a class after
the first of its interface (option variants). The default run keeps one instance of every
class of the light interfaces, within the suite's time budget; the slow run covers them all."""
