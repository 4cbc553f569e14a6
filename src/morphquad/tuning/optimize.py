"""``tune``: a global exploration, then projected Adam from the best few, and its evaluation.

The optimiser's variable is ``z = log(values)``; the bounds are a box in ``z`` and projection
is clipping. With ``method="global"`` (the default) a randomly shifted Halton sequence over the
box (plus the start) is simulated first, each point checked by the same loop constraints;
projected Adam then refines the best ``starts`` distinct feasible points, and the best result
wins. ``method="local"`` refines the start only. Every simulation (exploration, line search,
gradients) is counted. Each iteration takes the Adam direction (Kingma and Ba, ICLR 2015), shortened
until the candidate (1) lowers the training objective, (2) keeps every training run
successful, and (3) meets the loop constraints of :func:`~morphquad.tuning.design.design_figures`
(minimum disk margin over the envelope, maximum noise-to-control gain, all loops stable); the
observer bandwidth's upper bound keeps its discretisation stable. A hand-written Adam (a dozen
lines) rather than optax: the line search needs the step before it is taken, and the core
install gains no dependency.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..config.validators import POSITIVE, check_int, check_number
from ..errors import ConfigError
from ..scenario import load_scenario
from ..sim import Scenario
from .design import DesignFigures, design_figures
from .objective import OBJECTIVES, RunSet, build_run_set, risk, run_metrics
from .params import TuneParam, design_scenario, parse_params

__all__ = [
    "METHODS",
    "SearchProblem",
    "SearchRules",
    "TuneResult",
    "evaluate",
    "halton",
    "objective_and_gradient",
    "search",
    "tune",
]

METHODS = ("global", "local")
"""Search methods of :func:`tune`: exploration + multi-start refinement, or the start only."""

WEIGHTS = ("saturation", "effort", "noise")
"""Penalty weights: ``saturation`` (rad per N m of RMS torque shortfall), ``effort`` (rad per
N m of RMS commanded torque), ``noise`` (rad per unit of the noise-to-control gain relative to
the start design's)."""


def _penalised(
    runs: RunSet, params: tuple[TuneParam, ...], z: jax.Array, objective: str, w: tuple[float, ...]
) -> tuple[jax.Array, dict[str, jax.Array]]:
    met = run_metrics(runs, params, jnp.exp(z))
    value = risk(met["att_err"], objective)
    value = value + w[0] * jnp.mean(met["shortfall"]) + w[1] * jnp.mean(met["effort"])
    return value, met


@eqx.filter_jit
def _reverse(
    runs: RunSet, params: tuple[TuneParam, ...], z: jax.Array, objective: str, w: Any
) -> Any:
    return jax.value_and_grad(_penalised, argnums=2, has_aux=True)(runs, params, z, objective, w)


@eqx.filter_jit
def _value(
    runs: RunSet, params: tuple[TuneParam, ...], z: jax.Array, objective: str, w: Any
) -> Any:
    return _penalised(runs, params, z, objective, w)


@eqx.filter_jit
def _forward(
    runs: RunSet, params: tuple[TuneParam, ...], z: jax.Array, objective: str, w: Any
) -> Any:
    def f(zz: jax.Array) -> Any:
        value, met = _penalised(runs, params, zz, objective, w)
        return value, (value, met)

    grad, (value, met) = jax.jacfwd(f, has_aux=True)(z)
    return (value, met), grad


@eqx.filter_jit
def _metrics_at(runs: RunSet, params: tuple[TuneParam, ...], values: jax.Array) -> Any:
    return run_metrics(runs, params, values)


def objective_and_gradient(
    runs: RunSet,
    params: Sequence[TuneParam],
    log_values: Any,
    objective: str = "cvar95",
    weights: Mapping[str, float] | None = None,
    mode: str = "reverse",
) -> tuple[float, np.ndarray, dict[str, np.ndarray]]:
    """The simulated part of the objective and its gradient with respect to ``log(values)``.

    Args:
        runs: the training set (:func:`~morphquad.tuning.objective.build_run_set`).
        params: the tuned parameters.
        log_values: ``log`` of the values, shape ``(len(params),)``.
        objective: a risk measure of :data:`~morphquad.tuning.objective.OBJECTIVES`.
        weights: ``saturation`` and ``effort`` weights (the ``noise`` penalty is not simulated).
        mode: ``"reverse"`` (``jax.value_and_grad`` through the whole run) or ``"forward"``
            (``jax.jacfwd``: one tangent per parameter).

    Returns:
        ``(value, gradient, per-run metrics)``; value in rad, gradient ``(len(params),)``.
    """
    w = _weights(weights)
    fn = {"reverse": _reverse, "forward": _forward}.get(mode)
    if fn is None:
        raise ConfigError("gradient", mode, "'reverse' or 'forward'")
    z = jnp.asarray(log_values, float)
    (value, met), grad = fn(runs, tuple(params), z, _objective(objective), (w[0], w[1]))
    return float(value), np.asarray(grad, float), {k: np.asarray(v) for k, v in met.items()}


def _objective(objective: object) -> str:
    if objective not in OBJECTIVES:
        raise ConfigError("objective", objective, "one of " + ", ".join(OBJECTIVES))
    return str(objective)


def _weights(weights: Mapping[str, float] | None) -> tuple[float, float, float]:
    weights = dict(weights or {})
    for k in weights:
        if k not in WEIGHTS:
            raise ConfigError("weights", k, "one of " + ", ".join(WEIGHTS))
    out = []
    for k in WEIGHTS:
        v = weights.get(k, 0.0)
        out.append(0.0 if v == 0 else check_number(v, f"weights[{k!r}]", POSITIVE))
    return out[0], out[1], out[2]


# ------------------------------------------------------------------------------ the result


def _stats(met: Mapping[str, np.ndarray]) -> dict[str, float]:
    att = np.asarray(met["att_err"], float)
    k = max(1, int(np.ceil(0.05 * att.size)))
    return {
        "p95_att_err": float(np.percentile(att, 95)),
        "cvar95_att_err": float(np.mean(np.sort(att)[-k:])),
        "mean_att_err": float(np.mean(att)),
        "max_att_err": float(np.max(att)),
        "mean_sat_time": float(np.mean(met["sat_time"])),
        "mean_effort": float(np.mean(met["effort"])),
        "failures": int(np.sum(np.asarray(met["ok"]) < 0.5)),
    }


def evaluate(
    runs: RunSet, params: Sequence[TuneParam], values: Sequence[float]
) -> dict[str, float]:
    """Statistics of a design over a run set (rad, s, N m; the same random numbers for any design).

    Returns:
        ``p95_att_err``, ``cvar95_att_err``, ``mean_att_err``, ``max_att_err`` (rad),
        ``mean_sat_time`` (s), ``mean_effort`` (N m) and ``failures`` (runs that did not succeed).
    """
    met = _metrics_at(runs, tuple(params), jnp.asarray(values, float))
    return _stats({k: np.asarray(v) for k, v in met.items()})


@dataclasses.dataclass
class TuneResult:
    """What :func:`tune` found and how it was evaluated.

    Attributes:
        scenario: the tuned design (:func:`~morphquad.tuning.params.design_scenario`).
        params: the tuned parameters (paths, bounds, start values).
        start, tuned: the values (units of the paths).
        objective: the risk measure; history: one dict per iteration (``iteration``,
            ``values``, ``objective``, ``accepted``, ``step_scale``, ``disk_margin``,
            ``noise_gain``, ``seconds``).
        train_start, train_tuned: training objective (rad, penalties included).
        test_start, test_tuned: held-out statistics (:func:`evaluate`) on the same runs.
        figures_start, figures_tuned: envelope loop figures (:class:`DesignFigures`).
        evaluations: gradient evaluations; forward_evaluations: forward-only simulations of
            the training set (exploration, shortened steps); seconds: wall time of the search.
        method: the search method (:data:`METHODS`).
        source: the scenario file or name tuned (for :meth:`write_scenario`), if any.
        train_seed, test_seed, n_train, n_test, vary: the Monte-Carlo sets.
    """

    scenario: Scenario
    params: tuple[TuneParam, ...]
    start: tuple[float, ...]
    tuned: tuple[float, ...]
    objective: str
    history: list[dict[str, Any]]
    train_start: float
    train_tuned: float
    test_start: dict[str, float]
    test_tuned: dict[str, float]
    figures_start: DesignFigures
    figures_tuned: DesignFigures
    evaluations: int
    seconds: float
    source: str | None
    train_seed: int
    test_seed: int
    n_train: int
    n_test: int
    vary: dict[str, str]
    forward_evaluations: int = 0
    method: str = "global"

    @property
    def improvement(self) -> float:
        """Held-out p95 attitude error of the start over the tuned design's."""
        return self.test_start["p95_att_err"] / max(self.test_tuned["p95_att_err"], 1e-300)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "params": [
                {**dataclasses.asdict(p), "unit": p.unit, "start": s, "tuned": t}
                for p, s, t in zip(self.params, self.start, self.tuned, strict=True)
            ],
            "objective": self.objective,
            "train": {
                "start": self.train_start,
                "tuned": self.train_tuned,
                "runs": self.n_train,
                "seed": self.train_seed,
            },
            "test": {
                "start": self.test_start,
                "tuned": self.test_tuned,
                "runs": self.n_test,
                "seed": self.test_seed,
            },
            "figures": {
                "start": dataclasses.asdict(self.figures_start),
                "tuned": dataclasses.asdict(self.figures_tuned),
            },
            "improvement_p95": self.improvement,
            "evaluations": self.evaluations,
            "forward_evaluations": self.forward_evaluations,
            "method": self.method,
            "seconds": self.seconds,
            "vary": self.vary,
            "history": self.history,
        }

    def table(self) -> str:
        """A plain-text table: each value, and the held-out figures of start and tuned."""
        rows = [f"{'parameter':<40} {'start':>10} {'tuned':>10}"]
        for p, s, t in zip(self.params, self.start, self.tuned, strict=True):
            rows.append(f"{p.path + ' (' + p.unit + ')':<40} {s:>10.4g} {t:>10.4g}")
        a, b = self.test_start, self.test_tuned
        for key in ("p95_att_err", "cvar95_att_err", "mean_att_err", "mean_sat_time", "failures"):
            rows.append(f"{'held-out ' + key:<40} {a[key]:>10.4g} {b[key]:>10.4g}")
        fs, ft = self.figures_start, self.figures_tuned
        rows.append(f"{'min disk margin':<40} {fs.disk_margin:>10.4g} {ft.disk_margin:>10.4g}")
        rows.append(
            f"{'max noise-to-control (1/s^2)':<40} {fs.noise_gain:>10.4g} {ft.noise_gain:>10.4g}"
        )
        return "\n".join(rows)

    def write_scenario(self, path: str | Path, name: str | None = None) -> Path:
        """Write the tuned design as a scenario file (see :func:`~morphquad.tuning.write_scenario`)."""
        from .write import write_scenario

        if self.source is None:
            raise ConfigError(
                "source",
                None,
                "a tune() of a scenario file or a built-in scenario name",
                "pass the scenario's path or name to tune() to write the design",
            )
        return write_scenario(self.source, self.params, self.tuned, path, name=name)


