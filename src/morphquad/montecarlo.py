"""Monte-Carlo studies: many varied runs of one scenario in one compiled, vmapped call.

``simulate_batch(scenario, n_runs, vary=...)`` draws the varied parameters of every run, applies
them to the scenario's :class:`~morphquad.sim.SimModel` (stacked along a leading run axis) and
runs :func:`~morphquad.sim.run_model` under ``vmap``, chunk by chunk.

Reproducibility rules:

1. Run ``i`` of a study with seed ``s`` uses the seed ``run_seed(s, i)`` (a hash of both) for its
   parameter draws (``numpy.random.default_rng``) and as its noise key
   (``jax.random.PRNGKey``). Nothing else enters a run, so the chunk size, the number of runs,
   the worker that ran it and the chunk order do not change it.
2. :func:`scenario_for_run` returns run ``i`` as an ordinary :class:`~morphquad.sim.Scenario`
   (its ``seed`` set to the run's seed): ``morphquad.sim.simulate(scenario_for_run(...))`` reruns
   it alone.

Vary specifications map a parameter path to a distribution string:

=============================  ==================================================================
path                           what it changes
=============================  ==================================================================
``airframe.<field>``           the simulated vehicle (any numeric :class:`Airframe` field); the
                               controller keeps the nominal model (a robustness study). A
                               trailing ``[i]`` varies one element of a vector field.
``controller_airframe.<f>``    the controller's model of the vehicle.
``initial.<pos_w|vel_w|        initial state (SI units, rad), e.g. ``initial.pos_w[2]``.
euler|omega_b>``
``disturbance.<roll|pitch|     a field of a channel disturbance signal, e.g.
yaw>.<field>``                 ``disturbance.roll.amplitude``, ``.frequency_rad_s``, ``.phase``.
``force_torque.force[i].<f>``  external force/torque signal fields.
``morph.<field>``              morph schedule fields, e.g. ``morph.t0``, ``morph.t1``.
``noise.<field>``              sensor noise standard deviations (position, velocity, angle, rate).
``wind.<field>``               wind model fields, e.g. ``wind.mean_w[0]``.
``controller.observer.         attitude observer bandwidth (rad/s): the observer is redesigned
bandwidth``                    per run (GPI and ESO kinds).
``controller.position_         position observer bandwidth (``position = "adrc"``).
observer.bandwidth``
=============================  ==================================================================

Distributions: ``normal:MEAN,STD``, ``uniform:LO,HI``, ``choice:V1,V2,...`` (absolute values),
``scale_normal:STD`` (nominal times ``1 + STD z``) and ``scale_uniform:LO,HI`` (nominal times a
factor in ``[LO, HI]``). On a vector field each element is drawn independently; on a matrix
field (inertia) only the ``scale_*`` kinds are accepted and one factor scales the whole matrix.

Summary metrics (sample based, over the samples before the run ended):

- ``pos_rmse`` (m): RMS of ``|p - p_ref|``; ``pos_peak`` (m): its maximum;
- ``att_rmse`` (rad): RMS of ``|wrap(euler - attitude set point)|``;
- ``est_rms`` (rad/s^2): RMS of ``|f_hat - (f_true + d_ext)|`` over the three attitude channels
  (the observer estimates the whole lumped disturbance, external part included);
- ``sat_time`` (s): time with at least one rotor at a speed limit;
- ``status`` (:class:`~morphquad.errors.ExitStatus` code) and ``step_end``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .errors import ConfigError, ExitStatus
from .frames import wrap_angle
from .observers import GPIObserver
from .sim import AbstractAccumulator, Scenario, SimModel, build_model, run_model

__all__ = [
    "METRICS",
    "BatchResult",
    "compute_chunk",
    "metrics_from_logs",
    "parse_vary",
    "run_seed",
    "run_study",
    "scenario_for_run",
    "simulate_batch",
    "summary_statistics",
]

METRICS = ("pos_rmse", "pos_peak", "att_rmse", "est_rms", "sat_time")
"""Names of the summary metrics (see the module docstring for units and definitions)."""

_FORMAT = "morphquad-montecarlo/1"

# --------------------------------------------------------------------------------------------
# Seeds and distributions


def run_seed(seed: int, index: int) -> int:
    """The seed of run ``index`` of a study with seed ``seed``: a 32-bit hash of both."""
    return int(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, int(index)]).generate_state(1)[0])


_DIST_ARGS = {"normal": 2, "uniform": 2, "scale_normal": 1, "scale_uniform": 2, "choice": -1}


@dataclasses.dataclass(frozen=True)
class _Spec:
    path: str
    root: str
    steps: tuple[str | int, ...]
    index: int | None
    kind: str
    args: tuple[float, ...]
    text: str


_STEP = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)")
_ROOTS = (
    "airframe",
    "controller_airframe",
    "initial",
    "disturbance",
    "force_torque",
    "morph",
    "noise",
    "wind",
    "controller",
)
_INITIAL = {
    "pos_w": "init_pos",
    "vel_w": "init_vel",
    "euler": "init_euler",
    "omega_b": "init_omega",
}
_OBSERVERS = ("observer", "position_observer")


def _parse_one(path: str, dist: str) -> _Spec:
    steps: list[str | int] = []
    for part in path.strip().split("."):
        m = _STEP.fullmatch(part)
        if m is None:
            raise ConfigError(
                "vary",
                path,
                "a dotted parameter path",
                "e.g. 'airframe.body_mass' or 'initial.pos_w[2]'",
            )
        steps.append(m.group(1))
        steps.extend(int(x) for x in re.findall(r"\[(\d+)\]", m.group(2)))
    root = steps[0]
    if root not in _ROOTS:
        raise ConfigError("vary", path, f"a path starting with one of {', '.join(_ROOTS)}")
    if root == "controller" and (
        len(steps) != 3 or steps[1] not in _OBSERVERS or steps[2] != "bandwidth"
    ):
        raise ConfigError(
            "vary",
            path,
            "'controller.observer.bandwidth' or 'controller.position_observer.bandwidth'",
        )
    if root == "initial" and (len(steps) not in (2, 3) or steps[1] not in _INITIAL):
        raise ConfigError("vary", path, f"initial.<{'|'.join(_INITIAL)}>[i]")
    index = None
    rest = steps[1:]
    if rest and isinstance(rest[-1], int):
        index = int(rest[-1])
        rest = rest[:-1]
    kind, _, arg_text = dist.strip().partition(":")
    if kind not in _DIST_ARGS:
        raise ConfigError(
            f"vary[{path}]",
            dist,
            f"a distribution {', '.join(_DIST_ARGS)}",
            "e.g. 'normal:0.3,0.03'",
        )
    try:
        args = tuple(float(a) for a in arg_text.split(",")) if arg_text.strip() else ()
    except ValueError:
        raise ConfigError(
            f"vary[{path}]", dist, "numbers after the colon, comma separated"
        ) from None
    want = _DIST_ARGS[kind]
    if (want >= 0 and len(args) != want) or (want < 0 and not args):
        raise ConfigError(
            f"vary[{path}]", dist, f"{kind} with {want if want >= 0 else 'one or more'} numbers"
        )
    if kind in ("normal", "scale_normal") and args[-1] < 0:
        raise ConfigError(f"vary[{path}]", dist, "a standard deviation >= 0")
    if kind in ("uniform", "scale_uniform") and args[1] < args[0]:
        raise ConfigError(f"vary[{path}]", dist, "LO <= HI")
    return _Spec(path.strip(), str(root), tuple(rest), index, kind, args, f"{path}={dist}")


def parse_vary(vary: Mapping[str, str] | Sequence[str] | None) -> tuple[_Spec, ...]:
    """Parse a vary specification: a mapping ``path -> distribution`` or ``"path=dist"`` strings."""
    if vary is None:
        return ()
    items: list[tuple[str, str]] = []
    if isinstance(vary, Mapping):
        items = [(str(k), str(v)) for k, v in vary.items()]
    else:
        for s in vary:
            path, eq, dist = str(s).partition("=")
            if not eq:
                raise ConfigError(
                    "vary", s, "'PATH=DIST'", "e.g. 'airframe.body_mass=normal:0.3,0.03'"
                )
            items.append((path, dist))
    specs = tuple(_parse_one(p, d) for p, d in items)
    seen = [s.path for s in specs]
    if len(set(seen)) != len(seen):
        raise ConfigError("vary", seen, "each path at most once")
    return specs


def _vary_dict(specs: Sequence[_Spec]) -> dict[str, str]:
    return {s.path: s.text.split("=", 1)[1] for s in specs}


# --------------------------------------------------------------------------------------------
# Where each path lives in a scenario and in a model


def _walk(obj: Any, steps: Sequence[str | int]) -> Any:
    for st in steps:
        obj = obj[st] if isinstance(st, int) else getattr(obj, st)
    return obj


def _scenario_root(scenario: Scenario, root: str) -> Any:
    from .airframe import load_airframe
    from .morphing import Hold

    if root == "airframe":
        return scenario.airframe if scenario.airframe is not None else load_airframe("default")
    if root == "controller_airframe":
        if scenario.controller_airframe is not None:
            return scenario.controller_airframe
        return _scenario_root(scenario, "airframe")
    if root == "morph" and scenario.morph is None:
        return Hold(jnp.deg2rad(jnp.full(4, 45.0)))
    return getattr(scenario, root)


def _model_where(spec: _Spec) -> Callable[[SimModel], Any]:
    """The model leaf of a (non-observer) path."""
    root, steps = spec.root, spec.steps
    if root == "initial":
        name = _INITIAL[str(steps[0])]
        return lambda m: getattr(m, name)
    if root == "controller_airframe":
        return lambda m: _walk(m.controller.airframe, steps)
    return lambda m: _walk(getattr(m, root), steps)


def _observer_wheres(spec: _Spec, model: SimModel) -> list[Callable[..., Any]]:
    """The GPI observers a bandwidth path redesigns (attitude or position channels)."""
    group = "attitude" if spec.steps[0] == "observer" else "position"
    chans = getattr(model.controller, group)
    out: list[Callable[..., Any]] = []
    for i, ch in enumerate(chans):
        obs = getattr(ch, "observer", None)
        if isinstance(obs, GPIObserver):
            out.append(lambda m, i=i, g=group: getattr(m.controller, g)[i].observer)
        elif obs is not None:
            raise ConfigError(
                "vary",
                spec.path,
                "a GPI or ESO observer (kind 'gpi' or 'eso')",
                "the nonlinear ESO's bandwidth cannot be varied in a batch",
            )
    if not out:
        raise ConfigError(
            "vary", spec.path, f"an ADRC {group} loop", f"set controller.{group} = 'adrc' first"
        )
    return out


_OBS_LEAVES = ("gains", "_phi", "_gamma", "_gain")


def _rescaled(obs: GPIObserver, ref: GPIObserver) -> tuple[Any, ...]:
    """Leaves of ``obs`` expressed with ``ref``'s state scaling (so both share static fields).

    The state stores ``X_i / w^i``; with ``T = diag((w / w_ref)^i)`` the same observer in the
    reference scaling has ``Phi' = T Phi T^-1``, ``Gamma' = T Gamma``, ``K' = T K`` (exact up to
    rounding; ``T_00 = 1`` keeps the x1 offset and the innovation unchanged).
    """
    n = obs.extended_states + 2
    t = (obs.scale / ref.scale) ** np.arange(n)
    phi = np.asarray(obs._phi, np.float64)
    return (
        np.asarray(obs.gains, np.float64),
        (t[:, None] * phi / t[None, :]).astype(ref.dtype),
        (t * np.asarray(obs._gamma, np.float64)).astype(ref.dtype),
        (t * np.asarray(obs._gain, np.float64)).astype(ref.dtype),
    )


def _base_value(scenario: Scenario, spec: _Spec) -> np.ndarray:
    if spec.root == "initial":
        return np.asarray(getattr(scenario.initial, str(spec.steps[0])), np.float64)
    if spec.root == "controller":
        return np.asarray(getattr(scenario.controller, str(spec.steps[0])).bandwidth, np.float64)
    try:
        leaf = _walk(_scenario_root(scenario, spec.root), spec.steps)
    except (AttributeError, IndexError, TypeError):
        raise ConfigError(
            "vary", spec.path, "an existing numeric parameter of this scenario"
        ) from None
    if not isinstance(leaf, jax.Array | np.ndarray | float | int) or isinstance(leaf, bool):
        raise ConfigError("vary", spec.path, "a numeric parameter (an array field)")
    return np.asarray(leaf, np.float64)


def _draw(spec: _Spec, base: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One run's new value of the whole leaf (shape of ``base``)."""
    full = base
    if spec.index is not None:
        if base.ndim != 1 or not 0 <= spec.index < base.shape[0]:
            raise ConfigError("vary", spec.path, f"an index into a vector of shape {base.shape}")
        base = base[spec.index]
    relative = spec.kind.startswith("scale_")
    if base.ndim >= 2 and not relative:
        raise ConfigError(
            "vary", spec.path, "a scale_normal or scale_uniform distribution on a matrix field"
        )
    shape = base.shape if base.ndim <= 1 else ()
    a = spec.args
    if spec.kind == "normal":
        draw = a[0] + a[1] * rng.standard_normal(shape)
    elif spec.kind == "uniform":
        draw = rng.uniform(a[0], a[1], shape)
    elif spec.kind == "choice":
        draw = np.asarray(a)[rng.integers(0, len(a), shape)]
    elif spec.kind == "scale_normal":
        draw = base * (1.0 + a[0] * rng.standard_normal(shape))
    else:
        draw = base * rng.uniform(a[0], a[1], shape)
    value = np.broadcast_to(np.asarray(draw, np.float64), base.shape).copy()
    if spec.index is not None:
        out = full.copy()
        out[spec.index] = value
        return out
    return value


