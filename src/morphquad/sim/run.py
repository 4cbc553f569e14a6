"""The time loop: :func:`run_model` (pure, jit/vmap/grad-able) and :func:`simulate`.

Each sample runs the :class:`~morphquad.sim.stages.Stages` in order (measure, actuate servos,
control, environment, truth, integrate, status, and with a world the clearance) and records a
:class:`~morphquad.sim.log.SimLog`. A run whose state becomes NaN, leaves the
:class:`~morphquad.config.scenario.DivergenceLimits` or touches an obstacle of the world ends
with that :class:`~morphquad.errors.ExitStatus`; the state is frozen from then on and the
result is truncated there (no traceback).
"""

from __future__ import annotations

import abc
import os
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..allocation import hover_speeds
from ..config.scenario import Scenario
from ..disturbances import wind_series
from ..errors import ExitStatus
from ..plant import PlantInput, PlantState, initial_state
from ..results import SimResult
from ..scalarize import jit_with_barriers
from .log import SimLog, record
from .memory import check_log_memory
from .model import SimModel, build_model
from .stages import DEFAULT_STAGES, ControlState, Stages

__all__ = [
    "AbstractAccumulator",
    "SampleCarry",
    "initial_carry",
    "run_model",
    "sample_step",
    "simulate",
]

_SUCCESS = ExitStatus.SUCCESS.code


class _Carry(eqx.Module):
    plant: PlantState
    control: ControlState
    status: Array
    step_end: Array


_COLLISION = ExitStatus.COLLISION.code


class AbstractAccumulator(eqx.Module):
    """A reducer of :func:`run_model` that keeps a constant-size state instead of a time series.

    Rules:

    1. ``init(model)`` returns the initial state (a pytree of arrays).
    2. ``update(state, log, alive)`` folds one sample's :class:`~morphquad.sim.log.SimLog`
       into the state; ``alive`` is False for the samples after the run ended (ignore them).
    3. Both are pure and jit/vmap-able.
    """

    @abc.abstractmethod
    def init(self, model: SimModel) -> Any:
        """Initial accumulator state."""

    @abc.abstractmethod
    def update(self, state: Any, log: SimLog, alive: Array) -> Any:
        """Fold one sample into the state."""


def _noise_key(model: SimModel, k_noise: Array, i: Array | int) -> Array | None:
    return jax.random.fold_in(k_noise, i) if model.noisy else None


def _start(model: SimModel, k_noise: Array, stages: Stages) -> _Carry:
    """The carry at ``t = 0``: rotors at hover speed, the arms at ``morph(0)``."""
    af = model.airframe
    theta0 = jnp.clip(model.morph(0.0), af.arm_min, af.arm_max)
    hover = hover_speeds(af, theta0, model.plant.gravity)
    s0 = initial_state(
        af, theta0, model.init_pos, model.init_vel, model.init_euler, model.init_omega, hover
    )
    m0 = stages.measure(model, s0, _noise_key(model, k_noise, 0))
    control = ControlState(
        ctrl=model.controller.init(m0, hover),
        monitors=tuple(jax.vmap(obs.init)(m0.euler) for obs in model.monitors),
        mon_u=jnp.zeros(3),
        mon_b=jnp.ones(3),
    )
    return _Carry(s0, control, jnp.asarray(_SUCCESS), jnp.asarray(model.n_steps))


