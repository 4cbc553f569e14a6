"""Batched execution: summary metrics, compiled vmapped chunks and their results.

:func:`compute_chunk` runs one chunk of a study (a pure function of its arguments, the unit of
work of :func:`~morphquad.montecarlo.study.run_study` and :mod:`morphquad.distributed`);
:func:`simulate_batch` runs a whole study in memory and returns a :class:`BatchResult`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Literal, cast

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..config.validators import check_int
from ..errors import ConfigError, ExitStatus
from ..frames import wrap_angle
from ..scalarize import jit_with_barriers, scan_scalarized
from ..sim import AbstractAccumulator, Scenario, SimLog, SimModel, build_model, run_model
from .vary import (
    VaryLike,
    VarySpec,
    _draw_runs,
    _model_where,
    _observer_config,
    _observer_wheres,
    _Plan,
    _plan,
    _vary_dict,
    parse_vary,
    run_seed,
    scenario_for_run,
    validate_draws,
)

__all__ = [
    "METRICS",
    "BatchResult",
    "SummaryAccumulator",
    "batch_run",
    "compute_chunk",
    "metrics_from_logs",
    "simulate_batch",
    "summary_statistics",
]

SCALARIZE_MIN_RUNS = 64
SCALARIZE_MIN_DRONE_STEPS = 20_000_000
"""A study runs scalarised (:mod:`morphquad.scalarize`) when its chunks hold at least
``SCALARIZE_MIN_RUNS`` runs and it simulates at least ``SCALARIZE_MIN_DRONE_STEPS`` drone-steps
in all: measured on the 2-core CPU, the scalarised batch runs 1.4x faster (1.06 vs 0.78 million
drone-steps/s, N = 1000) but compiles in 16 s instead of 9 s, which it earns back from about
2e7 drone-steps (docs/decisions.md, benchmarks/README.md)."""

METRICS = ("pos_rmse", "pos_peak", "att_rmse", "est_rms", "sat_time")
"""Names of the summary metrics (see :mod:`morphquad.montecarlo` for units and definitions)."""

# --------------------------------------------------------------------------------------------
# Batched execution


class SummaryAccumulator(AbstractAccumulator):
    """Running sums of the summary metrics (see :mod:`morphquad.montecarlo`)."""

    def init(self, model: SimModel) -> dict[str, jax.Array]:
        """Zero running sums of the summary metrics (see :meth:`update`)."""
        z = jnp.zeros((), float)
        return {"n": z, "pos2": z, "pos2_max": z, "att2": z, "est2": z, "sat": z}

    def update(self, state: dict[str, jax.Array], log: SimLog, alive: jax.Array) -> Any:
        """Add one sample of every run still alive.

        Args:
            state: the running sums of :meth:`init`.
            log: the sample's log (positions m, angles rad, disturbances rad/s^2).
            alive: whether the run had not ended before this sample, bool.

        Returns:
            The updated sums.
        """
        w = alive.astype(float)
        pos2 = jnp.sum((log.pos_w - log.pos_ref) ** 2)
        att2 = jnp.sum(wrap_angle(log.euler - log.attitude_sp) ** 2)
        est2 = jnp.sum((log.est_f - log.f_true - log.d_ext) ** 2)
        sat = jnp.any(log.saturated).astype(float)
        return {
            "n": state["n"] + w,
            "pos2": state["pos2"] + w * pos2,
            "pos2_max": jnp.where(alive, jnp.maximum(state["pos2_max"], pos2), state["pos2_max"]),
            "att2": state["att2"] + w * att2,
            "est2": state["est2"] + w * est2,
            "sat": state["sat"] + w * sat,
        }


def _finish(acc: Mapping[str, Any], dt: float) -> dict[str, np.ndarray]:
    n = np.asarray(acc["n"], np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        inv = np.where(n > 0, 1.0 / np.maximum(n, 1.0), np.nan)
        return {
            "pos_rmse": np.sqrt(np.asarray(acc["pos2"]) * inv),
            "pos_peak": np.sqrt(np.asarray(acc["pos2_max"])) + 0.0 * inv,
            "att_rmse": np.sqrt(np.asarray(acc["att2"]) * inv),
            "est_rms": np.sqrt(np.asarray(acc["est2"]) * inv),
            "sat_time": np.asarray(acc["sat"]) * dt,
        }


def metrics_from_logs(logs: Mapping[str, np.ndarray], step_end: int, dt: float) -> dict[str, float]:
    """The summary metrics of one run from its full log (time first), truncated at ``step_end``."""
    n = int(step_end)
    g = {k: np.asarray(v)[:n] for k, v in logs.items()}
    pos2 = np.sum((g["pos_w"] - g["pos_ref"]) ** 2, -1)
    att = np.mod(g["euler"] - g["attitude_sp"] + np.pi, 2 * np.pi) - np.pi
    acc = {
        "n": n,
        "pos2": pos2.sum(),
        "pos2_max": pos2.max() if n else 0.0,
        "att2": np.sum(att**2),
        "est2": np.sum((g["est_f"] - g["f_true"] - g["d_ext"]) ** 2),
        "sat": np.sum(np.any(g["saturated"], -1)),
    }
    return {k: float(v) for k, v in _finish(acc, dt).items()}


def _wheres(plan: _Plan, model: SimModel) -> list[Callable[[SimModel], Any]]:
    out: list[Callable[..., Any]] = []
    for s, p in zip(plan.specs, plan.params, strict=True):
        if p.root == "controller":
            for w in _observer_wheres(s, p, model):
                n = len(jax.tree_util.tree_leaves(w(model)))
                out.extend(lambda m, w=w, j=j: jax.tree_util.tree_leaves(w(m))[j] for j in range(n))
        else:
            out.append(_model_where(p))
    return out


def _run_batched_impl(
    base: SimModel,
    leaves: tuple[jax.Array, ...],
    keys: jax.Array,
    plan_key: tuple[Any, ...],
    summary: bool,
    scalar: bool,
) -> Any:
    plan = _PLANS[plan_key]
    wheres = _wheres(plan, base)
    if any(p.root == "noise" for p in plan.params) and not base.noisy:
        base = dataclasses.replace(base, noisy=True)  # the study varies the sensor noise
    # runs vectorised one scalar at a time (morphquad.scalarize)
    scan = scan_scalarized if scalar else jax.lax.scan

    def one(lv: tuple[jax.Array, ...], key: jax.Array) -> Any:
        model = base
        if wheres:
            model = eqx.tree_at(lambda m: tuple(w(m) for w in wheres), base, replace=lv)
        return run_model(model, key, SummaryAccumulator() if summary else None, scan=scan)

    return jax.vmap(one)(leaves, keys)


_run_batched = jit_with_barriers(_run_batched_impl, fast_compile=True)
"""The compiled batch: XLA's older CPU fusion generator at LLVM -O1
(:data:`~morphquad.scalarize.FAST_COMPILE_OPTIONS`). Measured on 1000 runs of 1 s of
``hover``: XLA's compilation takes 42 % (array layout) and 45 % (scalarised) less processor
time than with :data:`~morphquad.scalarize.COMPILER_OPTIONS`, at the same run time;
tests/test_perf_equivalence.py checks that it gives the default pipeline's numbers."""