def _draw_run(
    scenario: Scenario,
    specs: Sequence[_Spec],
    seed: int,
    index: int,
    bases: Sequence[np.ndarray] | None = None,
) -> list[np.ndarray]:
    rng = np.random.default_rng(run_seed(seed, index))
    if bases is None:
        bases = [_base_value(scenario, s) for s in specs]
    return [_draw(s, b, rng) for s, b in zip(specs, bases, strict=True)]


def _apply_to_scenario(
    scenario: Scenario, specs: Sequence[_Spec], values: Sequence[np.ndarray]
) -> Scenario:
    sc = scenario
    nominal_af = _scenario_root(scenario, "airframe")
    for spec, v in zip(specs, values, strict=True):
        if spec.root == "initial":
            init = dataclasses.replace(
                sc.initial,
                **{str(spec.steps[0]): tuple(float(x) for x in v)},  # type: ignore[arg-type]
            )
            sc = sc.replace(initial=init)
        elif spec.root == "controller":
            name = str(spec.steps[0])
            cfg = dataclasses.replace(getattr(sc.controller, name), bandwidth=float(v))
            sc = sc.replace(controller=dataclasses.replace(sc.controller, **{name: cfg}))
        else:
            obj = _scenario_root(sc, spec.root)
            leaf = _walk(obj, spec.steps)
            new = jnp.asarray(v, jnp.asarray(leaf).dtype)
            obj = eqx.tree_at(lambda o, st=spec.steps: _walk(o, st), obj, new)  # type: ignore[misc]
            if spec.root == "airframe" and sc.controller_airframe is None:
                # the controller keeps the nominal vehicle model
                sc = sc.replace(controller_airframe=nominal_af)
            sc = sc.replace(**{spec.root: obj})
    return sc