def _sample(
    stages: Stages,
    model: SimModel,
    wind_k: Array | None,
    k_noise: Array,
    carry: _Carry,
    k: Array,
) -> tuple[_Carry, SimLog, Array]:
    """One control sample ``k``: the stages in order, the log, the run's status.

    ``wind_k`` is the wind at ``t_k`` (m/s, NED, (3,)), None for no wind.
    """
    t = k * model.dt
    s = carry.plant
    meas = stages.measure(model, s, _noise_key(model, k_noise, k + 1))
    arm_rate = stages.actuate_servos(model, s, t)
    cs, cmd = stages.control(model, carry.control, meas, t)
    env = stages.environment(model, s, t, wind_k)
    inp = PlantInput(cmd.rotor_command, arm_rate, env.force_w, env.torque_b, env.channel_accel)
    tr = stages.truth(model, s, inp, cmd.out.b)
    clr = None
    if model.world is not None:  # the state at t_k, with the CoG the truth stage computed
        with jax.named_scope("clearance"):
            clr = stages.clearance(model, s, tr.cog)
    new = stages.integrate(model, s, inp, tr.deriv)
    alive = carry.status == _SUCCESS
    with jax.named_scope("status"):
        singular = cmd.out.allocation.singular
        status = jnp.where(alive, stages.status(model, new, singular), carry.status)
    ended_now = alive & (status != _SUCCESS)
    step_end = jnp.where(ended_now, k + 1, carry.step_end)
    if clr is not None:
        # a contact at t_k ends the run at sample k, frozen at the touching state
        contact = alive & (clr.minimum < 0)
        status = jnp.where(contact, _COLLISION, status)
        step_end = jnp.where(contact, k, step_end)
        new = jax.tree_util.tree_map(lambda x, y: jnp.where(contact, y, x), new, s)

    def keep(a: Any, b: Any) -> Any:  # the state is frozen once the run has ended
        return jax.tree_util.tree_map(lambda x, y: jnp.where(alive, x, y), a, b)

    old = carry.control
    control = ControlState(
        keep(cs.ctrl, old.ctrl), keep(cs.monitors, old.monitors), cs.mon_u, cs.mon_b
    )
    new_carry = _Carry(keep(new, s), control, status, step_end)
    return new_carry, record(model, s, cmd, tr, env, cs, clr), alive


SampleCarry = _Carry
"""What :func:`run_model` carries from one sample to the next (plant state, control state,
:class:`~morphquad.errors.ExitStatus` code, end sample): the state of a step-wise driver."""


def initial_carry(model: SimModel, key: Array, stages: Stages = DEFAULT_STAGES) -> SampleCarry:
    """The carry of :func:`run_model` at ``t = 0`` (for step-wise drivers such as ``morphquad.envs``).

    Rotors at hover speed, the arms at ``model.morph(0)``, the controller started from the first
    measurement. ``key`` is the sensor-noise key (:func:`run_model` passes the second half of
    its split key); it is not used by a model without noise.
    """
    return _start(model, key, stages)


def sample_step(
    model: SimModel,
    carry: SampleCarry,
    k: Array,
    key: Array,
    wind_w: Array | None = None,
    stages: Stages = DEFAULT_STAGES,
) -> tuple[SampleCarry, SimLog, Array]:
    """One control sample ``k`` of :func:`run_model`, exactly as its time loop runs it.

    Args:
        model: the :class:`SimModel` (a step-wise driver may change its slots between samples,
            e.g. the reference or the morph schedule).
        carry: the carry after sample ``k - 1`` (:func:`initial_carry` for ``k = 0``).
        k: the sample index (integer scalar); the sample covers ``[k dt, (k + 1) dt)``.
        key: the sensor-noise key (as for :func:`initial_carry`).
        wind_w: the wind at ``t_k = k dt`` (m/s, NED, (3,); :func:`run_model` takes row
            ``k`` of :func:`~morphquad.disturbances.wind_series`), or None for no wind (no
            drag either).
        stages: the pipeline of one sample.

    Returns:
        ``(carry, log, alive)``: the new carry, the sample's :class:`SimLog` and whether the
        run was still going at the start of the sample.
    """
    return _sample(stages, model, wind_w, key, carry, k)


def _as_batched_as(tree: Any, key: Array) -> Any:
    """``tree`` unchanged (bit for bit), each leaf batched wherever ``key`` is under ``jax.vmap``.

    ``select(p, x, x)`` with ``p`` computed from ``key`` is ``x``; XLA removes it. Under
    ``vmap`` it makes the scan's initial carry batched from the start, so that the scan's
    batching rule batches the body once: with a partly unbatched carry it batches the body
    again each time a carry leaf turns out batched (each pass a full re-trace of the sample).
    """
    data = jnp.asarray(
        jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key
    )
    p = jnp.all(data == data)
    return jax.tree_util.tree_map(
        lambda x: jax.lax.select(jnp.broadcast_to(p, jnp.shape(x)), x, x), tree
    )