def _metrics_jax(acc: Mapping[str, jax.Array], dt: float) -> dict[str, jax.Array]:
    """:func:`_finish` in JAX (differentiable): NaN where no sample was accumulated."""
    n = acc["n"]
    inv = jnp.where(n > 0, 1.0 / jnp.maximum(n, 1.0), jnp.nan)
    return {
        "pos_rmse": jnp.sqrt(acc["pos2"] * inv),
        "pos_peak": jnp.sqrt(acc["pos2_max"]) + 0.0 * inv,
        "att_rmse": jnp.sqrt(acc["att2"] * inv),
        "est_rms": jnp.sqrt(acc["est2"] * inv),
        "sat_time": acc["sat"] * dt,
    }


def batch_run(
    model: SimModel,
    where: Callable[[SimModel], Any],
    values: Any,
    keys: jax.Array,
    *,
    layout: Layout = "array",
) -> tuple[dict[str, jax.Array], jax.Array, jax.Array]:
    """Summary metrics of a batch of runs of one model: differentiable, for gradient studies.

    Run ``i`` is ``model`` with the leaves selected by ``where`` (as in
    :func:`equinox.tree_at`) replaced by ``values[i]``, and sensor noise and turbulence from
    ``keys[i]``. The batch is ``jax.vmap`` of :func:`~morphquad.sim.run_model`, with the
    metrics accumulated inside the time loop; no numpy, no host callback, so ``jax.grad`` /
    ``jax.jvp`` / ``jax.jit`` apply to it, with respect to ``values`` (e.g. a body mass and a
    controller gain) or to ``model``'s array leaves. The scalarised layout gives the same
    values and derivatives as the array one, to rounding.

    Args:
        model: the nominal :class:`~morphquad.sim.SimModel` (:func:`~morphquad.sim.build_model`).
        where: ``model -> leaf`` or a tuple of leaves to vary.
        values: what ``where`` returns, each leaf with a leading run axis, shape ``(N, ...)``.
        keys: ``jax.random`` keys, shape ``(N, 2)`` (e.g. ``jax.vmap(jax.random.PRNGKey)``).
        layout: ``"array"`` (plain ``vmap``), ``"scalar"`` (:mod:`morphquad.scalarize`) or
            ``"auto"`` (the rule of :data:`Layout` with one chunk of ``N`` runs).

    Returns:
        ``(metrics, status, step_end)``: :data:`METRICS` name -> ``(N,)`` array (units as in
        :mod:`morphquad.montecarlo`; NaN for a run that ended at its first sample), the
        :class:`~morphquad.errors.ExitStatus` codes and the end samples, shape ``(N,)``.
    """
    n_runs = int(np.shape(keys)[0])
    if layout not in ("auto", "scalar", "array"):
        raise ConfigError("layout", layout, "'auto', 'scalar' or 'array'")
    scalar = layout == "scalar" or (
        layout == "auto" and _auto_scalar(model.n_steps, n_runs, n_runs)
    )
    scan = scan_scalarized if scalar else jax.lax.scan

    def one(v: Any, key: jax.Array) -> Any:
        acc, status, step_end = run_model(
            eqx.tree_at(where, model, replace=v), key, SummaryAccumulator(), scan=scan
        )
        return _metrics_jax(acc, model.dt), status, step_end

    return cast("tuple[dict[str, jax.Array], jax.Array, jax.Array]", jax.vmap(one)(values, keys))


