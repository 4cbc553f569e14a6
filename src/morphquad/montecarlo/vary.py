"""Vary specifications: parsing, distributions, per-run seeds and parameter draws.

A vary specification maps a parameter path to a distribution string (the table in
:mod:`morphquad.montecarlo`). Run ``i`` of a study with seed ``s`` draws its values with
``numpy.random.default_rng(run_seed(s, i))``; :func:`scenario_for_run` applies them to the
scenario, so any run can be rerun alone.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..errors import ConfigError
from ..observers import GPIObserver
from ..sim import Scenario, SimModel

__all__ = ["parse_vary", "run_seed", "scenario_for_run"]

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
    from ..airframe import load_airframe
    from ..morphing import Hold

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