def scenario_for_run(
    scenario: Scenario,
    index: int,
    seed: int = 0,
    vary: Mapping[str, str] | Sequence[str] | None = None,
) -> Scenario:
    """Run ``index`` of a study as a plain scenario (its ``seed`` is the run's seed).

    ``morphquad.sim.simulate(scenario_for_run(sc, i, seed, vary))`` reproduces run ``i`` of
    ``simulate_batch(sc, n, seed=seed, vary=vary)`` alone.
    """
    specs = parse_vary(vary)
    values = _draw_run(scenario, specs, seed, index)
    return _apply_to_scenario(scenario, specs, values).replace(seed=run_seed(seed, index))


# --------------------------------------------------------------------------------------------
# Batched execution


class SummaryAccumulator(AbstractAccumulator):
    """Running sums of the summary metrics (see the module docstring)."""

    def init(self, model: SimModel) -> dict[str, jax.Array]:
        z = jnp.zeros((), jnp.float64)
        return {"n": z, "pos2": z, "pos2_max": z, "att2": z, "est2": z, "sat": z}

    def update(
        self, state: dict[str, jax.Array], log: dict[str, jax.Array], alive: jax.Array
    ) -> Any:
        w = alive.astype(jnp.float64)
        pos2 = jnp.sum((log["pos_w"] - log["pos_ref"]) ** 2)
        att2 = jnp.sum(wrap_angle(log["euler"] - log["attitude_sp"]) ** 2)
        est2 = jnp.sum((log["est_f"] - log["f_true"] - log["d_ext"]) ** 2)
        sat = jnp.any(log["saturated"]).astype(jnp.float64)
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