_PLANS: dict[tuple[Any, ...], _Plan] = {}
"""Resolved plans by a hashable key (specs and resolved paths), for the compiled function."""


def _plan_key(plan: _Plan) -> tuple[Any, ...]:
    key = (plan.specs, tuple((p.root, p.steps) for p in plan.params))
    _PLANS.setdefault(key, plan)
    return key


def _chunk_inputs(
    scenario: Scenario, base: SimModel, plan: _Plan, seed: int, indices: np.ndarray
) -> tuple[tuple[np.ndarray, ...], dict[str, np.ndarray], np.ndarray, list[ConfigError | None]]:
    """Stacked leaves (run axis first), the drawn values, the run seeds and each run's fault.

    An invalid run's leaves hold the nominal values (the run is not simulated with its draw).
    """
    draws = _draw_runs(plan, seed, [int(i) for i in indices]) if plan.specs else []
    seeds: np.ndarray = np.array([run_seed(seed, int(i)) for i in indices], np.uint32)
    params = {s.path: d for s, d in zip(plan.specs, draws, strict=True)}
    errors: list[ConfigError | None] = [None] * len(indices)
    if plan.specs:
        errors = validate_draws(scenario, plan.specs, draws)
    bad = np.array([e is not None for e in errors], bool)
    leaves: list[np.ndarray] = []
    for k, (s, p) in enumerate(zip(plan.specs, plan.params, strict=True)):
        d = np.where(bad.reshape((-1,) + (1,) * (draws[k].ndim - 1)), plan.bases[k], draws[k])
        if p.root == "controller":
            wheres = _observer_wheres(s, p, base)
            cfg = _observer_config(scenario, p)
            per_run = []
            for w_j in d:
                w = float(w_j)
                per_run.append(
                    [
                        jax.tree_util.tree_leaves(
                            where(base).with_bandwidth(
                                w, cfg.gains_at(w), allow_unstable=cfg.allow_unstable
                            )
                        )
                        for where in wheres
                    ]
                )
            for j in range(len(wheres)):
                for q in range(len(per_run[0][j])):
                    leaves.append(np.stack([np.asarray(r[j][q]) for r in per_run]))
        else:
            dtype = np.asarray(_model_where(p)(base)).dtype
            leaves.append(d.astype(dtype))
    return tuple(leaves), params, seeds, errors


