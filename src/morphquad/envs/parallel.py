"""MorphGap batches split over several devices with ``jax.shard_map`` (docs/morphgap.md).

One XLA CPU device runs a jitted program on one core: ``jax.jit(jax.vmap(step))`` leaves the
other cores idle. Asking JAX for one CPU device per core (:func:`use_cpu_devices`, before any
JAX computation) and splitting the batch's env axis over them with ``jax.shard_map`` runs each
device's share of the envs on its own core. Each env is computed exactly as under plain
``vmap`` (the envs never interact); only the batch is cut into ``len(devices)`` equal blocks.

* :func:`shard_vmap` batches any per-env function this way (every argument and result has the
  env axis first); :func:`shard_batched` splits a function written for a batch (each device
  runs it on its block);
* :func:`batched` gives the task's batched, compiled ``reset`` and ``step``
  (:class:`BatchedEnv`); :class:`morphquad.envs.gym.MorphGapVectorEnv` uses it.

With one device both fall back to ``jax.jit(jax.vmap(...))``. Both compile with
:data:`morphquad.scalarize.FAST_COMPILE_OPTIONS` unless told otherwise; :func:`batched` with
:func:`compiler_options_for` the task (the scalar layout runs about 1.2x faster with
:data:`~morphquad.scalarize.COMPILER_OPTIONS`, in the same compile time).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import numpy as np
from jax import Array
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ..errors import ConfigError
from ..scalarize import COMPILER_OPTIONS, FAST_COMPILE_OPTIONS
from .core import MorphGapState, reset, step
from .params import MorphGapParams

__all__ = [
    "ENV_AXIS",
    "BatchedEnv",
    "batched",
    "check_batch",
    "compiler_options_for",
    "resolve_devices",
    "shard_batched",
    "shard_vmap",
    "use_cpu_devices",
]

ENV_AXIS = "envs"
"""Name of the mesh axis the env axis is split over."""


def use_cpu_devices(n: int) -> None:
    """Ask JAX for ``n`` CPU devices (one per core to use); call it before any JAX computation.

    Sets ``jax.config.update("jax_num_cpu_devices", n)`` (the same as starting Python with
    ``XLA_FLAGS=--xla_force_host_platform_device_count=n``). JAX fixes the device count when
    its backend starts, at the first computation (building an array, a jitted call,
    ``jax.devices()``). Calling this afterwards with the count already in place does nothing.

    Importing morphquad does not start the backend (no module-level JAX arrays; a test says
    so), so ``from morphquad.envs import use_cpu_devices; use_cpu_devices(2)`` works at the top
    of a script.

    Args:
        n: the number of CPU devices, >= 1 (the number of cores to spread a batch over).

    Raises:
        ConfigError: ``n`` is not a positive integer, or JAX's backend has already started
            with another number of CPU devices.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError("use_cpu_devices.n", n, "an integer >= 1 (CPU devices)")
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError as err:  # JAX: "should be updated before backends are initialized"
        have = len(jax.devices("cpu"))
        if have == n:
            return
        raise ConfigError(
            "use_cpu_devices.n",
            n,
            f"a call before JAX's first computation (its CPU backend already runs {have} "
            "device(s))",
            f'call use_cpu_devices({n}) (or jax.config.update("jax_num_cpu_devices", {n})) '
            "at the top of the script, before any array is built or jitted function called, "
            f"or start Python with XLA_FLAGS=--xla_force_host_platform_device_count={n}",
        ) from err


def resolve_devices(devices: Sequence[Any] | None = None) -> tuple[Any, ...]:
    """The devices to split a batch over: ``devices``, or all of JAX's local devices.

    Args:
        devices: ``jax.Device`` objects (distinct), or None: ``jax.local_devices()``.

    Raises:
        ConfigError: an empty or repeated device list.
    """
    devs = tuple(jax.local_devices() if devices is None else devices)
    if not devs:
        raise ConfigError("devices", devices, "at least one jax.Device", "pass None for all")
    if len(set(devs)) != len(devs):
        raise ConfigError(
            "devices", devs, "distinct devices", "list each device once (jax.local_devices())"
        )
    return devs


def check_batch(n_envs: int, n_devices: int) -> None:
    """Check that ``n_envs`` envs split into ``n_devices`` equal blocks.

    Raises:
        ConfigError: ``n_envs`` is not a multiple of ``n_devices``.
    """
    if n_envs % n_devices != 0:
        lo = n_envs - n_envs % n_devices
        hi = lo + n_devices
        fix = f"use {hi}" + (f" or {lo}" if lo > 0 else "") + " envs"
        raise ConfigError(
            "n_envs",
            n_envs,
            f"a multiple of the {n_devices} devices the batch is split over",
            f"{fix}, or pass devices=jax.local_devices()[:1] (one device, no split)",
        )


