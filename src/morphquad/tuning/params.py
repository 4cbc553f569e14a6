"""Tunable parameters: dotted paths, bounds, and their place in the model and the scenario.

A tunable path names a controller setting by the dotted name of the scenario file (the same
names as ``morphquad montecarlo --vary`` where that command has them):

==========================================  ======================================================
path                                        what it sets
==========================================  ======================================================
``controller.kp``, ``controller.kd``        attitude gains of all three axes (1/s^2, 1/s)
``controller.kp[i]``, ``controller.kd[i]``  one axis: 0 roll, 1 pitch, 2 yaw (the file's
                                            ``[controller.roll]`` ... ``kp``, ``kd``)
``controller.observer.bandwidth``           attitude observer bandwidth ``w0`` (rad/s), all axes
``controller.observer.bandwidth[i]``        one axis (``[controller.pitch]``
                                            ``observer_bandwidth``, ...)
``controller.position_kp``, ``..._kd``      position gains (1/s^2, 1/s), ``[i]``: x, y, z
``controller.position_observer.bandwidth``  position observer bandwidth (``position = "adrc"``)
==========================================  ======================================================

Every value is positive and is tuned in log-space: the optimiser's variable is ``log(value)``,
and the bounds are a box in it (projection is clipping). In the model, a gain is the channel's
``kp``/``kd`` leaf and a bandwidth is the observer redesigned by :func:`observer_leaves`, a JAX
function of ``w0`` (binomial GPI/ESO gains, ZOH or Euler form), so that gradients reach it.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from collections.abc import Sequence
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..config.validators import POSITIVE, check_number
from ..controllers import ADRCChannel, PDChannel
from ..errors import ConfigError
from ..observers import GPIObserver
from ..sim import ObserverConfig, Scenario, SimModel

__all__ = [
    "TUNABLE",
    "TuneParam",
    "apply_params",
    "design_scenario",
    "observer_leaves",
    "parse_params",
]

TUNABLE = {
    "controller.kp": ("attitude", "kp", "1/s^2"),
    "controller.kd": ("attitude", "kd", "1/s"),
    "controller.observer.bandwidth": ("attitude", "bandwidth", "rad/s"),
    "controller.position_kp": ("position", "kp", "1/s^2"),
    "controller.position_kd": ("position", "kd", "1/s"),
    "controller.position_observer.bandwidth": ("position", "bandwidth", "rad/s"),
}
"""Tunable base path -> (loop, quantity, unit)."""

_BANDWIDTH_DT_MAX = {"zoh": 0.5, "euler": 1.0}
"""Upper bound of ``w0 dt`` for an observer bandwidth: half of forward Euler's stability limit
(``w0 dt < 2`` for binomial gains) and, for the exact ZOH form (stable for any ``w0``), a
bandwidth of a twelfth of the sample rate, beyond which the sampled loop's phase lag rules."""


@dataclasses.dataclass(frozen=True)
class TuneParam:
    """One tuned value.

    Attributes:
        path: the path as given, e.g. ``"controller.kp[1]"``.
        base: the path without its axis index (a key of :data:`TUNABLE`).
        loop: ``"attitude"`` or ``"position"``.
        quantity: ``"kp"``, ``"kd"`` or ``"bandwidth"``.
        axes: the channel indices it sets (0, 1, 2).
        start: the scenario's value (unit of :data:`TUNABLE`).
        lower, upper: the bounds (same unit), ``0 < lower <= start <= upper``.
    """

    path: str
    base: str
    loop: str
    quantity: str
    axes: tuple[int, ...]
    start: float
    lower: float
    upper: float

    @property
    def unit(self) -> str:
        """The unit of the value."""
        return TUNABLE[self.base][2]


def _split_path(path: object) -> tuple[str, int | None]:
    if not isinstance(path, str):
        raise ConfigError("params", path, "a tunable path string such as 'controller.kp'")
    m = re.fullmatch(r"(.*)\[(\d+)\]", path.strip())
    base, idx = (m.group(1), int(m.group(2))) if m else (path.strip(), None)
    if base not in TUNABLE:
        close = difflib.get_close_matches(base, list(TUNABLE), n=1, cutoff=0.5)
        fix = f"did you mean {close[0]!r}?" if close else "one of " + ", ".join(TUNABLE)
        raise ConfigError("params", path, "a tunable controller path", fix)
    if idx is not None and idx > 2:
        raise ConfigError("params", path, "an axis index 0, 1 or 2 (roll/x, pitch/y, yaw/z)")
    return base, idx