def _chunk_layout(
    n_runs: int, chunk_size: int | None, summary_only: bool, seed: int = 0
) -> tuple[int, int]:
    if isinstance(n_runs, bool) or not isinstance(n_runs, int | np.integer) or n_runs < 1:
        raise ConfigError("n_runs", n_runs, "an integer >= 1")
    check_int(seed, "seed", 0)  # the rule of a scenario file's seed
    if chunk_size is None:
        chunk_size = min(int(n_runs), 1024 if summary_only else 16)
    if (
        isinstance(chunk_size, bool)
        or not isinstance(chunk_size, int | np.integer)
        or chunk_size < 1
    ):
        raise ConfigError("chunk_size", chunk_size, "an integer >= 1 (runs per compiled call)")
    return int(chunk_size), math.ceil(int(n_runs) / int(chunk_size))


Layout = Literal["auto", "scalar", "array"]
"""How a batch is compiled: ``"scalar"`` (:mod:`morphquad.scalarize`, faster per step, slower
to compile), ``"array"`` (plain ``vmap``) or ``"auto"``: scalar on the CPU back end from
``SCALARIZE_MIN_DRONE_STEPS`` drone-steps in chunks of at least ``SCALARIZE_MIN_RUNS`` runs,
array elsewhere (the thresholds were measured on a CPU; on a GPU the layout is left to XLA).
Results, and their derivatives, agree to rounding."""


def _scalarized(scenario: Scenario, n_runs: int, chunk_size: int, layout: str = "auto") -> bool:
    if layout not in ("auto", "scalar", "array"):
        raise ConfigError(
            "layout", layout, "'auto', 'scalar' or 'array'", "leave it 'auto' unless you time it"
        )
    if layout != "auto":
        return layout == "scalar"
    return _auto_scalar(scenario.n_steps, n_runs, chunk_size)


def _auto_scalar(n_steps: int, n_runs: int, chunk_size: int) -> bool:
    if jax.default_backend() != "cpu":  # tuned on a CPU; a GPU gets the plain layout
        return False
    return chunk_size >= SCALARIZE_MIN_RUNS and n_runs * n_steps >= SCALARIZE_MIN_DRONE_STEPS