def _paths(specs: Sequence[_Spec]) -> tuple[str, ...]:
    return tuple(s.text for s in specs)


def _wheres(specs: Sequence[_Spec], model: SimModel) -> list[Callable[[SimModel], Any]]:
    out: list[Callable[..., Any]] = []
    for s in specs:
        if s.root == "controller":
            for w in _observer_wheres(s, model):
                out.extend(lambda m, w=w, name=name: getattr(w(m), name) for name in _OBS_LEAVES)
        else:
            out.append(_model_where(s))
    return out


@eqx.filter_jit
def _run_batched(
    base: SimModel,
    leaves: tuple[jax.Array, ...],
    keys: jax.Array,
    texts: tuple[str, ...],
    summary: bool,
) -> Any:
    specs = parse_vary(list(texts))
    wheres = _wheres(specs, base)

    def one(lv: tuple[jax.Array, ...], key: jax.Array) -> Any:
        model = base
        if wheres:
            model = eqx.tree_at(lambda m: tuple(w(m) for w in wheres), base, replace=lv)
        return run_model(model, key, SummaryAccumulator() if summary else None)

    return jax.vmap(one)(leaves, keys)


def _chunk_inputs(
    scenario: Scenario, base: SimModel, specs: Sequence[_Spec], seed: int, indices: np.ndarray
) -> tuple[tuple[np.ndarray, ...], dict[str, np.ndarray], np.ndarray]:
    """Stacked leaves (run axis first), the drawn values and the run seeds of some runs."""
    bases = [_base_value(scenario, s) for s in specs]  # once per chunk, not per run
    draws = [_draw_run(scenario, specs, seed, int(i), bases) for i in indices]
    seeds = np.array([run_seed(seed, int(i)) for i in indices], np.uint32)
    params = {s.path: np.stack([d[k] for d in draws]) for k, s in enumerate(specs)}
    leaves: list[np.ndarray] = []
    for k, s in enumerate(specs):
        if s.root == "controller":
            wheres = _observer_wheres(s, base)
            cfg = getattr(scenario.controller, str(s.steps[0]))
            per_run = []
            for d in draws:
                obs_i = dataclasses.replace(cfg, bandwidth=float(d[k])).build(scenario.dt)
                per_run.append([_rescaled(obs_i, w(base)) for w in wheres])  # type: ignore[arg-type]
            for j in range(len(wheres)):
                for q in range(len(_OBS_LEAVES)):
                    leaves.append(np.stack([r[j][q] for r in per_run]))
        else:
            dtype = np.asarray(_model_where(s)(base)).dtype
            leaves.append(params[s.path].astype(dtype))
    return tuple(leaves), params, seeds


