"""The scripted MorphGap baseline: the morph-aware planner's shape with the GPI-ADRC cascade.

:func:`scripted_shape` asks :func:`morphquad.planning.plan_gap_traversal` (host side, once per
task) for the shape that passes the task's narrowest and lowest opening; a shape that fits it
fits every drawn opening, each being at least as wide and as high. :func:`scripted_policy` is a
pure JAX function of the (delayed) observation: in position mode it sets points on the
opening's axis a fixed distance ahead, folds to the planned shape a distance before the wall
and unfolds once the vehicle is a body length past it; the inner loops are morphquad's cascade.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jax import Array

from ..errors import ConfigError
from ..planning import plan_gap_traversal
from ..world import Wall
from .params import X_SHAPE, MorphGapParams

__all__ = ["ScriptedPolicy", "scripted_policy", "scripted_shape"]


def scripted_shape(params: MorphGapParams) -> np.ndarray:
    """The planner's shape (rad), (4,), for the narrowest, lowest opening of ``params``.

    Raises:
        morphquad.planning.PlanningError: no shape of the vehicle passes that opening.
    """
    af = params.vehicle()
    h = params.start_height
    wall = Wall(
        center_ned=jnp.asarray([2.0, 0.0, -h]),
        width=jnp.asarray(params.width_range[0]),
        height=jnp.asarray(params.height_range[0]),
        thickness=jnp.asarray(params.wall_thickness),
        kind="window",
    )
    plan = plan_gap_traversal(
        af,
        wall,  # type: ignore[arg-type]  # a Wall is a WallLike
        np.array([0.0, 0.0, -h]),
        np.array([4.0, 0.0, -h]),
        n_grid=0,
    )
    return np.asarray(plan.shape.arm_angles, float)


class ScriptedPolicy(eqx.Module):
    """The scripted baseline's settings (position mode only).

    Attributes:
        shape: the passage shape (rad), (4,) (:func:`scripted_shape`).
        ahead: how far ahead of the vehicle along north the set point lies (m): the cruise
            speed is about ``ahead kp / kd`` = ``ahead`` m/s with the PD position loop's gains.
        fold_distance: fold when the CoG is closer than this to the wall's mid-plane (m).
        unfold_distance: unfold when the CoG is this far past it (m).
        align_distance: before this distance to the wall the set point stays level with the
            opening's centre along north until the lateral and vertical errors are under
            ``align_tolerance`` (m).
    """

    shape: Array
    ahead: float = 0.5
    fold_distance: float = 1.2
    unfold_distance: float = 0.4
    align_distance: float = 0.6
    align_tolerance: float = 0.03


def scripted_policy(policy: ScriptedPolicy, obs: Array, params: MorphGapParams) -> Array:
    """The baseline's action for one observation (docs/morphgap.md, "Scripted baseline").

    Args:
        policy: the :class:`ScriptedPolicy`.
        obs: an observation, (params.obs_dim,).
        params: the task (``action_mode = "position"``).

    Returns:
        The action, (params.action_dim,), in [-1, 1].
    """
    if params.action_mode != "position":
        raise ConfigError(
            "MorphGapParams.action_mode", params.action_mode, "'position' for the scripted baseline"
        )
    rel = obs[0:3]  # CoG minus the opening's centre (m, NED)
    to_goal = obs[18:21]
    lateral_error = jnp.sqrt(rel[1] ** 2 + rel[2] ** 2)
    near = rel[0] > -policy.align_distance
    aligned = lateral_error < policy.align_tolerance
    forward = jnp.where(near | aligned, policy.ahead, 0.0)
    forward = jnp.where(rel[0] < -policy.align_distance - 0.2, policy.ahead, forward)
    forward = jnp.minimum(forward, to_goal[0])
    offset = jnp.stack([forward, -rel[1], -rel[2]])
    offset = jnp.where(rel[0] > 0.2, to_goal, offset)  # past the wall: to the goal
    a_pos = jnp.clip(offset / params.position_scale, -1.0, 1.0)
    if params.rigid:
        return a_pos
    af = params.template.airframe
    fold = (rel[0] > -policy.fold_distance) & (rel[0] < policy.unfold_distance)
    arms = jnp.where(fold, policy.shape, jnp.full(4, X_SHAPE))
    a_arm = 2.0 * (arms - af.arm_min) / (af.arm_max - af.arm_min) - 1.0
    return jnp.concatenate([a_pos, jnp.clip(a_arm, -1.0, 1.0)])