def compute_chunk(
    scenario: Scenario,
    n_runs: int,
    chunk_index: int,
    chunk_size: int,
    *,
    seed: int = 0,
    vary: VaryLike = None,
    summary_only: bool = True,
    layout: Layout = "auto",
) -> dict[str, Any]:
    """Runs ``[chunk_index * chunk_size, ...)`` of a study: a pure function of its arguments.

    Every chunk has ``chunk_size`` lanes (the last one is padded by repeating its last run and
    truncated), so one compiled function serves the whole study.

    ``vary`` may be parsed specs (:func:`parse_vary`) or the strings. A run whose draw fails a
    validator has status ``INVALID_PARAMETERS``, ``step_end`` 0 and NaN metrics (its lane ran
    with the nominal values).

    Returns:
        ``{"index", "seed", "status", "step_end", "metrics", "params", "logs"}`` (numpy
        arrays with the run axis first; ``logs`` only when ``summary_only`` is False).
    """
    check_int(seed, "seed", 0)
    plan = _plan(scenario, vary)
    start = int(chunk_index) * int(chunk_size)
    stop = min(start + int(chunk_size), int(n_runs))
    if not 0 <= start < stop:
        raise ConfigError("chunk_index", chunk_index, f"a chunk of a study of {n_runs} runs")
    idx = np.arange(start, stop)
    padded = np.concatenate([idx, np.full(int(chunk_size) - idx.size, idx[-1])])
    base = build_model(scenario)
    leaves, params, seeds, errors = _chunk_inputs(scenario, base, plan, seed, padded)
    keys = jax.vmap(jax.random.PRNGKey)(jnp.asarray(seeds))
    out, status, step_end = _run_batched(
        base,
        tuple(jnp.asarray(x) for x in leaves),
        keys,
        _plan_key(plan),
        summary_only,
        _scalarized(scenario, int(n_runs), int(chunk_size), layout),
    )
    out = jax.device_get(out)
    n = idx.size
    status = np.asarray(status)[:n].astype(np.int64)
    step_end = np.asarray(step_end)[:n].astype(np.int64)
    res: dict[str, Any] = {
        "index": idx,
        "seed": seeds[:n].astype(np.int64),
        "status": status,
        "step_end": step_end,
        "params": {k: v[:n] for k, v in params.items()},
    }
    if summary_only:
        res["metrics"] = {k: v[:n] for k, v in _finish(out, scenario.dt).items()}
        res["logs"] = None
    else:
        logs = {k: np.asarray(v)[:n] for k, v in out.to_dict().items()}
        per = [
            metrics_from_logs({k: v[j] for k, v in logs.items()}, step_end[j], scenario.dt)
            for j in range(n)
        ]
        res["metrics"] = {m: np.array([p[m] for p in per]) for m in METRICS}
        res["logs"] = logs
    bad = np.array([e is not None for e in errors[:n]], bool)
    if bad.any():
        res["status"] = np.where(bad, ExitStatus.INVALID_PARAMETERS.code, status)
        res["step_end"] = np.where(bad, 0, step_end)
        res["metrics"] = {k: np.where(bad, np.nan, v) for k, v in res["metrics"].items()}
    return res


# --------------------------------------------------------------------------------------------
# Results