def shard_batched(
    batch_fun: Callable[..., Any],
    devices: Sequence[Any] | None = None,
    compiler_options: dict[str, Any] | None = FAST_COMPILE_OPTIONS,
) -> Callable[..., Any]:
    """A batch-level function, jitted, with its batch split over ``devices`` by ``jax.shard_map``.

    Each device runs ``batch_fun`` on its own block of ``n_envs / len(devices)`` envs, so
    ``batch_fun`` may look at its whole block (e.g. a ``lax.cond`` on "any env done"), but
    never at the other devices' envs.

    Args:
        batch_fun: a function of arrays with the env axis first (every argument and result is
            a pytree of ``(n, ...)`` arrays), e.g. ``jax.vmap(fun)``.
        devices: the devices (:func:`resolve_devices`; None: all local ones). With one
            device the result is plain ``jax.jit(batch_fun)``.
        compiler_options: XLA options of the compile (default
            :data:`~morphquad.scalarize.FAST_COMPILE_OPTIONS`).

    Returns:
        The jitted function: every argument has the env axis first, ``(n_envs, ...)``, with
        ``n_envs`` a multiple of the device count (else :class:`ConfigError`); every result
        has it first, split over the devices (``NamedSharding`` on the ``ENV_AXIS`` mesh axis).
    """
    devs = resolve_devices(devices)
    if len(devs) == 1:
        return jax.jit(batch_fun, compiler_options=compiler_options)
    mesh = Mesh(np.asarray(devs, dtype=object), (ENV_AXIS,))
    # check_vma=False: the step's scans carry values that are the same on every device
    # (constants of the model) next to per-env ones, which the varying-axes check rejects
    sharded = jax.shard_map(
        batch_fun,
        mesh=mesh,
        in_specs=PartitionSpec(ENV_AXIS),
        out_specs=PartitionSpec(ENV_AXIS),
        check_vma=False,
    )
    jitted = jax.jit(sharded, compiler_options=compiler_options)
    split = NamedSharding(mesh, PartitionSpec(ENV_AXIS))

    def run(*args: Any) -> Any:
        leaves = jax.tree_util.tree_leaves(args)
        if leaves:
            check_batch(int(np.shape(leaves[0])[0]), len(devs))
        # every argument split the same way (a no-op for this function's own results): one
        # compile, whether the arguments come from NumPy, one device or an earlier call
        return jitted(*jax.device_put(args, split))

    return run


def shard_vmap(
    fun: Callable[..., Any],
    devices: Sequence[Any] | None = None,
    compiler_options: dict[str, Any] | None = FAST_COMPILE_OPTIONS,
) -> Callable[..., Any]:
    """``jax.jit(jax.vmap(fun))`` with the batch split over ``devices`` by ``jax.shard_map``.

    Args:
        fun: a per-env function; every argument and result is a pytree of arrays.
        devices: the devices (:func:`resolve_devices`; None: all local ones). With one
            device the result is plain ``jax.jit(jax.vmap(fun))``.
        compiler_options: XLA options of the compile (default
            :data:`~morphquad.scalarize.FAST_COMPILE_OPTIONS`).

    Returns:
        The jitted batched function (:func:`shard_batched` of ``jax.vmap(fun)``): every
        argument has the env axis first, ``(n_envs, ...)``, with ``n_envs`` a multiple of the
        device count (else :class:`ConfigError` at the call); every result has it first.
    """
    return shard_batched(jax.vmap(fun), devices, compiler_options)


StepOutput = tuple[Array, MorphGapState, Array, Array, Array, dict[str, Any]]
"""``(obs, state, reward, terminated, truncated, info)`` of :func:`morphquad.envs.step`."""


class BatchedEnv(NamedTuple):
    """The task's batched, compiled functions (:func:`batched`).

    Attributes:
        reset: keys ``(n_envs, 2)`` -> ``(obs (n_envs, obs_dim), state)`` (batched
            :func:`morphquad.envs.reset`).
        step: keys ``(n_envs, 2)``, state, actions ``(n_envs, action_dim)`` ->
            ``(obs, state, reward, terminated, truncated, info)``, each with the env axis first
            (batched :func:`morphquad.envs.step`).
        devices: the devices the batch is split over (one: plain ``vmap``).
    """

    reset: Callable[[Array], tuple[Array, MorphGapState]]
    step: Callable[[Array, MorphGapState, Array], StepOutput]
    devices: tuple[Any, ...]


def compiler_options_for(params: MorphGapParams) -> dict[str, Any]:
    """XLA options for the task's batched functions: by :attr:`MorphGapParams.layout`.

    ``"array"``: :data:`~morphquad.scalarize.FAST_COMPILE_OPTIONS` (about half the compile
    time of XLA's defaults, the same run time). ``"scalar"``:
    :data:`~morphquad.scalarize.COMPILER_OPTIONS` (XLA's default pipeline keeping the
    layout's barriers): measured 1.2x the env-steps/s of the fast options at the same compile
    time (docs/morphgap.md, "Throughput").
    """
    return dict(COMPILER_OPTIONS if params.layout == "scalar" else FAST_COMPILE_OPTIONS)


def batched(params: MorphGapParams, devices: Sequence[Any] | None = None) -> BatchedEnv:
    """The task's ``reset`` and ``step``, vmapped, jitted and split over ``devices``.

    ``params`` is closed over (replicated on every device), compiled with
    :func:`compiler_options_for` it. The batch size must be a multiple
    of the device count (:func:`check_batch`). Every env's numbers are those of plain
    ``jax.jit(jax.vmap(...))`` (tests/test_env_parallel.py).

    Args:
        params: the task.
        devices: the devices (None: all local ones; one: no split).

    Returns:
        The :class:`BatchedEnv`.
    """
    devs = resolve_devices(devices)

    def r(k: Array) -> tuple[Array, MorphGapState]:
        return reset(k, params)

    def s(k: Array, st: MorphGapState, a: Array) -> StepOutput:
        return step(k, st, a, params)

    opts = compiler_options_for(params)
    return BatchedEnv(shard_vmap(r, devs, opts), shard_vmap(s, devs, opts), devs)