def _start_value(
    scenario: Scenario, path: str, loop: str, quantity: str, axis: int | None = None
) -> float:
    ctrl = scenario.controller
    kind = ctrl.attitude if loop == "attitude" else ctrl.position
    if not isinstance(kind, str):
        raise ConfigError("params", path, f"a built-in {loop} loop ('adrc' or 'pd')")
    if loop == "attitude" and axis is not None:  # the axis's own value where the file has one
        own = getattr(
            ctrl.axes[axis], "observer_bandwidth" if quantity == "bandwidth" else quantity
        )
        if own is not None:
            _start_value(scenario, path, loop, quantity)  # the same checks as a shared path
            return float(own)
    if quantity != "bandwidth":
        prefix = "" if loop == "attitude" else "position_"
        return float(getattr(ctrl, prefix + quantity))
    obs = ctrl.observer if loop == "attitude" else ctrl.position_observer
    if kind != "adrc" or not isinstance(obs, ObserverConfig) or obs.kind == "nleso":
        raise ConfigError(
            "params", path, f"an ADRC {loop} loop with a GPI or ESO observer (kind 'gpi'/'eso')"
        )
    if obs.kind == "gpi" and obs.gains != "binomial":
        raise ConfigError("params", path, "binomial observer gains", 'set gains = "binomial"')
    return float(obs.bandwidth)


def _bounds(
    path: str, start: float, given: tuple[float, float] | None, obs_limit: float | None
) -> tuple[float, float]:
    lo, hi = given if given is not None else (start / 10.0, start * 10.0)
    lo = check_number(lo, f"bounds[{path!r}][0]", POSITIVE)
    hi = check_number(hi, f"bounds[{path!r}][1]", POSITIVE)
    if obs_limit is not None:
        hi = min(hi, obs_limit)
    if not lo <= start <= hi:
        raise ConfigError(
            f"bounds[{path!r}]",
            (lo, hi),
            f"bounds around the start value {start:g} (lower <= start <= upper)"
            + (f"; the observer bandwidth is limited to {obs_limit:g} rad/s" if obs_limit else ""),
            "widen the bounds or start from a value inside them",
        )
    return float(lo), float(hi)


def parse_params(
    scenario: Scenario,
    params: Sequence[str] | str,
    bounds: dict[str, tuple[float, float]] | None = None,
) -> tuple[TuneParam, ...]:
    """Resolve tunable paths against a scenario.

    Args:
        scenario: the scenario whose controller is tuned.
        params: paths (see the module docstring) or one comma-separated string.
        bounds: path -> ``(lower, upper)`` in the path's unit; default a factor of 10 either
            side of the start value. An observer bandwidth is also kept below
            ``_BANDWIDTH_DT_MAX / dt`` (discretisation stability).

    Returns:
        One :class:`TuneParam` per path, in order.

    Raises:
        ConfigError: an unknown path (the closest one suggested), a path that overlaps another
            (``controller.kp`` and ``controller.kp[1]``), a loop without that setting, or
            bounds that do not contain the start value; the message names the path.
    """
    items = [p for p in params.split(",") if p.strip()] if isinstance(params, str) else params
    if not items:
        raise ConfigError("params", params, "at least one tunable path", "e.g. controller.kp")
    bounds = dict(bounds or {})
    out: list[TuneParam] = []
    seen: dict[tuple[str, int], str] = {}
    for path in items:
        base, idx = _split_path(path)
        loop, quantity, _ = TUNABLE[base]
        start = _start_value(scenario, str(path), loop, quantity, idx)
        axes = (idx,) if idx is not None else (0, 1, 2)
        for a in axes:
            if (base, a) in seen:
                raise ConfigError(
                    "params", path, f"paths that set each axis once (it overlaps {seen[base, a]!r})"
                )
            seen[base, a] = str(path)
        limit = None
        if quantity == "bandwidth":
            ctrl = scenario.controller
            obs = ctrl.observer if loop == "attitude" else ctrl.position_observer
            disc = obs.discretization if isinstance(obs, ObserverConfig) else "zoh"
            limit = _BANDWIDTH_DT_MAX[disc] / scenario.dt
        lo, hi = _bounds(str(path), start, bounds.pop(str(path), None), limit)
        out.append(TuneParam(str(path).strip(), base, loop, quantity, axes, start, lo, hi))
    if bounds:
        raise ConfigError(
            "bounds", sorted(bounds), "bounds only for the tuned paths", f"tuned: {list(items)}"
        )
    return tuple(out)