def _chunk_layout(n_runs: int, chunk_size: int | None, summary_only: bool) -> tuple[int, int]:
    if isinstance(n_runs, bool) or not isinstance(n_runs, int | np.integer) or n_runs < 1:
        raise ConfigError("n_runs", n_runs, "an integer >= 1")
    if chunk_size is None:
        chunk_size = min(int(n_runs), 1024 if summary_only else 16)
    if (
        isinstance(chunk_size, bool)
        or not isinstance(chunk_size, int | np.integer)
        or chunk_size < 1
    ):
        raise ConfigError("chunk_size", chunk_size, "an integer >= 1 (runs per compiled call)")
    return int(chunk_size), math.ceil(int(n_runs) / int(chunk_size))


def compute_chunk(
    scenario: Scenario,
    n_runs: int,
    chunk_index: int,
    chunk_size: int,
    *,
    seed: int = 0,
    vary: Mapping[str, str] | Sequence[str] | None = None,
    summary_only: bool = True,
) -> dict[str, Any]:
    """Runs ``[chunk_index * chunk_size, ...)`` of a study: a pure function of its arguments.

    Every chunk has ``chunk_size`` lanes (the last one is padded by repeating its last run and
    truncated), so one compiled function serves the whole study.

    Returns:
        ``{"index", "seed", "status", "step_end", "metrics", "params", "logs"}`` (numpy
        arrays with the run axis first; ``logs`` only when ``summary_only`` is False).
    """
    specs = parse_vary(vary)
    start = int(chunk_index) * int(chunk_size)
    stop = min(start + int(chunk_size), int(n_runs))
    if not 0 <= start < stop:
        raise ConfigError("chunk_index", chunk_index, f"a chunk of a study of {n_runs} runs")
    idx = np.arange(start, stop)
    padded = np.concatenate([idx, np.full(int(chunk_size) - idx.size, idx[-1])])
    base = build_model(scenario)
    leaves, params, seeds = _chunk_inputs(scenario, base, specs, seed, padded)
    keys = jax.vmap(jax.random.PRNGKey)(jnp.asarray(seeds))
    out, status, step_end = _run_batched(
        base, tuple(jnp.asarray(x) for x in leaves), keys, _paths(specs), summary_only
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
        logs = {k: np.asarray(v)[:n] for k, v in out.items()}
        per = [
            metrics_from_logs({k: v[j] for k, v in logs.items()}, step_end[j], scenario.dt)
            for j in range(n)
        ]
        res["metrics"] = {m: np.array([p[m] for p in per]) for m in METRICS}
        res["logs"] = logs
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
        the fraction of all runs that did not succeed, have a non-finite value or exceed the
        threshold. Key ``"_all"``: ``runs``, ``failed`` and ``failure_rate`` of the statuses.
    """
    status = np.asarray(status)
    ok = status == ExitStatus.SUCCESS.code
    total = max(status.size, 1)
    out: dict[str, dict[str, float]] = {
        "_all": {
            "runs": float(status.size),
            "failed": float(np.sum(~ok)),
            "failure_rate": float(np.sum(~ok)) / total,
        }
    }
    for name, vals in metrics.items():
        v = np.asarray(vals, np.float64)
        good = ok & np.isfinite(v)
        sel = v[good]
        fail = ~good
        if thresholds and name in thresholds:
            fail = fail | (v > thresholds[name])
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
        return int(self.status.size)

    @property
    def statuses(self) -> list[ExitStatus]:
        """Statuses as :class:`ExitStatus` members."""
        return [ExitStatus.from_code(int(c)) for c in self.status]

    @property
    def ok(self) -> np.ndarray:
        """Mask of the runs that completed their duration."""
        return self.status == ExitStatus.SUCCESS.code

    @property
    def failure_rate(self) -> float:
        return float(np.mean(~self.ok))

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
        from .results import SimResult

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
    scenario: Scenario, seed: int, specs: Sequence[_Spec], chunks: Sequence[Mapping[str, Any]]
) -> BatchResult:
    chunks = sorted(chunks, key=lambda c: int(c["index"][0]))
    cat = lambda key: np.concatenate([np.asarray(c[key]) for c in chunks])  # noqa: E731
    metrics = {m: np.concatenate([c["metrics"][m] for c in chunks]) for m in METRICS}
    params = {s.path: np.concatenate([c["params"][s.path] for c in chunks]) for s in specs}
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
    vary: Mapping[str, str] | Sequence[str] | None = None,
    summary_only: bool = False,
    chunk_size: int | None = None,
) -> BatchResult:
    """Simulate ``n_runs`` variations of a scenario in compiled, vmapped chunks.

    Args:
        scenario: the nominal scenario.
        n_runs: number of runs.
        seed: study seed; run ``i`` uses ``run_seed(seed, i)`` (module docstring).
        vary: parameter path -> distribution (module docstring), or ``"path=dist"`` strings.
        summary_only: keep only the metrics (accumulated inside the scan: memory independent of
            the duration) instead of the full time series.
        chunk_size: runs per compiled call (default 1024 with ``summary_only``, else 16); memory
            grows with it.

    Returns:
        :class:`BatchResult`; diverging runs carry their status, the others are unaffected.
    """
    specs = parse_vary(vary)
    size, n_chunks = _chunk_layout(n_runs, chunk_size, summary_only)
    chunks = [
        compute_chunk(
            scenario, int(n_runs), c, size, seed=seed, vary=vary, summary_only=summary_only
        )
        for c in range(n_chunks)
    ]
    return _merge(scenario, seed, specs, chunks)


# --------------------------------------------------------------------------------------------
# Resumable studies on disk


def _fingerprint(scenario: Scenario) -> str:
    return hashlib.sha256(repr(scenario).encode()).hexdigest()[:16]


def _chunk_path(out: Path, c: int) -> Path:
    return out / "chunks" / f"chunk_{c:05d}.npz"


def _save_chunk(path: Path, res: Mapping[str, Any]) -> None:
    arrays = {k: np.asarray(res[k]) for k in ("index", "seed", "status", "step_end")}
    arrays.update({f"m:{k}": v for k, v in res["metrics"].items()})
    arrays.update({f"p:{k}": v for k, v in res["params"].items()})
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays)  # type: ignore[arg-type]
    os.replace(tmp, path)  # atomic: a chunk file on disk is always complete


def _load_chunk(path: Path, expect: int) -> dict[str, Any] | None:
    try:
        with np.load(path) as z:
            res: dict[str, Any] = {k: z[k] for k in ("index", "seed", "status", "step_end")}
            res["metrics"] = {k[2:]: z[k] for k in z.files if k.startswith("m:")}
            res["params"] = {k[2:]: z[k] for k in z.files if k.startswith("p:")}
    except (OSError, ValueError, KeyError, EOFError):
        return None
    if res["index"].size != expect or set(res["metrics"]) != set(METRICS):
        return None
    res["logs"] = None
    return res


class _Progress:
    def __init__(self, total: int, done: int, enabled: bool) -> None:
        self.total, self.done, self.bar = total, done, None
        self.enabled, self.t0 = enabled, time.perf_counter()
        if enabled:
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=total, initial=done, unit="run", desc="montecarlo")
            except ImportError:
                pass

    def update(self, n: int) -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
        elif self.enabled:
            rate = self.done / max(time.perf_counter() - self.t0, 1e-9)
            print(f"montecarlo: {self.done}/{self.total} runs ({rate:.1f} runs/s)", file=sys.stderr)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


Executor = Callable[
    [Callable[[int], dict[str, Any]], Sequence[int]], Iterable[tuple[int, dict[str, Any]]]
]


def _serial(
    task: Callable[[int], dict[str, Any]], todo: Sequence[int]
) -> Iterator[tuple[int, dict[str, Any]]]:
    for c in todo:
        yield c, task(c)


def run_study(
    scenario: Scenario,
    n_runs: int,
    out: str | Path,
    *,
    seed: int = 0,
    vary: Mapping[str, str] | Sequence[str] | None = None,
    chunk_size: int | None = None,
    progress: bool = True,
    max_chunks: int | None = None,
    scenario_source: str | None = None,
    executor: Executor | None = None,
    figures: bool = True,
) -> BatchResult:
    """A resumable summary-only study written chunk by chunk under ``out``.

    ``out/manifest.json`` records the scenario, seed, vary specification and chunking;
    ``out/chunks/chunk_NNNNN.npz`` holds each finished chunk (written atomically). Calling
    again with the same arguments skips the chunks on disk, so an interrupted study resumes
    where it stopped. When every chunk is done, ``summary.json``, ``metrics.csv`` and the
    figures ``hist_metrics.png`` and ``worst_runs.png`` are written.

    Args:
        scenario, n_runs, seed, vary, chunk_size: as :func:`simulate_batch` (summary only).
        out: output folder.
        progress: show a progress bar (tqdm if installed, else lines on stderr).
        max_chunks: compute at most this many new chunks, then return what is done (a partial
            result; for tests and time-boxed sessions).
        scenario_source: how the scenario was named (for the manifest).
        executor: ``executor(task, chunk_indices)`` yielding ``(index, result)`` in any order;
            default serial (see :mod:`morphquad.distributed`).
        figures: write the figures (matplotlib, Agg backend).

    Raises:
        ConfigError: ``out`` holds a different study.
    """
    specs = parse_vary(vary)
    size, n_chunks = _chunk_layout(n_runs, chunk_size, True)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    manifest = {
        "format": _FORMAT,
        "scenario": scenario_source or scenario.name,
        "scenario_fingerprint": _fingerprint(scenario),
        "runs": int(n_runs),
        "seed": int(seed),
        "vary": _vary_dict(specs),
        "chunk_size": size,
        "n_chunks": n_chunks,
        "metrics": list(METRICS),
        "duration": scenario.duration,
        "dt": scenario.dt,
    }
    mpath = out / "manifest.json"
    if mpath.exists():
        old = json.loads(mpath.read_text())
        diff = [k for k in manifest if k != "scenario" and old.get(k) != manifest[k]]
        if diff:
            raise ConfigError(
                "out",
                str(out),
                "a new folder or the folder of this same study",
                f"it holds another study (differs in {', '.join(diff)}); use another --out",
            )
    else:
        mpath.write_text(json.dumps(manifest, indent=2))
    done: dict[int, dict[str, Any]] = {}
    for c in range(n_chunks):
        expect = min(size, n_runs - c * size)
        p = _chunk_path(out, c)
        if p.exists() and (res := _load_chunk(p, expect)) is not None:
            done[c] = res
    todo = [c for c in range(n_chunks) if c not in done]
    if max_chunks is not None:
        todo = todo[: max(int(max_chunks), 0)]
    bar = _Progress(int(n_runs), sum(r["index"].size for r in done.values()), progress)
    task = _ChunkTask(scenario, int(n_runs), size, int(seed), tuple(s.text for s in specs))
    try:
        for c, res in (executor or _serial)(task, todo):
            _save_chunk(_chunk_path(out, c), res)
            done[c] = res
            bar.update(int(res["index"].size))
    finally:
        bar.close()
    result = _merge(scenario, seed, specs, list(done.values()))
    if len(done) == n_chunks:
        write_report(result, out, figures=figures)
    return result


@dataclasses.dataclass(frozen=True)
class _ChunkTask:
    """A picklable ``chunk index -> chunk result`` function (a Dask task)."""

    scenario: Scenario
    n_runs: int
    chunk_size: int
    seed: int
    vary: tuple[str, ...]

    def __call__(self, chunk_index: int) -> dict[str, Any]:
        return compute_chunk(
            self.scenario,
            self.n_runs,
            chunk_index,
            self.chunk_size,
            seed=self.seed,
            vary=list(self.vary),
            summary_only=True,
        )


def write_report(result: BatchResult, out: str | Path, figures: bool = True) -> dict[str, Any]:
    """Write ``summary.json``, ``metrics.csv`` and (optionally) figures; return the summary."""
    out = Path(out)
    summ = result.summary()
    (out / "summary.json").write_text(json.dumps(summ, indent=2, allow_nan=True))
    result.to_dataframe().to_csv(out / "metrics.csv")
    if figures:
        _figures(result, out)
    return summ


def _figures(result: BatchResult, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    units = {
        "pos_rmse": "m",
        "pos_peak": "m",
        "att_rmse": "rad",
        "est_rms": "rad/s^2",
        "sat_time": "s",
    }
    ok = result.ok
    fig, axes = plt.subplots(1, len(METRICS), figsize=(3.2 * len(METRICS), 2.8))
    for ax, m in zip(axes, METRICS, strict=True):
        v = result.metrics[m][ok & np.isfinite(result.metrics[m])]
        ax.hist(v, bins=min(40, max(5, v.size // 5 + 1)))
        ax.set_xlabel(f"{m} ({units[m]})")
    axes[0].set_ylabel("runs")
    fig.suptitle(f"{result.scenario.name}: {result.n_runs} runs, {np.sum(~ok)} failed")
    fig.tight_layout()
    fig.savefig(out / "hist_metrics.png", dpi=110)
    plt.close(fig)
    # worst runs by position RMSE (failed runs first)
    score = np.where(ok, np.nan_to_num(result.metrics["pos_rmse"], nan=np.inf), np.inf)
    worst = np.argsort(-score, kind="stable")[: min(10, result.n_runs)]
    fig, ax = plt.subplots(figsize=(6, 3))
    vals = np.where(np.isfinite(score[worst]), score[worst], 0.0)
    colors = ["tab:red" if not ok[i] else "tab:blue" for i in worst]
    ax.bar([str(int(i)) for i in worst], vals, color=colors)
    ax.set_xlabel("run (red: did not succeed)")
    ax.set_ylabel("pos_rmse (m)")
    ax.set_title("worst runs (rerun one with simulate(scenario_for_run(...)))", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "worst_runs.png", dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------------------------
# Command line


def _print_summary(summ: Mapping[str, Mapping[str, float]]) -> None:
    a = summ["_all"]
    print(f"runs {int(a['runs'])}, failed {int(a['failed'])} ({100 * a['failure_rate']:.1f} %)")
    print(f"{'metric':<10}{'mean':>12}{'p5':>12}{'p50':>12}{'p95':>12}{'max':>12}{'fail %':>8}")
    for m in METRICS:
        s = summ[m]
        print(
            f"{m:<10}{s['mean']:>12.4g}{s['p5']:>12.4g}{s['p50']:>12.4g}{s['p95']:>12.4g}"
            f"{s['max']:>12.4g}{100 * s['failure_rate']:>8.1f}"
        )


def main(args: Any) -> int:
    """``morphquad montecarlo`` (arguments defined in :mod:`morphquad.cli`)."""
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario)
    specs = parse_vary(list(args.vary))
    common = dict(
        seed=args.seed,
        vary=[s.text for s in specs],
        chunk_size=args.chunk,
        progress=not args.no_progress,
        scenario_source=str(args.scenario),
    )
    if args.workers is not None or args.scheduler is not None:
        from .distributed import run_study_distributed

        result = run_study_distributed(
            scenario, args.runs, args.out, workers=args.workers, scheduler=args.scheduler, **common
        )
    else:
        result = run_study(scenario, args.runs, args.out, **common)
    _print_summary(result.summary())
    print(f"results in {args.out} (summary.json, metrics.csv, hist_metrics.png, worst_runs.png)")
    return 0
