"""Autoreset inside a batched JAX program: fresh episodes for the ended envs only.

A training rollout (``lax.scan`` over the batched :func:`~morphquad.envs.step`) replaces each
ended episode by a fresh one. Under ``vmap`` a per-env ``lax.cond(done, reset, keep)`` becomes
a select that runs :func:`~morphquad.envs.reset` for every env at every step, and a batch-level
``lax.cond(any(done), ...)`` runs it for the whole batch at almost every step (with 256 envs
some episode ends at most steps). A reset costs about a tenth of a step, so either way the
rollout pays it for every env. :func:`reset_done` instead gathers the ended envs' keys into
``ceil(B / divisor)`` slots (several passes when more have ended), resets those and scatters
them back: each env gets exactly the value ``reset(key, params)`` gives it (the same function
on the same key), the other envs keep theirs.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

from ..config.validators import check_int
from .core import MorphGapState, reset
from .params import MorphGapParams

__all__ = ["RESET_DIVISOR", "reset_done"]

RESET_DIVISOR = 8
"""Default slots of one pass of :func:`reset_done`: ``ceil(B / RESET_DIVISOR)`` of ``B`` envs."""


def reset_done(
    keys: Array,
    done: Array,
    obs: Array,
    state: MorphGapState,
    params: MorphGapParams,
    divisor: int = RESET_DIVISOR,
) -> tuple[Array, MorphGapState]:
    """The batch with every env where ``done`` replaced by a fresh episode.

    Runs inside a jitted batch function (a rollout's step, a device's block under
    ``shard_map``; not under ``vmap``). Row ``i`` of the result is ``reset(keys[i], params)``
    where ``done[i]`` and ``(obs[i], state[i])`` elsewhere, bit for bit as a full batched reset
    followed by a ``where`` gives it. Cost: ``ceil(count / slots)`` resets of ``slots =
    ceil(B / divisor)`` envs, none when nothing ended. Not differentiated (a reset starts a
    new episode).

    Args:
        keys: reset keys, ``(B, 2)`` (``jax.random`` keys).
        done: ended envs, ``(B,)`` bool.
        obs: observations, ``(B, obs_dim)``.
        state: the batched :class:`~morphquad.envs.MorphGapState` (env axis first).
        params: the task.
        divisor: ``slots = ceil(B / divisor)`` envs per pass (an integer >= 1; 1: one pass
            over the whole batch).

    Returns:
        ``(obs, state)`` with the ended envs reset.
    """
    divisor = check_int(divisor, "divisor", 1)
    size = done.shape[0]
    slots = max(1, -(-size // divisor))
    count = jnp.sum(done.astype(jnp.int32))
    # the ended rows first, in order, then row `size` (out of range: dropped on scatter)
    (order,) = jnp.nonzero(done, size=size + slots, fill_value=size)
    fresh = jax.vmap(lambda k: reset(k, params))

    def one(i: Array, carry: tuple[Array, MorphGapState]) -> tuple[Array, MorphGapState]:
        o, s = carry
        idx = jax.lax.dynamic_slice_in_dim(order, i * slots, slots)
        o0, s0 = fresh(keys[jnp.minimum(idx, size - 1)])
        o = o.at[idx].set(o0, mode="drop")
        s = jax.tree_util.tree_map(lambda a, b: a.at[idx].set(b, mode="drop"), s, s0)
        return o, s

    out: tuple[Array, MorphGapState] = jax.lax.fori_loop(
        0, (count + slots - 1) // slots, one, (obs, state)
    )
    return out