def summary_statistics(
    metrics: Mapping[str, np.ndarray],
    status: np.ndarray,
    thresholds: Mapping[str, float] | None = None,
) -> dict[str, dict[str, float]]:
    """Statistics of each metric over the successful runs, and failure rates.

    Args:
        metrics: metric name -> values, shape (N,).
        status: :class:`ExitStatus` codes, shape (N,).
        thresholds: optional metric name -> limit; a run whose metric exceeds it counts as a
            failure of that metric.

    Returns:
        Per metric: ``mean``, ``std``, ``min``, ``p5``, ``p50``, ``p95``, ``max`` (over the
        successful runs with a finite value; NaN if none), ``n`` (how many) and ``failure_rate``:
        the fraction of the simulated runs that did not succeed, have a non-finite value or
        exceed the threshold. Key ``"_all"``: ``runs`` (all), ``invalid`` (runs whose drawn
        parameters failed a validator: not simulated, left out of everything else), ``failed``
        (simulated runs that did not succeed) and ``failure_rate`` (``failed`` over the
        simulated runs).
    """
    status = np.asarray(status)
    ok = status == ExitStatus.SUCCESS.code
    invalid = status == ExitStatus.INVALID_PARAMETERS.code
    total = max(int(np.sum(~invalid)), 1)
    failed = ~ok & ~invalid
    out: dict[str, dict[str, float]] = {
        "_all": {
            "runs": float(status.size),
            "invalid": float(np.sum(invalid)),
            "failed": float(np.sum(failed)),
            "failure_rate": float(np.sum(failed)) / total,
        }
    }
    for name, vals in metrics.items():
        v = np.asarray(vals, np.float64)
        good = ok & np.isfinite(v)
        sel = v[good]
        fail = ~good & ~invalid
        if thresholds and name in thresholds:
            fail = fail | ((v > thresholds[name]) & ~invalid)
        stats: dict[str, float] = {
            "n": float(sel.size),
            "failure_rate": float(np.sum(fail)) / total,
        }
        if sel.size:
            p5, p50, p95 = np.percentile(sel, [5, 50, 95])
            stats.update(
                mean=float(sel.mean()),
                std=float(sel.std()),
                min=float(sel.min()),
                p5=float(p5),
                p50=float(p50),
                p95=float(p95),
                max=float(sel.max()),
            )
        else:
            stats.update({k: math.nan for k in ("mean", "std", "min", "p5", "p50", "p95", "max")})
        out[name] = stats
    return out


@dataclasses.dataclass
class BatchResult:
    """Result of :func:`simulate_batch` or :func:`run_study`.

    Attributes:
        scenario: the nominal scenario.
        seed: the study seed; vary: the vary specification (path -> distribution).
        run_seed: seed of each run, shape (N,).
        status: :class:`ExitStatus` code of each run, shape (N,).
        step_end: sample where each run ended, shape (N,).
        metrics: metric name -> values, shape (N,) (see :data:`METRICS`).
        params: vary path -> drawn values, shape (N, ...).
        logs: full time series (name -> (N, T, ...)) unless ``summary_only``; samples after a
            run's ``step_end`` are frozen and not part of the run.
    """

    scenario: Scenario
    seed: int
    vary: dict[str, str]
    run_seed: np.ndarray
    status: np.ndarray
    step_end: np.ndarray
    metrics: dict[str, np.ndarray]
    params: dict[str, np.ndarray]
    logs: dict[str, np.ndarray] | None = None

    @property
    def n_runs(self) -> int:
        """The number of runs."""
        return int(self.status.size)

    @property
    def statuses(self) -> list[ExitStatus]:
        """Statuses as :class:`ExitStatus` members."""
        return [ExitStatus.from_code(int(c)) for c in self.status]

    @property
    def ok(self) -> np.ndarray:
        """Mask of the runs that completed their duration."""
        return cast("np.ndarray", self.status == ExitStatus.SUCCESS.code)

    @property
    def invalid(self) -> np.ndarray:
        """Mask of the runs whose drawn parameters failed a validator (not simulated)."""
        return cast("np.ndarray", self.status == ExitStatus.INVALID_PARAMETERS.code)

    @property
    def failure_rate(self) -> float:
        """Fraction of the simulated (valid) runs that did not succeed."""
        valid = ~self.invalid
        return float(np.sum(~self.ok & valid)) / max(int(np.sum(valid)), 1)

    def summary(self, thresholds: Mapping[str, float] | None = None) -> dict[str, dict[str, float]]:
        """See :func:`summary_statistics`."""
        return summary_statistics(self.metrics, self.status, thresholds)

    def to_dataframe(self) -> Any:
        """One row per run: seed, status, step_end, metrics and drawn parameters (pandas)."""
        import pandas as pd

        cols: dict[str, Any] = {
            "run_seed": self.run_seed,
            "status": [s.name for s in self.statuses],
            "step_end": self.step_end,
        }
        cols.update(self.metrics)
        for k, v in self.params.items():
            v = np.asarray(v).reshape(self.n_runs, -1)
            for j in range(v.shape[1]):
                cols[k if v.shape[1] == 1 else f"{k}[{j}]"] = v[:, j]
        return pd.DataFrame(cols, index=pd.RangeIndex(self.n_runs, name="run"))

    def run(self, index: int) -> Any:
        """Run ``index`` as a :class:`~morphquad.results.SimResult` (needs the full logs)."""
        from ..results import SimResult

        if self.logs is None:
            raise ConfigError(
                "logs",
                None,
                "a batch run with summary_only=False",
                "or rerun it alone: simulate(scenario_for_run(scenario, index, seed, vary))",
            )
        sc = scenario_for_run(self.scenario, index, self.seed, self.vary)
        logs = {k: v[index] for k, v in self.logs.items()}
        return SimResult.from_logs(sc, logs, int(self.status[index]), int(self.step_end[index]))


