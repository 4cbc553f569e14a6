"""The tuning objective: a Monte-Carlo run set, per-run metrics and smooth risk measures.

A :class:`RunSet` holds the runs of a training (or held-out) set: each run's
:class:`~morphquad.sim.SimModel` drawn with :func:`~morphquad.montecarlo.scenario_for_run` (the
same draws and noise keys as ``simulate_batch`` with that seed and vary), their array leaves
stacked along a leading run axis. :func:`run_metrics` runs them under ``vmap`` with the tuned
values set by :func:`~morphquad.tuning.params.apply_params`, accumulating inside the time loop
(constant memory in the duration, differentiable in the values).

Non-smooth stages and how the objective treats them:

- **Rotor saturation** (clipping of the commanded speeds) has a zero derivative where a rotor is
  at a limit, and the saturated time is a count of samples (derivative zero everywhere). The
  saturation penalty is therefore the RMS torque shortfall ``|tau_cmd - tau_applied|`` (N m), zero
  without saturation and growing continuously with it; the sample count ``sat_time`` (s) is
  reported beside it.
- **Status freezing**: a run that leaves the divergence limits stops accumulating (its state is
  frozen). Its attitude error is scored as if the error stayed at the tilt limit for the rest of
  the horizon, so ending earlier always costs more; the end sample itself is an integer (no
  derivative), and an iterate where a training run fails is rejected by the optimiser's line
  search.
- **Wrapped angles** (yaw error) and the square root of the RMS are smooth where they are
  evaluated (double-``where`` at zero).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..errors import ConfigError, ExitStatus
from ..frames import wrap_angle
from ..montecarlo import run_seed, scenario_for_run
from ..sim import AbstractAccumulator, Scenario, SimLog, SimModel, build_model, run_model
from .params import TuneParam, apply_params

__all__ = [
    "OBJECTIVES",
    "RunSet",
    "TuneAccumulator",
    "build_run_set",
    "risk",
    "run_metrics",
]

Objective = Literal["p95", "cvar95", "mean"]
OBJECTIVES = ("p95", "cvar95", "mean")
"""Risk measures of the per-run attitude error: the 95th percentile (linear interpolation, as
``numpy.percentile``), the CVaR at 95 % (mean of the worst ``ceil(0.05 N)`` runs), the mean."""


class TuneAccumulator(AbstractAccumulator):
    """Running sums of the tuning metrics (attitude error, torque shortfall, effort, saturation)."""

    def init(self, model: SimModel) -> dict[str, jax.Array]:
        """Zero sums."""
        z = jnp.zeros((), float)
        return {"n": z, "att2": z, "short2": z, "effort2": z, "sat": z}

    def update(self, state: dict[str, jax.Array], log: SimLog, alive: jax.Array) -> Any:
        """Add one sample of a live run.

        Args:
            state: the sums of :meth:`init`.
            log: the sample (angles rad, wrenches N and N m).
            alive: False once the run has ended.

        Returns:
            The updated sums.
        """
        w = alive.astype(float)
        att2 = jnp.sum(wrap_angle(log.euler - log.attitude_sp) ** 2)
        short2 = jnp.sum((log.wrench_cmd[1:] - log.wrench_applied[1:]) ** 2)
        effort2 = jnp.sum(log.wrench_cmd[1:] ** 2)
        sat = jnp.any(log.saturated).astype(float)
        return {
            "n": state["n"] + w,
            "att2": state["att2"] + w * att2,
            "short2": state["short2"] + w * short2,
            "effort2": state["effort2"] + w * effort2,
            "sat": state["sat"] + w * sat,
        }


def _sqrt(x: jax.Array) -> jax.Array:
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)


class RunSet(eqx.Module):
    """The runs of a training or held-out set, stacked (run axis first).

    Attributes:
        leaves: every leaf of the runs' models, shape ``(N, ...)`` each.
        keys: the noise keys, ``(N, 2)`` (``PRNGKey(run_seed(seed, i))``, as ``simulate_batch``).
        treedef: the models' tree structure (static).
        seed: the set's study seed; ``n_runs``: how many runs.
    """

    leaves: tuple[jax.Array, ...]
    keys: jax.Array
    treedef: Any = eqx.field(static=True)
    seed: int = eqx.field(static=True)
    n_runs: int = eqx.field(static=True)


def build_run_set(scenario: Scenario, n_runs: int, seed: int, vary: Any) -> RunSet:
    """The runs ``0 .. n_runs - 1`` of the study ``(scenario, seed, vary)``, stacked.

    Args:
        scenario: the nominal scenario (the start design).
        n_runs: number of runs (>= 1).
        seed: the study seed; run ``i`` is :func:`~morphquad.montecarlo.scenario_for_run`.
        vary: vary specification (path -> distribution), as ``simulate_batch``'s.

    Raises:
        ConfigError: a run whose draw fails a validator (the message names the vary path).
    """
    if isinstance(n_runs, bool) or not isinstance(n_runs, int) or n_runs < 1:
        raise ConfigError("n_runs", n_runs, "an integer >= 1")
    flat: list[list[Any]] = []
    treedef = None
    for i in range(n_runs):
        model = build_model(scenario_for_run(scenario, i, seed, vary))
        leaves, td = jax.tree_util.tree_flatten(model)
        if treedef is not None and td != treedef:
            raise ConfigError(
                "vary", vary, "draws that change only numbers of the model, not its structure"
            )
        treedef = td
        flat.append(leaves)
    stacked = tuple(jnp.stack([jnp.asarray(r[k]) for r in flat]) for k in range(len(flat[0])))
    keys = jax.vmap(jax.random.PRNGKey)(
        jnp.asarray([run_seed(seed, i) for i in range(n_runs)], jnp.uint32)
    )
    return RunSet(stacked, keys, treedef, int(seed), int(n_runs))


def run_metrics(
    runs: RunSet,
    params: Sequence[TuneParam],
    values: jax.Array,
    scan: Callable[..., Any] = jax.lax.scan,
) -> dict[str, jax.Array]:
    """Per-run metrics of every run with the tuned values (pure, differentiable in ``values``).

    Args:
        runs: the run set.
        params: the tuned parameters.
        values: their values (units of the paths), shape ``(len(params),)``.
        scan: the time loop (``jax.lax.scan`` or :func:`morphquad.scalarize.scan_scalarized`).

    Returns:
        name -> ``(N,)``: ``att_err`` (rad, RMS attitude error, a failed run's remaining samples
        at the tilt limit), ``shortfall`` (N m, RMS torque shortfall of saturation), ``effort``
        (N m, RMS commanded torque), ``sat_time`` (s), ``ok`` (1.0 for a successful run).
    """

    def one(leaves: tuple[jax.Array, ...], key: jax.Array) -> dict[str, jax.Array]:
        model = jax.tree_util.tree_unflatten(runs.treedef, leaves)
        model = apply_params(model, params, values)
        acc, status, _ = run_model(model, key, TuneAccumulator(), scan=scan)
        total = float(model.n_steps)
        cap = math.radians(model.limits.tilt_deg)
        n = jnp.maximum(acc["n"], 1.0)
        return {
            "att_err": _sqrt((acc["att2"] + (total - acc["n"]) * cap**2) / total),
            "shortfall": _sqrt(acc["short2"] / n),
            "effort": _sqrt(acc["effort2"] / n),
            "sat_time": acc["sat"] * model.dt,
            "ok": (status == ExitStatus.SUCCESS.code).astype(float),
        }

    out: dict[str, jax.Array] = jax.vmap(one)(runs.leaves, runs.keys)
    return out


def risk(x: jax.Array, objective: str) -> jax.Array:
    """A risk measure of per-run values ``x`` (shape ``(N,)``), differentiable almost everywhere.

    Args:
        x: the values (e.g. attitude errors, rad).
        objective: ``"p95"``, ``"cvar95"`` or ``"mean"`` (:data:`OBJECTIVES`).

    Returns:
        A scalar in the unit of ``x``. The gradient reaches the runs the measure depends on (the
        two neighbours of the 95th percentile, the worst ``ceil(0.05 N)`` runs, or all).
    """
    if objective == "mean":
        return jnp.mean(x)
    s = jnp.sort(x)
    n = s.shape[0]
    if objective == "cvar95":
        k = max(1, math.ceil(0.05 * n))
        return jnp.mean(s[n - k :])
    if objective == "p95":
        pos = 0.95 * (n - 1)
        lo = int(np.floor(pos))
        hi = min(lo + 1, n - 1)
        return s[lo] + (pos - lo) * (s[hi] - s[lo])
    raise ConfigError("objective", objective, "one of " + ", ".join(OBJECTIVES))