def run_model(
    model: SimModel,
    key: Array,
    reducer: Callable[[SimLog], Any] | AbstractAccumulator | None = None,
    *,
    scan: Callable[..., Any] = jax.lax.scan,
    stages: Stages = DEFAULT_STAGES,
) -> tuple[Any, Array, Array]:
    """Run a model; pure and jit/vmap/grad-able.

    Args:
        model: the :class:`SimModel`.
        key: ``jax.random`` key of the sensor noise and turbulence.
        reducer: if given, each sample's :class:`SimLog` is passed through it before stacking
            (summary studies keep only what they need). An :class:`AbstractAccumulator`
            instead folds the samples of the live part of the run into its state inside the
            scan (constant memory); ``log`` is then its final state.
        scan: the time loop, with :func:`jax.lax.scan`'s signature; the Monte-Carlo code
            passes :func:`morphquad.scalarize.scan_scalarized` for large vmapped batches.
        stages: the pipeline of one sample (:class:`~morphquad.sim.stages.Stages`); replace
            a stage with ``DEFAULT_STAGES._replace(name=function)``.

    Returns:
        ``(log, status, step_end)``: the :class:`SimLog` (fields with a leading time axis),
        the :class:`ExitStatus` code and the sample index where the run ended.
    """
    k_wind, k_noise = jax.random.split(key)
    wind_w = None
    if model.wind is not None:
        wind_w = wind_series(model.wind, k_wind, model.dt, model.n_steps)
    carry0 = _as_batched_as(_start(model, k_noise, stages), k_noise)
    steps = jnp.arange(model.n_steps)

    def sample(carry: _Carry, k: Array) -> tuple[_Carry, SimLog, Array]:
        return _sample(stages, model, None if wind_w is None else wind_w[k], k_noise, carry, k)

    if isinstance(reducer, AbstractAccumulator):
        acc = reducer

        # The accumulator rides in the scan carry; the samples are never stacked.
        def acc_body(c: tuple[_Carry, Any], k: Array) -> tuple[tuple[_Carry, Any], None]:
            new_carry, log, alive = sample(c[0], k)
            with jax.named_scope("accumulate"):
                return (new_carry, acc.update(c[1], log, alive)), None

        acc0 = _as_batched_as(acc.init(model), k_noise)
        (final, acc_final), _ = scan(acc_body, (carry0, acc0), steps)
        return acc_final, final.status, final.step_end

    def body(carry: _Carry, k: Array) -> tuple[_Carry, Any]:
        new_carry, log, _ = sample(carry, k)
        return new_carry, (log if reducer is None else reducer(log))

    final, logs = scan(body, carry0, steps)
    return logs, final.status, final.step_end


_run_jit = jit_with_barriers(run_model, fast_compile=True)


def simulate(
    scenario: Scenario, *, max_log_bytes: int | None = None, stages: Stages = DEFAULT_STAGES
) -> SimResult:
    """Simulate a scenario and return a :class:`~morphquad.results.SimResult`.

    A run that diverges or produces NaN ends with that status and the data up to that point
    (:attr:`~morphquad.results.SimResult.status_detail` says which limit tripped).

    Args:
        scenario: a :class:`Scenario` (``morphquad.load_scenario(name_or_path)`` reads one).
        max_log_bytes: refuse a run whose logs exceed this many bytes (default: half the
            available memory, see :func:`check_log_memory`).
        stages: the pipeline of one sample (:class:`~morphquad.sim.stages.Stages`).

    Raises:
        TypeError: ``scenario`` is not a :class:`Scenario` (e.g. a name or a path).
        ConfigError: the logs would not fit in memory.
    """
    if not isinstance(scenario, Scenario):
        hint = (
            f"morphquad.simulate(morphquad.load_scenario({str(scenario)!r}))"
            if isinstance(scenario, str | os.PathLike)
            else "morphquad.simulate(morphquad.Scenario(...))"
        )
        raise TypeError(
            f"simulate: scenario must be a morphquad.Scenario, got {type(scenario).__name__} "
            f"{scenario!r}; load it first: {hint}"
        )
    check_log_memory(scenario, 1, max_log_bytes)
    model = build_model(scenario)
    key = jax.random.PRNGKey(scenario.seed)
    logs, status, step_end = _run_jit(model, key, stages=stages)
    data = jax.device_get(logs).to_dict()
    if model.wind is not None:  # the wind the run applied (its stream of ``key``, as run_model)
        k_wind = jax.random.split(key)[0]
        data["wind_w"] = np.asarray(wind_series(model.wind, k_wind, model.dt, model.n_steps))
    return SimResult.from_logs(scenario, data, int(status), int(step_end), model)