def _merge(
    scenario: Scenario, seed: int, specs: Sequence[VarySpec], chunks: Sequence[Mapping[str, Any]]
) -> BatchResult:
    chunks = sorted(chunks, key=lambda c: int(c["index"][0]))

    def join(arrays: list[Any], dtype: Any) -> np.ndarray:  # no chunk yet: an empty result
        return np.concatenate(arrays) if arrays else np.zeros(0, dtype)

    cat = lambda key: join([np.asarray(c[key]) for c in chunks], np.int64)  # noqa: E731
    metrics = {m: join([c["metrics"][m] for c in chunks], np.float64) for m in METRICS}
    params = {s.path: join([c["params"][s.path] for c in chunks], np.float64) for s in specs}
    logs = None
    if chunks and chunks[0].get("logs") is not None:
        logs = {k: np.concatenate([c["logs"][k] for c in chunks]) for k in chunks[0]["logs"]}
    return BatchResult(
        scenario=scenario,
        seed=int(seed),
        vary=_vary_dict(specs),
        run_seed=cat("seed"),
        status=cat("status"),
        step_end=cat("step_end"),
        metrics=metrics,
        params=params,
        logs=logs,
    )


def simulate_batch(
    scenario: Scenario,
    n_runs: int,
    *,
    seed: int = 0,
    vary: VaryLike = None,
    summary_only: bool = False,
    chunk_size: int | None = None,
    layout: Layout = "auto",
) -> BatchResult:
    """Simulate ``n_runs`` variations of a scenario in compiled, vmapped chunks.

    Args:
        scenario: the nominal scenario.
        n_runs: number of runs.
        seed: study seed; run ``i`` uses ``run_seed(seed, i)`` (:mod:`morphquad.montecarlo`).
        vary: parameter path -> distribution (:mod:`morphquad.montecarlo`), ``"path=dist"``
            strings, or the :class:`~morphquad.montecarlo.vary.VarySpec` of :func:`parse_vary`
            (parsed once; the paths are checked against :func:`list_vary_paths`). Each run's
            draw passes the validators of a scenario file; a run that fails is reported as
            ``INVALID_PARAMETERS`` and left out of the statistics.
        summary_only: keep only the metrics (accumulated inside the scan: memory independent of
            the duration) instead of the full time series.
        chunk_size: runs per compiled call (default 1024 with ``summary_only``, else 16); memory
            grows with it.
        layout: ``"auto"``, ``"scalar"`` or ``"array"`` (see :data:`Layout`).

    Returns:
        :class:`BatchResult`; diverging runs carry their status, the others are unaffected.
    """
    specs = parse_vary(vary)
    size, n_chunks = _chunk_layout(n_runs, chunk_size, summary_only, seed)
    _scalarized(scenario, int(n_runs), size, layout)  # checks ``layout`` before any work
    chunks = [
        compute_chunk(
            scenario,
            int(n_runs),
            c,
            size,
            seed=seed,
            vary=specs,
            summary_only=summary_only,
            layout=layout,
        )
        for c in range(n_chunks)
    ]
    return _merge(scenario, seed, specs, chunks)