# ----------------------------------------------------------------------------- the observer


def _zoh_gain(n: int, w: jax.Array, dt: float, scale: float) -> jax.Array:
    """Current-observer gain of the binomial ZOH design (all poles at ``exp(-w dt)``).

    The same construction as :class:`~morphquad.observers.GPIObserver` (Ackermann's formula
    in ``dt``-scaled coordinates, ``1 - q`` from ``expm1``), written in JAX so that ``w``
    (rad/s) may be traced; stored in the state scaling ``scale`` (rad/s).
    """
    idx = np.arange(n)
    k = idx[None, :] - idx[:, None]
    fact = np.array([float(math.factorial(max(int(j), 0))) for j in k.ravel()]).reshape(n, n)
    phi_d = np.where(k >= 0, 1.0 / fact, 0.0)
    nil = phi_d - np.eye(n)
    obs = np.vstack([phi_d[0] @ np.linalg.matrix_power(phi_d, i) for i in range(n)])
    v = np.linalg.solve(obs, np.eye(n)[-1])
    c = -jnp.expm1(-w * dt)
    # (nil + c I)^n v, expanded by the binomial theorem (nil commutes with I)
    terms = [
        math.comb(n, j) * c**j * (np.linalg.matrix_power(nil, n - j) @ v) for j in range(n + 1)
    ]
    gain_d = sum(terms[1:], terms[0])
    return jnp.asarray(gain_d) / (scale * dt) ** idx


def observer_leaves(obs: GPIObserver, bandwidth: jax.Array) -> GPIObserver:
    """``obs.with_bandwidth(bandwidth)`` (binomial gains), differentiable in ``bandwidth``.

    The order, sample time, discretisation and state scaling of ``obs`` are kept (as
    :meth:`~morphquad.observers.GPIObserver.with_bandwidth` keeps them); only the continuous
    gains and the discrete observer gain depend on ``bandwidth`` (rad/s). tests/test_tune.py
    checks the result against ``with_bandwidth`` leaf by leaf.
    """
    m, dt, scale = obs.extended_states, obs.dt, obs.scale
    n = m + 2
    w = jnp.asarray(bandwidth, obs.dtype)
    lam = jnp.stack([math.comb(n, i + 1) * w ** (i + 1) for i in range(n)])
    if obs.discretization == "euler":
        gain = dt * lam / scale ** np.arange(n)
    else:
        gain = _zoh_gain(n, w, dt, scale)
    paths, treedef = jax.tree_util.tree_flatten_with_path(obs)
    names = [str(getattr(p[-1], "name", "")) for p, _ in paths]
    if names.count("gains") != 1 or names.count("_gain") != 1:  # pragma: no cover - layout moved
        raise TypeError("observer_leaves: GPIObserver's leaves changed; update tuning.params")
    new = [
        lam if nm == "gains" else gain.astype(obs.dtype) if nm == "_gain" else x
        for nm, (_, x) in zip(names, paths, strict=True)
    ]
    return jax.tree_util.tree_unflatten(treedef, new)  # type: ignore[no-any-return]


# ----------------------------------------------------------------------- model and scenario


