"""Episodes of a policy in MorphGap, batched in JAX, and the Wilson interval of a success rate."""

from __future__ import annotations

import math
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array

from .core import MorphGapState, observation, reset, step
from .params import MorphGapParams

__all__ = ["OUTCOMES", "episode_outcomes", "wilson_interval"]

OUTCOMES = ("success", "contact", "crash", "timeout")
"""How an episode ends (exactly one per episode)."""


def episode_outcomes(
    params: MorphGapParams,
    policy: Callable[[Array], Array],
    keys: Array,
    delay: Array | int | None = None,
) -> dict[str, Array]:
    """Run one episode per key to its end (pure; jit it with ``params`` and ``policy`` fixed).

    Args:
        params: the task.
        policy: observation (params.obs_dim,) -> action (params.action_dim,), pure JAX.
        keys: ``jax.random`` keys, (N, 2) (or typed keys, (N,)).
        delay: the observation delay of every episode (agent steps, integer, at most
            ``params.delay_buffer - 1``; may be traced); None: the drawn one.

    Returns:
        ``success``, ``contact``, ``crash``, ``timeout`` (bool, (N,)), ``steps`` (agent steps
        to the end, (N,)) and ``return`` (the undiscounted return, (N,)).
    """

    def one(key: Array) -> dict[str, Array]:
        k_reset, k_step = jax.random.split(key)
        obs, state = reset(k_reset, params)
        if delay is not None:
            d = jnp.asarray(delay, state.episode.delay.dtype)
            state = eqx.tree_at(lambda s: s.episode.delay, state, d)
            obs = observation(state)
        zero = jnp.zeros((), bool)
        init = (obs, state, zero, {o: zero for o in OUTCOMES}, jnp.zeros(()), jnp.zeros((), int))

        def body(
            carry: tuple[Array, MorphGapState, Array, dict[str, Array], Array, Array], i: Array
        ) -> tuple[tuple[Array, MorphGapState, Array, dict[str, Array], Array, Array], None]:
            obs, state, done, out, ret, n = carry
            obs2, state2, reward, term, trunc, info = step(
                jax.random.fold_in(k_step, i), state, policy(obs), params
            )
            live = ~done
            out = {o: out[o] | (live & info[o]) for o in OUTCOMES}
            ret = ret + jnp.where(live, reward, 0.0)
            n = n + live.astype(n.dtype)
            return (obs2, state2, done | term | trunc, out, ret, n), None

        (_, _, _, out, ret, n), _ = jax.lax.scan(body, init, jnp.arange(params.max_episode_steps))
        return {**out, "steps": n, "return": ret}

    return jax.vmap(one)(keys)


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % by default).

    Wilson (1927), J. Am. Stat. Assoc. 22(158), 209-212: centre
    ``(p + z^2 / 2n) / (1 + z^2 / n)``, half-width ``z sqrt(p (1 - p) / n + z^2 / 4n^2) / (1 + z^2 / n)``.
    """
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes == 0 else max(0.0, centre - half)  # exact ends, not rounding
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (lo, hi)
