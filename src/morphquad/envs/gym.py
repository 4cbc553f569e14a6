"""Gymnasium interfaces of MorphGap: :class:`MorphGapEnv` and :class:`MorphGapVectorEnv`.

Both run the jitted :func:`morphquad.envs.reset` and :func:`morphquad.envs.step`; the vector
env runs them under ``jax.vmap``, split over JAX's local devices with ``jax.shard_map`` when
there are several (:mod:`morphquad.envs.parallel`). Observations and actions are float32 NumPy arrays (the
computation runs in JAX's default float: float64 with ``jax_enable_x64``, else float32).
Requires ``gymnasium >= 1.0`` (``pip install morphquad[rl]``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, cast

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..errors import ConfigError
from .core import REWARD_TERMS, MorphGapState, reset, step
from .parallel import BatchedEnv, batched, check_batch, compiler_options_for, resolve_devices
from .params import MorphGapParams

__all__ = [
    "MorphGapEnv",
    "MorphGapVectorEnv",
    "batched_functions",
    "compiled_functions",
    "register_envs",
    "vector_devices",
]

ENV_ID = "morphquad/MorphGap-v0"
RIGID_ENV_ID = "morphquad/MorphGapRigid-v0"

_COMPILED: dict[Any, tuple[Any, Any, Any, Any]] = {}
_BATCHED: dict[Any, BatchedEnv] = {}


def compiled_functions(params: MorphGapParams) -> tuple[Any, Any, Any, Any]:
    """``(reset, step, vmapped reset, vmapped step)`` jitted for ``params`` (cached per task).

    Compiled with :func:`~morphquad.envs.parallel.compiler_options_for` the task: the array
    layout with :data:`morphquad.scalarize.FAST_COMPILE_OPTIONS` (XLA's older fusion code
    generator at -O1: about half the compile time of the default pipeline for this model), the
    scalar layout with :data:`~morphquad.scalarize.COMPILER_OPTIONS`.
    """
    key = (jax.tree_util.tree_structure(params), jax.config.read("jax_enable_x64"))
    if key not in _COMPILED:
        opts = compiler_options_for(params)

        def r(k: jax.Array) -> tuple[jax.Array, MorphGapState]:
            return reset(k, params)

        def s(k: jax.Array, st: MorphGapState, a: jax.Array) -> Any:
            return step(k, st, a, params)

        _COMPILED[key] = (
            jax.jit(r, compiler_options=opts),
            jax.jit(s, compiler_options=opts),
            jax.jit(jax.vmap(r), compiler_options=opts),
            jax.jit(jax.vmap(s), compiler_options=opts),
        )
    return _COMPILED[key]


def batched_functions(params: MorphGapParams, devices: Sequence[Any]) -> BatchedEnv:
    """:func:`morphquad.envs.parallel.batched` for ``params`` on ``devices`` (cached per task).

    With one device its functions are the vmapped ones of :func:`compiled_functions`.
    """
    devs = tuple(devices)
    if len(devs) == 1:
        _, _, r, s = compiled_functions(params)
        return BatchedEnv(r, s, devs)
    key = (jax.tree_util.tree_structure(params), jax.config.read("jax_enable_x64"), devs)
    if key not in _BATCHED:
        _BATCHED[key] = batched(params, devs)
    return _BATCHED[key]


def vector_devices(num_envs: int, devices: Sequence[Any] | None) -> tuple[Any, ...]:
    """The devices a :class:`MorphGapVectorEnv` of ``num_envs`` envs splits its batch over.

    ``devices`` given: those (``num_envs`` must be a multiple of their number, else
    :class:`ConfigError`). None: all of JAX's local devices when ``num_envs`` is a multiple of
    their number, else the first one alone (JAX starts with one CPU device unless asked for
    more: :func:`morphquad.envs.parallel.use_cpu_devices`).
    """
    if devices is not None:
        devs = resolve_devices(devices)
        check_batch(num_envs, len(devs))
        return devs
    devs = resolve_devices(None)
    return devs if num_envs % len(devs) == 0 else devs[:1]


def _info(info: dict[str, Any], state: MorphGapState) -> dict[str, Any]:
    """A flat info dict of NumPy values (the reward terms as ``reward_<name>``)."""
    out: dict[str, Any] = {k: np.asarray(v) for k, v in info.items() if k != "reward_terms"}
    for name in REWARD_TERMS:
        out[f"reward_{name}"] = np.asarray(info["reward_terms"][name])
    out["steps"] = np.asarray(state.steps)
    return out


OBS_BOUND = 1.0e3
"""Bound of every observation entry: the divergence limits (100 m, 20 m/s, 60 rad/s) end an
episode long before any entry reaches it."""


def _spaces(params: MorphGapParams) -> tuple[spaces.Box, spaces.Box]:
    obs = spaces.Box(-OBS_BOUND, OBS_BOUND, (params.obs_dim,), np.float32)
    act = spaces.Box(-1.0, 1.0, (params.action_dim,), np.float32)
    return obs, act


class MorphGapEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """MorphGap as a single Gymnasium environment (docs/morphgap.md).

    Args:
        params: the task (:class:`MorphGapParams`); default: the default task.
        render_mode: None, ``"rgb_array"`` (a matplotlib top and side view, (H, W, 3) uint8).
        **overrides: fields of :class:`MorphGapParams` (when ``params`` is None).
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 50}  # noqa: RUF012

    def __init__(
        self,
        params: MorphGapParams | None = None,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        if params is None:
            params = MorphGapParams(**overrides)
        elif overrides:
            raise ConfigError("MorphGapEnv", sorted(overrides), "either params or overrides")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ConfigError(
                "render_mode",
                render_mode,
                "None or one of " + ", ".join(self.metadata["render_modes"]),
            )
        self.params = params
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": round(1.0 / params.agent_dt)}
        self.observation_space, self.action_space = _spaces(params)
        self._reset, self._step, _, _ = compiled_functions(params)
        self._key = jax.random.PRNGKey(0)
        self._state: MorphGapState | None = None
        self._trail: list[np.ndarray] = []

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (``seed`` reseeds the environment's key)."""
        super().reset(seed=seed)
        if seed is not None:
            self._key = jax.random.PRNGKey(seed)
        self._key, k = jax.random.split(self._key)
        obs, self._state = self._reset(k)
        self._trail = [np.asarray(self._state.sim.plant.pos_w)]
        return np.asarray(obs, np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One agent step; ``info`` holds the outcome flags and the reward terms."""
        if self._state is None:
            raise gymnasium.error.ResetNeeded("MorphGapEnv.step: call reset() first")
        self._key, k = jax.random.split(self._key)
        obs, self._state, reward, term, trunc, info = self._step(
            k, self._state, jnp.asarray(action)
        )
        self._trail.append(np.asarray(self._state.sim.plant.pos_w))
        return (
            np.asarray(obs, np.float32),
            float(reward),
            bool(term),
            bool(trunc),
            _info(info, self._state),
        )

    def render(self) -> np.ndarray | None:
        """The ``rgb_array`` frame: top (north-east) and side (north-up) views, uint8."""
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        from .render import render_frame

        return render_frame(self.params, self._state, np.asarray(self._trail))


class MorphGapVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """``num_envs`` MorphGap episodes in one vmapped, jitted step, split over the devices.

    ``metadata["autoreset_mode"]`` is the mode this instance runs (Gymnasium >= 1.0):

    * ``NEXT_STEP`` (default): the step after an episode ended resets that sub-environment;
      it returns the reset observation, reward 0, ``terminated = truncated = False``, and the
      action is ignored.
    * ``SAME_STEP``: the ending step itself returns the reset observation; the final
      observation and info are ``info["final_obs"]`` and ``info["final_info"]`` (with the
      mask ``info["_final_obs"]``).

    Args:
        num_envs: the batch size.
        params: the task; None: ``MorphGapParams(**overrides)``.
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` or ``AutoresetMode.SAME_STEP`` (or their
            values ``"NextStep"``, ``"SameStep"``).
        devices: the devices the batch is split over with ``jax.shard_map``
            (:func:`vector_devices`): None, all local devices when ``num_envs`` is a
            multiple of their number (with JAX's default single CPU device: one, plain
            ``vmap``), else one; a list: those (``num_envs`` a multiple of their number).
            The autoreset and every env's numbers do not depend on it (to rounding:
            tests/test_env_parallel.py).

    Attributes:
        devices: the devices in use.
    """

    SUPPORTED = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
    metadata: dict[str, Any] = {  # noqa: RUF012
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "supported_autoreset_modes": SUPPORTED,
    }

    def __init__(
        self,
        num_envs: int,
        params: MorphGapParams | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        devices: Sequence[Any] | None = None,
        **overrides: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ConfigError("num_envs", num_envs, "an integer >= 1")
        self.devices = vector_devices(num_envs, devices)
        mode = AutoresetMode(autoreset_mode) if isinstance(autoreset_mode, str) else autoreset_mode
        if mode not in self.SUPPORTED:
            raise ConfigError(
                "autoreset_mode", autoreset_mode, "AutoresetMode.NEXT_STEP or SAME_STEP"
            )
        self.params = params if params is not None else MorphGapParams(**overrides)
        self.num_envs = num_envs
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.single_observation_space, self.single_action_space = _spaces(self.params)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._reset, self._step, _ = batched_functions(self.params, self.devices)
        self._key = jax.random.PRNGKey(0)
        self._state: MorphGapState | None = None
        self._needs_reset = np.zeros(num_envs, bool)

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-environment (an int ``seed`` reseeds the batch's key)."""
        if isinstance(seed, list):
            seed = seed[0] if seed else None
        if seed is not None:
            self._key = jax.random.PRNGKey(seed)
            self._np_random = np.random.default_rng(seed)
        self._key, k = jax.random.split(self._key)
        obs, self._state = self._reset(jax.random.split(k, self.num_envs))
        self._needs_reset = np.zeros(self.num_envs, bool)
        return np.asarray(obs, np.float32), {}

    def _fresh(self, mask: np.ndarray) -> tuple[jax.Array, MorphGapState]:
        """Reset observations and states, taken where ``mask`` and the old ones elsewhere."""
        assert self._state is not None
        self._key, k = jax.random.split(self._key)
        obs0, st0 = self._reset(jax.random.split(k, self.num_envs))
        m = jnp.asarray(mask)

        def pick(new: jax.Array, old: jax.Array) -> jax.Array:
            return jnp.where(m.reshape((-1,) + (1,) * (new.ndim - 1)), new, old)

        return obs0, cast("MorphGapState", jax.tree_util.tree_map(pick, st0, self._state))

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One step of every sub-environment, autoresetting by :attr:`autoreset_mode`."""
        if self._state is None:
            raise gymnasium.error.ResetNeeded("MorphGapVectorEnv.step: call reset() first")
        self._key, k = jax.random.split(self._key)
        keys = jax.random.split(k, self.num_envs)
        obs, state, reward, term, trunc, info = self._step(keys, self._state, jnp.asarray(actions))
        obs_np = np.array(obs, np.float32)
        rew = np.array(reward, np.float64)
        term_np, trunc_np = np.array(term, bool), np.array(trunc, bool)
        infos = _info(info, state)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            redo = self._needs_reset
            if redo.any():
                obs0, state = self._fresh_from(redo, state)
                obs_np[redo] = np.asarray(obs0, np.float32)[redo]
                rew[redo], term_np[redo], trunc_np[redo] = 0.0, False, False
            self._state = state
            self._needs_reset = term_np | trunc_np
            return obs_np, rew, term_np, trunc_np, infos
        done = term_np | trunc_np
        self._state = state
        if done.any():
            obs0, self._state = self._fresh(done)
            final = obs_np.copy()
            obs_np[done] = np.asarray(obs0, np.float32)[done]
            infos["final_obs"] = np.array(
                [final[i] if done[i] else None for i in range(self.num_envs)], dtype=object
            )
            infos["_final_obs"] = done
            infos["final_info"] = {
                k: v for k, v in infos.items() if not k.startswith(("final", "_final"))
            }
            infos["_final_info"] = done
        return obs_np, rew, term_np, trunc_np, infos

    def _fresh_from(
        self, mask: np.ndarray, state: MorphGapState
    ) -> tuple[jax.Array, MorphGapState]:
        self._state = state
        return self._fresh(mask)


def register_envs() -> None:
    """Register ``morphquad/MorphGap-v0`` and ``morphquad/MorphGapRigid-v0`` (once)."""
    for env_id, kwargs in ((ENV_ID, {}), (RIGID_ENV_ID, {"rigid": True})):
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="morphquad.envs.gym:MorphGapEnv",
            vector_entry_point="morphquad.envs.gym:MorphGapVectorEnv",
            kwargs=kwargs,
            max_episode_steps=None,
            disable_env_checker=False,
        )