# ------------------------------------------------------------------------------ the search


@dataclasses.dataclass
class _Problem:
    """Everything one iterate's evaluation needs (internal)."""

    scenario: Scenario
    params: tuple[TuneParam, ...]
    runs: RunSet
    objective: str
    weights: tuple[float, float, float]
    mode: str
    shapes: np.ndarray
    min_disk_margin: float
    max_noise_gain: float
    noise_start: float
    evaluations: int = 0
    forward_evaluations: int = 0

    def figures(self, z: np.ndarray) -> DesignFigures:
        return design_figures(self.scenario, self.params, np.exp(z), shapes=self.shapes)

    def feasible(self, fig: DesignFigures) -> bool:
        return (
            fig.stable
            and fig.disk_margin >= self.min_disk_margin
            and fig.noise_gain <= self.max_noise_gain
        )

    def noise_term(self, z: np.ndarray, fig: DesignFigures) -> tuple[float, np.ndarray]:
        """Weighted noise penalty and its central-difference gradient in ``z`` (step 1e-4)."""
        w = self.weights[2]
        if w == 0:
            return 0.0, np.zeros_like(z)
        h, grad = 1e-4, np.zeros_like(z)
        for i in range(z.size):
            e = np.zeros_like(z)
            e[i] = h
            hi, lo = self.figures(z + e).noise_gain, self.figures(z - e).noise_gain
            grad[i] = w * (hi - lo) / (2 * h * self.noise_start)
        return w * fig.noise_gain / self.noise_start, grad

    def constraints(self, fig: DesignFigures) -> np.ndarray:
        """The constraints as ``c <= 0``: log ratios of each axis's figures to their bounds.

        One noise-gain and one disk-margin constraint per analysed axis (the axis's worst shape),
        not the worst over the axes: at equal gains the axes tie, and the minimum of tied
        figures is not differentiable (a forward difference of it sees only the axis that
        worsens, so a step that lowers another axis's margin looks free). A design that cannot
        be built has no per-axis figures and gets its overall ones.
        """
        dms = fig.axis_disk_margin or (fig.disk_margin,)
        noises = fig.axis_noise_gain or (fig.noise_gain,)
        c = []
        if np.isfinite(self.max_noise_gain):
            c += [np.log(max(n, 1e-300) / self.max_noise_gain) for n in noises]
        if self.min_disk_margin > 0:
            c += [np.log(self.min_disk_margin / max(d, 1e-300)) for d in dms]
        return np.asarray(c, float)

    def project(self, z: np.ndarray, step: np.ndarray, fig: DesignFigures) -> np.ndarray:
        """The step nearest to ``step`` that keeps the linearised near-active constraints.

        The constraints within 5 % of their bound (per axis, :meth:`constraints`) are
        linearised by forward differences in ``z`` (step 1e-3), and the step is projected
        exactly (a least-distance problem over every active set) onto ``c + J s <= -1e-3``:
        0.1 % inside.
        """
        c = self.constraints(fig)
        near = np.flatnonzero(c >= -0.05)
        if near.size == 0:
            return step
        h, jac = 1e-3, np.zeros((near.size, z.size))
        for i in range(z.size):
            e = np.zeros_like(z)
            e[i] = h
            ci = self.constraints(self.figures(z + e))
            jac[:, i] = (ci[near] - c[near]) / h if ci.size == c.size else np.inf
        if not np.all(np.isfinite(jac)):
            return np.zeros_like(step)  # a neighbour cannot be built: no linearisation
        return _least_distance(step, jac, -1e-3 - c[near])

    def evaluate(self, z: np.ndarray, fig: DesignFigures) -> tuple[float, np.ndarray, bool]:
        """Objective, gradient (in ``z``) and whether every training run succeeded."""
        self.evaluations += 1
        value, grad, met = objective_and_gradient(
            self.runs,
            self.params,
            z,
            self.objective,
            dict(zip(WEIGHTS[:2], self.weights[:2], strict=True)),
            self.mode,
        )
        nv, ng = self.noise_term(z, fig)
        ok = bool(np.all(met["ok"] > 0.5) and np.isfinite(value) and np.all(np.isfinite(grad)))
        return value + nv, grad + ng, ok

    def value(self, z: np.ndarray, fig: DesignFigures) -> tuple[float, bool]:
        """Objective only (one forward simulation of the training set) and the runs' success."""
        self.forward_evaluations += 1
        w = (self.weights[0], self.weights[1])
        value, met = _value(self.runs, self.params, jnp.asarray(z, float), self.objective, w)
        nv = self.weights[2] * fig.noise_gain / self.noise_start if self.weights[2] else 0.0
        ok = bool(np.all(np.asarray(met["ok"]) > 0.5) and np.isfinite(float(value)))
        return float(value) + nv, ok


