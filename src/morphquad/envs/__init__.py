"""MorphGap: a learning environment for actuated morphing (docs/morphgap.md).

The pure JAX core (:func:`reset`, :func:`step`, :class:`MorphGapParams`) needs nothing beyond
morphquad's own dependencies. With Gymnasium installed (``pip install morphquad[rl]``),
importing this package also registers ``morphquad/MorphGap-v0`` and
``morphquad/MorphGapRigid-v0`` (:mod:`morphquad.envs.gym`).
"""

from __future__ import annotations

from .autoreset import reset_done
from .core import (
    REWARD_TERMS,
    Episode,
    MorphGapState,
    arm_action,
    episode_model,
    observation,
    rates_control,
    reset,
    step,
    true_observation,
)
from .parallel import (
    BatchedEnv,
    batched,
    compiler_options_for,
    shard_batched,
    shard_vmap,
    use_cpu_devices,
)
from .params import ActionMode, MorphGapParams, RewardWeights

__all__ = [
    "REWARD_TERMS",
    "ActionMode",
    "BatchedEnv",
    "Episode",
    "MorphGapParams",
    "MorphGapState",
    "RewardWeights",
    "arm_action",
    "batched",
    "compiler_options_for",
    "episode_model",
    "observation",
    "rates_control",
    "reset",
    "reset_done",
    "shard_batched",
    "shard_vmap",
    "step",
    "true_observation",
    "use_cpu_devices",
]

try:  # Gymnasium is optional: the pure JAX core works without it
    import gymnasium as _gymnasium  # noqa: F401
except ImportError:  # pragma: no cover - exercised where gymnasium is not installed
    pass
else:
    from .gym import register_envs

    register_envs()