def apply_params(model: SimModel, params: Sequence[TuneParam], values: jax.Array) -> SimModel:
    """The model with the tuned values set (traceable in ``values``).

    Args:
        model: a :class:`~morphquad.sim.SimModel` built from the tuned scenario.
        params: from :func:`parse_params`.
        values: the values in the parameters' units, shape ``(len(params),)``.

    Returns:
        The model with each channel's ``kp``/``kd`` or observer replaced.
    """
    ctrl = model.controller
    loops: dict[str, list[Any]] = {
        "attitude": list(ctrl.attitude),
        "position": list(ctrl.position),
    }
    for j, p in enumerate(params):
        for a in p.axes:
            ch = loops[p.loop][a]
            if p.quantity == "bandwidth":
                new_obs = observer_leaves(ch.observer, values[j])
                ch = eqx.tree_at(lambda c: c.observer, ch, new_obs)
            else:
                ch = eqx.tree_at(lambda c, q=p.quantity: getattr(c, q), ch, values[j])  # type: ignore[misc]
            loops[p.loop][a] = ch
    new: SimModel = eqx.tree_at(
        lambda m: (m.controller.attitude, m.controller.position),
        model,
        (tuple(loops["attitude"]), tuple(loops["position"])),
    )
    return new


def design_scenario(
    scenario: Scenario, params: Sequence[TuneParam], values: Sequence[float] | np.ndarray
) -> Scenario:
    """The scenario with the tuned values, as a plain :class:`~morphquad.sim.Scenario`.

    Shared values (paths without an axis index) go into the controller's configuration
    (``kp``, ``kd``, the observer's ``bandwidth``); a per-axis attitude value goes into
    :attr:`~morphquad.sim.ControllerConfig.axes` (the file's ``[controller.roll]`` ... tables);
    with a per-axis position value the position loop becomes three channel controllers built
    from the configuration with the tuned values (a scenario file cannot hold that).
    """
    vals = [float(v) for v in values]
    ctrl = scenario.controller
    kw: dict[str, Any] = {}
    axes = list(ctrl.axes)
    for p, v in zip(params, vals, strict=True):
        if len(p.axes) != 3:
            if p.loop == "attitude":
                key = "observer_bandwidth" if p.quantity == "bandwidth" else p.quantity
                axes[p.axes[0]] = dataclasses.replace(axes[p.axes[0]], **{key: v})
            continue
        if p.loop == "attitude":  # a shared value replaces any axis's own (as apply_params does)
            key = "observer_bandwidth" if p.quantity == "bandwidth" else p.quantity
            axes = [dataclasses.replace(a, **{key: None}) for a in axes]
        prefix = "" if p.loop == "attitude" else "position_"
        if p.quantity == "bandwidth":
            name = "observer" if p.loop == "attitude" else "position_observer"
            kw[name] = dataclasses.replace(kw.get(name, getattr(ctrl, name)), bandwidth=v)
        else:
            kw[prefix + p.quantity] = v
    ctrl = dataclasses.replace(ctrl, **kw, axes=(axes[0], axes[1], axes[2]))
    if any(p.loop == "position" and len(p.axes) != 3 for p in params):
        from ..sim import build_model

        model = build_model(scenario.replace(controller=ctrl))
        pos = list(model.controller.position)
        for p, v in zip(params, vals, strict=True):
            for a in p.axes if p.loop == "position" else ():
                pos[a] = _with_value(pos[a], p.quantity, v)
        ctrl = dataclasses.replace(ctrl, position=tuple(pos))
    return scenario.replace(controller=ctrl)


def _with_value(ch: Any, quantity: str, value: float) -> Any:
    """A channel with one gain, or its observer's bandwidth (designed again), set to ``value``."""
    kp, kd = float(ch.kp), float(ch.kd)
    if isinstance(ch, PDChannel):
        kp, kd = (value, kd) if quantity == "kp" else (kp, value)
        return PDChannel(kp, kd, angle=ch.angle)
    if not isinstance(ch, ADRCChannel):  # pragma: no cover - only built-in channels are tuned
        raise ConfigError("params", quantity, "a PD or ADRC channel")
    obs = ch.observer
    if quantity == "bandwidth" and isinstance(obs, GPIObserver):
        obs = obs.with_bandwidth(value)
    elif quantity == "kp":
        kp = value
    elif quantity == "kd":
        kd = value
    return ADRCChannel(obs, kp, kd, rate_source=ch.rate_source, angle=ch.angle)