def _least_distance(s0: np.ndarray, jac: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``argmin |s - s0|`` subject to ``jac @ s <= rhs`` (a few constraints: every active set)."""
    import itertools

    best, dist = None, np.inf
    k = rhs.size
    for r in range(k + 1):
        for act in itertools.combinations(range(k), r):
            s = s0.copy()
            if act:
                ja = jac[list(act)]
                try:
                    lam = np.linalg.solve(ja @ ja.T, ja @ s0 - rhs[list(act)])
                except np.linalg.LinAlgError:
                    continue
                if np.any(lam < 0):
                    continue
                s = s0 - ja.T @ lam
            if np.all(jac @ s <= rhs + 1e-12) and np.linalg.norm(s - s0) < dist:
                best, dist = s, float(np.linalg.norm(s - s0))
    return np.zeros_like(s0) if best is None else best


def _adam_direction(
    state: dict[str, Any], grad: np.ndarray, lr: float, b1: float = 0.9, b2: float = 0.999
) -> np.ndarray:
    """One Adam step (the change of ``z``); ``state`` holds ``m``, ``v`` and ``t``."""
    state["t"] += 1
    state["m"] = b1 * state["m"] + (1 - b1) * grad
    state["v"] = b2 * state["v"] + (1 - b2) * grad**2
    mhat = state["m"] / (1 - b1 ** state["t"])
    vhat = state["v"] / (1 - b2 ** state["t"])
    return np.asarray(-lr * mhat / (np.sqrt(vhat) + 1e-12))


@dataclasses.dataclass(frozen=True)
class SearchRules:
    """Step and stopping rules of the local search.

    Attributes:
        lr: Adam's step in ``z`` (log of the values).
        max_backtracks: halvings of a step before an iteration gives up (and halves ``lr``).
        tolerance: relative decrease of the objective below which an iteration is quiet.
        patience: quiet iterations in a row (no step, or less than ``tolerance``) that stop it.
    """

    lr: float = 0.1
    max_backtracks: int = 4
    tolerance: float = 1e-3
    patience: int = 2


class SearchProblem(Protocol):
    """What :func:`search` needs of a problem (``_Problem`` of :func:`tune`, or a test's).

    ``figures(z)`` returns what ``feasible``, ``project``, ``value`` and ``evaluate`` take;
    ``value`` is one forward simulation (objective, every run ok), ``evaluate`` one gradient
    (objective, gradient in ``z``, ok); both count themselves in ``forward_evaluations`` and
    ``evaluations``.
    """

    evaluations: int
    forward_evaluations: int

    def figures(self, z: np.ndarray) -> Any: ...  # noqa: D102

    def feasible(self, fig: Any) -> bool: ...  # noqa: D102

    def project(self, z: np.ndarray, step: np.ndarray, fig: Any) -> np.ndarray: ...  # noqa: D102

    def value(self, z: np.ndarray, fig: Any) -> tuple[float, bool]: ...  # noqa: D102

    def evaluate(self, z: np.ndarray, fig: Any) -> tuple[float, np.ndarray, bool]: ...  # noqa: D102


def _line_search(
    prob: SearchProblem,
    z: np.ndarray,
    f: float,
    step: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    max_backtracks: int,
) -> tuple[Any, list[dict[str, Any]]]:
    """The first feasible candidate along ``step`` (halved) that lowers ``f``, or None.

    The full step is simulated with its gradient (it is usually taken); a shortened step is
    simulated forward only, and its gradient computed once it is accepted.
    """
    scale, trials = 1.0, []
    for k in range(max_backtracks + 1):
        cand = np.clip(z + scale * step, lo, hi)
        cfig = prob.figures(cand)
        trial: dict[str, Any] = {"scale": scale, "feasible": prob.feasible(cfig)}
        if trial["feasible"]:
            if k == 0:
                cf, cg, ok = prob.evaluate(cand, cfig)
            else:
                cf, ok = prob.value(cand, cfig)
            trial.update(objective=cf, runs_ok=ok)
            trials.append(trial)
            if ok and cf < f:
                if k > 0:
                    cf, cg, _ = prob.evaluate(cand, cfig)
                return (cand, cf, cg, cfig, scale), trials
        else:
            trials.append(trial)
        scale *= 0.5
    return None, trials


def _local(
    prob: SearchProblem,
    start: tuple[float, np.ndarray, Any],
    lo: np.ndarray,
    hi: np.ndarray,
    iterations: int,
    rules: SearchRules,
    history: list[dict[str, Any]],
    callback: Callable[[dict[str, Any]], None] | None,
    t0: float,
    index: int = 0,
) -> tuple[np.ndarray, float, int]:
    """Projected Adam with backtracking from ``start = (f, z, figures)``.

    Stops after ``iterations``, or once ``rules.patience`` iterations in a row found no step
    or lowered the objective by less than ``rules.tolerance`` (relative). Appends one record
    per iteration to ``history``; returns the best point, its objective and the iterations run.
    """
    f, z, fig = start
    f, g, ok = prob.evaluate(z, fig)
    adam = {"m": np.zeros_like(z), "v": np.zeros_like(z), "t": 0}
    lr, quiet, run = rules.lr, 0, 0
    history.append({**_record(0, z, f, True, 0.0, fig, t0), "phase": "local", "start": index})
    while run < iterations and quiet < rules.patience:
        run += 1
        step = prob.project(z, _adam_direction(adam, g, lr), fig)
        found, trials = _line_search(prob, z, f, step, lo, hi, rules.max_backtracks)
        decrease = 0.0
        if found is not None:
            z, cf, g, fig, scale = found
            decrease, f = (f - cf) / max(abs(f), 1e-300), cf
        else:
            lr *= 0.5  # no decrease along the direction: a shorter Adam step next time
        quiet = quiet + 1 if decrease < rules.tolerance else 0
        rec = _record(run, z, f, found is not None, scale if found else 0.0, fig, t0)
        rec.update(phase="local", start=index, trials=trials)
        history.append(rec)
        if callback is not None:
            callback(rec)
    return z, f, run


def halton(n: int, dim: int, seed: int = 0) -> np.ndarray:
    """``n`` points of the Halton sequence in ``[0, 1)^dim``, randomly shifted (mod 1).

    The radical inverses of ``1..n`` in the first ``dim`` primes (Halton, Numerische
    Mathematik 2, 1960), each coordinate shifted by a uniform draw of ``seed`` (the
    Cranley-Patterson rotation), so that different seeds give different, equally even sets.

    Returns:
        ``(n, dim)``.
    """
    primes = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53, 59, 61, 67, 71]
    if dim > len(primes):
        raise ConfigError("params", dim, f"at most {len(primes)} tuned values for the exploration")
    out = np.zeros((n, dim))
    for j in range(dim):
        base = primes[j]
        for i in range(n):
            k, f, x = i + 1, 1.0, 0.0
            while k > 0:
                f /= base
                x += f * (k % base)
                k //= base
            out[i, j] = x
    shift = np.random.default_rng(seed).uniform(size=dim)
    return np.asarray((out + shift) % 1.0)


def _explore(
    prob: SearchProblem,
    z0: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    n: int,
    seed: int,
    ties: Sequence[int] | None = None,
) -> list[tuple[float, np.ndarray, Any]]:
    """Simulate the start and ``n`` feasible points of a shifted Halton set over the box.

    ``ties[i]`` names the Halton coordinate of value ``i`` (default: its own): values with the
    same tie share one coordinate (the per-axis values of one quantity: the exploration then
    covers the designs whose axes are at the same place in their bounds, which are as often
    feasible as a shared tune's, where independent axes would need every axis feasible at
    once). Points that fail the loop constraints are skipped before any simulation (at most
    ``50 n`` points are drawn). Returns every feasible point whose runs all succeeded as
    ``(objective, z, figures)``, best first.
    """
    cols = np.arange(z0.size) if ties is None else np.unique(ties, return_inverse=True)[1]
    unit = halton(max(50 * n, 1), int(cols.max()) + 1, seed)[:, cols]
    cands = [z0, *(lo + (hi - lo) * unit)]
    found, simulated = [], 0
    for i, z in enumerate(cands):
        if i > 0 and simulated >= n:
            break
        fig = prob.figures(z)
        if not prob.feasible(fig):
            continue
        f, ok = prob.value(z, fig)
        simulated += i > 0
        if ok:
            found.append((f, np.asarray(z, float), fig))
    return sorted(found, key=lambda t: t[0])


def _distinct(
    found: Sequence[tuple[float, np.ndarray, Any]],
    lo: np.ndarray,
    hi: np.ndarray,
    k: int,
    spacing: float = 0.15,
) -> list[tuple[float, np.ndarray, Any]]:
    """The best ``k`` points at least ``spacing`` apart in the box scaled to the unit cube."""
    width = np.where(hi > lo, hi - lo, 1.0)
    chosen: list[tuple[float, np.ndarray, Any]] = []
    for item in found:
        u = (item[1] - lo) / width
        if all(np.linalg.norm(u - (c[1] - lo) / width) >= spacing for c in chosen):
            chosen.append(item)
        if len(chosen) == k:
            break
    return chosen


def search(
    prob: SearchProblem,
    z0: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    plan: Mapping[str, Any],
    rules: SearchRules,
    callback: Callable[[dict[str, Any]], None] | None = None,
) -> tuple[np.ndarray, float, float, list[dict[str, Any]]]:
    """Exploration, then projected Adam from the best distinct points (:func:`tune`'s search).

    Args:
        prob: the problem (:class:`SearchProblem`).
        z0: the start, ``(d,)``, in the box ``[lo, hi]`` (log of the values).
        lo: the box's lower corner, ``(d,)``.
        hi: its upper corner, ``(d,)``.
        plan: ``method`` (:data:`METHODS`), ``explore`` (feasible exploration points),
            ``starts`` (local searches), ``seed`` (the exploration's shift), ``iterations``
            (local iterations in all), optionally ``ties`` (``(d,)`` ints: values with equal
            ties share an exploration coordinate, see :func:`_explore`).
        rules: the local search's :class:`SearchRules`.
        callback: called with each local iteration's record.

    Returns:
        ``(best z, its objective, the start's objective, history)``: the start's record first,
        then the exploration's best (``simulated``: forward simulations so far), then the
        local iterations (``phase = "local"``, ``start``: which start).

    Raises:
        ConfigError: the start fails the constraints or a run.
    """
    t0 = time.perf_counter()
    z0 = np.clip(z0, lo, hi)
    n = plan["explore"] if plan["method"] == "global" else 0
    found = _explore(prob, z0, lo, hi, n, plan["seed"], plan.get("ties"))
    start = next((t for t in found if np.array_equal(t[1], z0)), None)
    if start is None:
        raise ConfigError(
            "scenario",
            [float(v) for v in np.exp(z0)],
            "a start design that meets the constraints and flies every training run",
            "loosen min_disk_margin / max_noise_gain or start from a design that flies",
        )
    history = [{**_record(0, z0, start[0], True, 0.0, start[2], t0), "phase": "start"}]
    history.append(
        {
            **_record(0, found[0][1], found[0][0], True, 0.0, found[0][2], t0),
            "phase": "explore",
            "simulated": prob.forward_evaluations,
        }
    )
    starts = _distinct(found, lo, hi, plan["starts"] if n else 1)
    best_z, best_f, left = found[0][1], found[0][0], plan["iterations"]
    for i, s in enumerate(starts):
        cap = left // (len(starts) - i)
        z, f, run = _local(prob, s, lo, hi, cap, rules, history, callback, t0, i)
        left -= run
        if f < best_f:
            best_z, best_f = z, f
    return best_z, best_f, start[0], history


def _record(
    it: int, z: np.ndarray, f: float, accepted: bool, scale: float, fig: DesignFigures, t0: float
) -> dict[str, Any]:
    return {
        "iteration": it,
        "values": np.exp(z).tolist(),
        "objective": float(f),
        "accepted": accepted,
        "step_scale": scale,
        "disk_margin": fig.disk_margin,
        "noise_gain": fig.noise_gain,
        "seconds": time.perf_counter() - t0,
    }


def _limit(value: float | str | None, start: float, name: str, kind: str) -> float:
    if value == "start":
        return start
    if value is None:
        return 0.0 if kind == "min" else float("inf")
    return check_number(value, name, POSITIVE)


def tune(
    scenario: Scenario | str | Path,
    params: Sequence[str] | str,
    *,
    train: int = 16,
    test: int = 32,
    objective: str = "cvar95",
    vary: Mapping[str, str] | Sequence[str] | None = None,
    iterations: int = 30,
    method: str = "global",
    explore: int = 32,
    starts: int = 2,
    explore_seed: int = 0,
    tolerance: float = 1e-3,
    patience: int = 2,
    learning_rate: float = 0.1,
    weights: Mapping[str, float] | None = None,
    bounds: dict[str, tuple[float, float]] | None = None,
    min_disk_margin: float | str | None = "start",
    max_noise_gain: float | str | None = "start",
    n_shapes: int = 11,
    train_seed: int = 1,
    test_seed: int = 2,
    gradient: str = "reverse",
    max_backtracks: int = 4,
    callback: Callable[[dict[str, Any]], None] | None = None,
) -> TuneResult:
    """Tune controller gains and observer bandwidths through the batched simulator.

    Args:
        scenario: the start design: a :class:`~morphquad.sim.Scenario`, a file or a name.
        params: tunable paths (:mod:`morphquad.tuning.params`), e.g. ``["controller.kp"]``.
        train: runs of the training set.
        test: runs of the held-out set.
        objective: ``"p95"``, ``"cvar95"`` or ``"mean"`` of the per-run RMS attitude error.
        vary: Monte-Carlo distributions (as ``simulate_batch``'s); None: sensor noise only.
        iterations: Adam iterations in all, shared by the local starts.
        method: :data:`METHODS` (docs/tuning.md "The search"): ``"global"`` explores, then
            refines the best ``starts``; ``"local"`` refines the start only.
        explore: feasible exploration points simulated (a Halton set shifted by ``explore_seed``).
        starts: local searches, from the best exploration points 15 % of the box apart.
        explore_seed: seed of the exploration set's random shift.
        tolerance: a relative decrease below it makes an iteration quiet (as no step does).
        patience: quiet iterations in a row that end a local search.
        learning_rate: Adam's step in ``log(value)`` (0.1: about 10 % per iteration).
        weights: penalty weights (:data:`WEIGHTS`), default none.
        bounds: path -> ``(lower, upper)``; default a factor 10 around the start.
        min_disk_margin: least disk margin over the envelope's shapes and axes; ``"start"``
            (default): no lower than the start design's; None: unconstrained.
        max_noise_gain: largest noise-to-control gain (1/s^2); ``"start"`` (default): no
            higher than the start design's; None: unconstrained.
        n_shapes: shapes along the morph schedule for the constraints (reports use 91).
        train_seed: study seed of the training set.
        test_seed: study seed of the held-out set (must differ from ``train_seed``).
        gradient: ``"reverse"`` or ``"forward"`` mode.
        max_backtracks: halvings of a step before the iteration gives up (and halves the rate).
        callback: called with each iteration's record.

    Returns:
        The :class:`TuneResult`. Raises ConfigError: a bad path, bound, objective, weight,
        seed or count, naming it.
    """
    source = None if isinstance(scenario, Scenario) else str(scenario)
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    ps = parse_params(sc, params, bounds)
    obj, w, lr = _check_options(
        objective, weights, iterations, train_seed, test_seed, n_shapes, learning_rate, gradient
    )
    plan = {**_check_plan(method, explore, starts, explore_seed, iterations), "ties": _ties(ps)}
    rules = _check_rules(lr, max_backtracks, tolerance, patience)
    t0 = time.perf_counter()
    runs = build_run_set(sc, check_int(train, "train", 1), train_seed, vary)
    prob = _problem(sc, ps, runs, (obj, w, gradient), n_shapes, min_disk_margin, max_noise_gain)
    z0 = np.log([p.start for p in ps])
    lo, hi = np.log([p.lower for p in ps]), np.log([p.upper for p in ps])
    z, f, f0, history = search(prob, z0, lo, hi, plan, rules, callback)
    seconds = time.perf_counter() - t0
    res = _finish(sc, source, ps, obj, z0, z, history, prob, seconds, test, test_seed, vary)
    res.train_start, res.train_tuned, res.method = f0, f, plan["method"]
    return res


def _problem(
    sc: Scenario,
    ps: tuple[TuneParam, ...],
    runs: RunSet,
    what: tuple[str, tuple[float, float, float], str],
    n_shapes: int,
    min_disk_margin: float | str | None,
    max_noise_gain: float | str | None,
) -> _Problem:
    """The problem of :func:`tune`: constraints resolved against the start design's figures."""
    shapes = _shapes(sc, n_shapes)
    fig0 = design_figures(sc, ps, [p.start for p in ps], shapes=shapes)
    dm_min = _limit(min_disk_margin, fig0.disk_margin, "min_disk_margin", "min") - 1e-9
    noise_max = _limit(max_noise_gain, fig0.noise_gain, "max_noise_gain", "max") * (1 + 1e-9)
    noise0 = fig0.noise_gain if np.isfinite(fig0.noise_gain) and fig0.noise_gain > 0 else 1.0
    obj, w, gradient = what
    return _Problem(sc, ps, runs, obj, w, gradient, shapes, dm_min, noise_max, noise0)


def _ties(ps: Sequence[TuneParam]) -> list[int]:
    """Exploration ties: one Halton coordinate per quantity.

    The per-axis values of one quantity (``controller.kp[0]``, ``controller.kp[1]``, ...)
    share a coordinate; every other value has its own.
    """
    keys = [p.base for p in ps]
    return [keys.index(k) for k in keys]


def _check_rules(lr: float, backtracks: object, tol: object, patience: object) -> SearchRules:
    """The local search's rules (ConfigError naming the option)."""
    return SearchRules(
        lr,
        check_int(backtracks, "max_backtracks", 0),
        check_number(tol, "tolerance", POSITIVE),
        check_int(patience, "patience", 1),
    )


def _check_plan(
    method: object, explore: object, starts: object, seed: object, iterations: object
) -> dict[str, Any]:
    """Check the search plan's options (ConfigError naming the option)."""
    if method not in METHODS:
        raise ConfigError("method", method, "one of " + ", ".join(METHODS))
    return {
        "method": method,
        "explore": check_int(explore, "explore", 0),
        "starts": check_int(starts, "starts", 1),
        "seed": check_int(seed, "explore_seed", 0),
        "iterations": check_int(iterations, "iterations", 0),
    }


def _check_options(
    objective: object,
    weights: Mapping[str, float] | None,
    iterations: object,
    train_seed: object,
    test_seed: object,
    n_shapes: object,
    learning_rate: object,
    gradient: object,
) -> tuple[str, tuple[float, float, float], float]:
    """Check :func:`tune`'s options (ConfigError naming the option); the objective, weights, rate."""
    obj = _objective(objective)
    w = _weights(weights)
    check_int(iterations, "iterations", 0)
    check_int(train_seed, "train_seed", 0)
    check_int(test_seed, "test_seed", 0)
    check_int(n_shapes, "n_shapes", 1)
    lr = check_number(learning_rate, "learning_rate", POSITIVE)
    if gradient not in ("reverse", "forward"):
        raise ConfigError("gradient", gradient, "'reverse' or 'forward'")
    if train_seed == test_seed:
        raise ConfigError(
            "test_seed",
            test_seed,
            f"a seed other than train_seed ({train_seed})",
            "the held-out set must be drawn with other seeds",
        )
    return obj, w, lr


def _shapes(sc: Scenario, n: int) -> np.ndarray:
    from ..analysis import envelope_shapes

    return envelope_shapes(sc, n)


def _finish(
    sc: Scenario,
    source: str | None,
    ps: tuple[TuneParam, ...],
    obj: str,
    z0: np.ndarray,
    z: np.ndarray,
    history: list[dict[str, Any]],
    prob: _Problem,
    seconds: float,
    test: int,
    test_seed: int,
    vary: Any,
) -> TuneResult:
    """Evaluate start and tuned designs on the held-out set and the full envelope."""
    from ..montecarlo import parse_vary

    held = build_run_set(sc, check_int(test, "test", 1), test_seed, vary)
    start, tuned = np.exp(z0), np.exp(z)
    full = _shapes(sc, 91)
    return TuneResult(
        scenario=design_scenario(sc, ps, tuned),
        params=ps,
        start=tuple(float(x) for x in start),
        tuned=tuple(float(x) for x in tuned),
        objective=obj,
        history=history,
        train_start=float(history[0]["objective"]),
        train_tuned=float(history[-1]["objective"]),
        test_start=evaluate(held, ps, start),
        test_tuned=evaluate(held, ps, tuned),
        figures_start=design_figures(sc, ps, start, shapes=full),
        figures_tuned=design_figures(sc, ps, tuned, shapes=full),
        evaluations=prob.evaluations,
        forward_evaluations=prob.forward_evaluations,
        seconds=seconds,
        source=source,
        train_seed=prob.runs.seed,
        test_seed=int(test_seed),
        n_train=prob.runs.n_runs,
        n_test=held.n_runs,
        vary={s.path: s.dist for s in parse_vary(vary)},
    )
