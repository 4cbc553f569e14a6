"""PPO on MorphGap in pure JAX with optax (docs/morphgap.md, "Training example").

Why a hand-written PPO and not a library: the env is a pair of pure JAX functions, so the
whole rollout (``lax.scan`` over a ``vmap`` of :func:`morphquad.envs.step`) and the update
compile into one XLA program, with no host round trip per step; Stable-Baselines3 or CleanRL's
PyTorch agents would step the env through Gymnasium from Python, one call per step (PureJaxRL,
Lu et al., NeurIPS 2022, measured the difference). The algorithm is PPO-clip (Schulman et al.,
arXiv 1707.06347, 2017) with GAE (Schulman et al., ICLR 2016), a Gaussian policy with a
learned state-independent log std, separate policy and value MLPs, running observation
normalisation and per-minibatch advantage normalisation.

The policy's action (``--head``):

* ``fold`` (default): 3 set-point offsets and ONE fold parameter ``f`` in [-1, 1]; the arm
  commands are ``X + (f + 1) / 2 (S - X)``, between the X shape (45 deg) and the planner's
  passage shape ``S`` (:func:`morphquad.envs.baseline.scripted_shape`). The env still gets its
  7-vector (3 offsets, 4 arm commands through the servo model); the head is part of the policy.
* ``free``: the env's 7 actions directly (4 independent arm commands).

``--fold-init F`` (default 0: half folded) starts the fold output's mean at ``F`` (its last
layer's bias). ``F = 1`` is a stated prior of the task, not a learned result: every opening of
the default task (0.30-0.37 m wide) is narrower than the reference vehicle's X span (381 mm),
so a policy that passes must fold, and PPO then starts from the passage shape and learns when
and where to fly (it can still unfold).
``--forward-init A`` (default 0: hold position) likewise starts the north set-point offset's
mean at ``A`` (``A position_scale`` m ahead, a cruise of about ``A`` m/s with the PD position
loop, as the scripted baseline's ``ahead``): the prior that the goal lies north of the start.
With both, the initial policy flies straight north folded; PPO learns the steering onto the
opening's axis, the speed and the fold's timing.

Both cores (``--devices``, default 2): ``jax_num_cpu_devices`` makes one JAX CPU device per
core and the update is ``jax.shard_map``-ped over a mesh of them (axis ``"env"``): each device
steps its half of the envs, computes the gradient of its half of each minibatch, and the
gradients, advantage statistics and normaliser statistics are averaged over the devices
(``pmean``), so the devices' copies of the agent stay equal (data-parallel PPO).

Curriculum (``--curriculum``, pure PPO still): the openings of the training episodes are
widened by ``(1 - d)`` times (``--widen-width``, ``--widen-height``) and their offsets from the
start shrunk by the factor ``d``; the difficulty ``d`` (traced, no recompilation) rises by
``--curriculum-step`` whenever the training episodes' success rate over an update reaches
``--curriculum-threshold``. Evaluation is always on the default task (``MorphGapParams()``: the
issue's ranges), held-out keys (seed 2026), the deterministic mean action.

``--anneal-lr`` scales the learning rate linearly from ``--lr`` to 0 over the wall-clock budget
(the annealing of Schulman et al.'s PPO experiments), so the last updates change the policy
little.

Run: ``python examples/train_morphgap_ppo.py --minutes 15 --out runs/ppo`` (writes
``curve.csv``, ``curve.json`` and ``delay_stress.json``); ``--smoke`` runs a tiny
configuration end to end. The wall clock includes compilation and the periodic evaluations.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Any, NamedTuple

import jax


def use_cpu_devices(argv: list[str]) -> None:
    """Ask JAX for ``--devices`` CPU devices (default 2, one per core); a no-op once JAX runs.

    ``jax_num_cpu_devices`` only takes effect before JAX's first computation, so a script run
    sets it here, before anything else is imported. Unlike
    :func:`morphquad.envs.use_cpu_devices`, which raises then, a process that already ran JAX
    (a test importing this file) keeps the devices it has; :func:`make_mesh` uses as many of
    them as it can.
    """
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--devices", type=int, default=2)
    n = pre.parse_known_args(argv)[0].devices
    with contextlib.suppress(RuntimeError):  # the backend is up already: keep its devices
        jax.config.update("jax_num_cpu_devices", max(n, 1))


if __name__ == "__main__":
    use_cpu_devices(sys.argv[1:])

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import optax  # noqa: E402
from jax.sharding import NamedSharding  # noqa: E402
from jax.sharding import PartitionSpec as P  # noqa: E402

from morphquad.envs import MorphGapParams, RewardWeights, reset, step  # noqa: E402
from morphquad.envs.baseline import (  # noqa: E402
    ScriptedPolicy,
    scripted_policy,
    scripted_shape,
)
from morphquad.envs.core import observation, true_observation  # noqa: E402
from morphquad.envs.evaluate import episode_outcomes, wilson_interval  # noqa: E402
from morphquad.envs.params import X_SHAPE  # noqa: E402
from morphquad.errors import ConfigError  # noqa: E402
from morphquad.scalarize import FAST_COMPILE_OPTIONS  # noqa: E402

warnings.filterwarnings("ignore", message=".*propellers overlap.*")  # the reference vehicle

DELAYS_MS = (0, 20, 40, 80)
HELD_OUT_SEED = 2026  # evaluation keys; training draws from --seed


class Config(NamedTuple):
    n_envs: int = 128
    n_steps: int = 32  # rollout length per update (agent steps)
    epochs: int = 4
    minibatches: int = 4
    gamma: float = 0.99
    lam: float = 0.95
    clip: float = 0.2
    lr: float = 1e-3
    vf_coef: float = 0.5
    ent_coef: float = 0.0
    max_grad_norm: float = 0.5
    hidden: int = 64
    init_log_std: float = -1.0
    head: str = "fold"
    eval_episodes: int = 64
    eval_every_s: float = 90.0  # wall clock between held-out evaluations
    final_episodes: int = 500
    curriculum: bool = False
    widen_width: float = 0.15  # m added to the opening's width at difficulty 0
    widen_height: float = 0.15  # m added to the opening's height at difficulty 0
    curriculum_step: float = 0.1
    curriculum_threshold: float = 0.6
    shaping: float = 0.0  # weight of the potential-based off-axis shaping (1/m)
    bc_updates: int = 0  # behaviour cloning of the scripted baseline first (0: pure PPO)
    fold_init: float = 0.0  # initial mean of the fold head's f (-1: X, 0: half, +1: passage)
    forward_init: float = 0.0  # initial mean of the north set-point offset (action units)
    anneal_lr: bool = False  # learning rate linearly to 0 over the wall-clock budget


class Agent(eqx.Module):
    """Policy and value MLPs, the log std, and the observation normaliser's statistics.

    ``obs_mean``/``obs_var`` are updated from each rollout (not by the optimiser: they enter
    under ``stop_gradient``). ``shape`` is the passage shape of the fold head (rad, (4,)).
    """

    pi: eqx.nn.MLP
    v: eqx.nn.MLP
    log_std: jax.Array
    obs_mean: jax.Array
    obs_var: jax.Array
    obs_count: jax.Array
    shape: jax.Array
    arm_lo: jax.Array
    arm_hi: jax.Array
    head: str = eqx.field(static=True)

    def __init__(self, params: MorphGapParams, cfg: Config, key: jax.Array) -> None:
        k1, k2 = jax.random.split(key)
        act_dim = 4 if cfg.head == "fold" else params.action_dim
        d = params.obs_dim
        pi = eqx.nn.MLP(d, act_dim, cfg.hidden, 2, activation=jnp.tanh, key=k1)
        # a small last layer and no bias: the initial mean action is about 0 (hold position,
        # half folded) and the exploration comes from the std (Andrychowicz et al., ICLR 2021);
        # a random bias would be a constant set-point offset, a drift of up to 0.1 m/s
        # (--fold-init, --forward-init: the fold and north outputs' biases alone, stated
        # priors of the task: every opening is narrower than the X span, so a policy that
        # passes must fold; the goal lies north of the start)
        last = pi.layers[-1]
        bias = jnp.zeros_like(last.bias).at[0].set(cfg.forward_init)
        if cfg.head == "fold":
            bias = bias.at[3].set(cfg.fold_init)
        pi = eqx.tree_at(
            lambda m: (m.layers[-1].weight, m.layers[-1].bias), pi, (0.01 * last.weight, bias)
        )
        self.pi = pi
        self.v = eqx.nn.MLP(d, "scalar", cfg.hidden, 2, activation=jnp.tanh, key=k2)
        self.log_std = jnp.full(act_dim, cfg.init_log_std)
        self.obs_mean = jnp.zeros(d)
        self.obs_var = jnp.ones(d)
        self.obs_count = jnp.asarray(1e-4)
        self.shape = jnp.asarray(scripted_shape(params))
        af = params.template.airframe
        self.arm_lo, self.arm_hi = jnp.asarray(af.arm_min), jnp.asarray(af.arm_max)
        self.head = cfg.head

    def norm(self, obs: jax.Array) -> jax.Array:
        m, var = jax.lax.stop_gradient((self.obs_mean, self.obs_var))
        return jnp.clip((obs - m) / jnp.sqrt(var + 1e-8), -10.0, 10.0)

    def mean(self, obs: jax.Array) -> jax.Array:
        return self.pi(self.norm(obs))

    def value(self, obs: jax.Array) -> jax.Array:
        return self.v(self.norm(obs))

    def env_action(self, a: jax.Array) -> jax.Array:
        """The env's action (7,) from the policy's (4,) (fold head) or (7,) (free head)."""
        if self.head != "fold":
            return a
        s = 0.5 * (jnp.clip(a[3], -1.0, 1.0) + 1.0)
        shape = jax.lax.stop_gradient(self.shape)
        arms = X_SHAPE + s * (shape - X_SHAPE)
        a_arm = 2.0 * (arms - self.arm_lo) / (self.arm_hi - self.arm_lo) - 1.0
        return jnp.concatenate([a[:3], a_arm])

    def act(self, obs: jax.Array) -> jax.Array:  # deterministic, for evaluation
        return self.env_action(jnp.clip(self.mean(obs), -1.0, 1.0))


def update_normaliser(agent: Agent, obs: jax.Array, axis: str | None = None) -> Agent:
    """Merge a batch of observations (..., obs_dim) into the running mean and variance.

    Under ``shard_map`` (``axis`` the env axis) the batch is the union of the shards' equal
    halves: its mean is the mean of theirs and its variance the mean of their variances plus
    the spread of their means (exact for equal shard sizes).
    """
    x = obs.reshape(-1, obs.shape[-1])
    n, mb, vb = x.shape[0], x.mean(0), x.var(0)
    if axis is not None:
        m_all = jax.lax.pmean(mb, axis)
        vb = jax.lax.pmean(vb + (mb - m_all) ** 2, axis)
        mb, n = m_all, n * jax.lax.psum(1, axis)
    c = agent.obs_count
    tot = c + n
    delta = mb - agent.obs_mean
    mean = agent.obs_mean + delta * n / tot
    var = (agent.obs_var * c + vb * n + delta**2 * c * n / tot) / tot
    return eqx.tree_at(lambda a: (a.obs_mean, a.obs_var, a.obs_count), agent, (mean, var, tot))


def log_prob(agent: Agent, obs: jax.Array, a: jax.Array) -> jax.Array:
    mu, ls = agent.mean(obs), agent.log_std
    return jnp.sum(-0.5 * ((a - mu) / jnp.exp(ls)) ** 2 - ls - 0.5 * jnp.log(2 * jnp.pi))


class Batch(NamedTuple):
    obs: jax.Array
    act: jax.Array
    logp: jax.Array
    val: jax.Array
    rew: jax.Array
    done: jax.Array
    success: jax.Array
    ended: jax.Array
    contact: jax.Array
    crash: jax.Array


def curriculum_reset(key: jax.Array, params: MorphGapParams, cfg: Config, d: jax.Array):
    """:func:`reset` with the opening widened by ``(1 - d)`` and its offsets scaled by ``d``."""
    obs, state = reset(key, params)
    if not cfg.curriculum:
        return obs, state
    ep = state.episode
    h = params.start_height
    o = ep.opening
    opening = jnp.stack([o[0], o[1] * d, (o[2] + h) * d - h])
    ep = eqx.tree_at(
        lambda e: (e.opening, e.goal, e.width, e.height),
        ep,
        (
            opening,
            opening + jnp.array([params.goal_distance, 0.0, 0.0], o.dtype),
            ep.width + (1.0 - d) * cfg.widen_width,
            ep.height + (1.0 - d) * cfg.widen_height,
        ),
    )
    state = eqx.tree_at(lambda s: s.episode, state, ep)
    now = true_observation(state)
    state = eqx.tree_at(
        lambda s: (s.buffer, s.goal_distance),
        state,
        (jnp.broadcast_to(now, state.buffer.shape), jnp.linalg.norm(now[16:19])),
    )
    return observation(state), state


def off_axis(state) -> jax.Array:
    """The CoG's distance from the opening's axis before the wall is crossed, 0 after (m).

    The training shaping's potential is ``-shaping`` times it (Ng et al., ICML 1999: a
    potential-based term ``gamma phi(s') - phi(s)`` leaves the optimal policies unchanged).
    """
    rel = state.sim.plant.pos_w - state.episode.opening
    off = jnp.sqrt(rel[1] ** 2 + rel[2] ** 2 + 1e-12)
    return jnp.where(state.crossed, 0.0, off)


def make_rollout(params: MorphGapParams, cfg: Config, n_envs: int):
    """One rollout of ``cfg.n_steps`` over ``n_envs`` envs, resetting an env where it ends."""

    def env_step(agent, d, carry, key):
        obs, state = carry
        k_a, k_s, k_r = jax.random.split(key, 3)
        mu = jax.vmap(agent.mean)(obs)
        a = mu + jnp.exp(agent.log_std) * jax.random.normal(k_a, mu.shape)
        logp = jax.vmap(log_prob, in_axes=(None, 0, 0))(agent, obs, a)
        val = jax.vmap(agent.value)(obs)
        ks = jax.random.split(k_s, n_envs)
        env_a = jax.vmap(agent.env_action)(a)
        obs2, state2, rew, term, trunc, info = jax.vmap(step, in_axes=(0, 0, 0, None))(
            ks, state, env_a, params
        )
        done = term | trunc
        if cfg.shaping > 0.0:  # training only; the env's own reward is left as it is
            phi0 = -cfg.shaping * jax.vmap(off_axis)(state)
            phi1 = -cfg.shaping * jax.vmap(off_axis)(state2)
            rew = rew + cfg.gamma * phi1 - phi0
        # a truncation bootstraps from the value of the state reached (it is not an end)
        rew = rew + cfg.gamma * jnp.where(trunc & ~term, jax.vmap(agent.value)(obs2), 0.0)
        obs_r, state_r = jax.vmap(curriculum_reset, in_axes=(0, None, None, None))(
            jax.random.split(k_r, n_envs), params, cfg, d
        )

        def pick(x, y):
            return jnp.where(done.reshape((-1,) + (1,) * (x.ndim - 1)), x, y)

        state2 = jax.tree_util.tree_map(pick, state_r, state2)
        obs2 = pick(obs_r, obs2)
        batch = Batch(
            obs, a, logp, val, rew, done, info["success"], done, info["contact"], info["crash"]
        )
        return (obs2, state2), batch

    def rollout(agent, d, obs, state, key):
        keys = jax.random.split(key, cfg.n_steps)

        def body(carry, k):
            return env_step(agent, d, carry, k)

        (obs, state), batch = jax.lax.scan(body, (obs, state), keys)
        return obs, state, batch

    return rollout


def gae(batch: Batch, last_val: jax.Array, cfg: Config) -> tuple[jax.Array, jax.Array]:
    def back(carry, x):
        adv, nxt = carry
        rew, val, done = x
        delta = rew + cfg.gamma * nxt * (1 - done) - val
        adv = delta + cfg.gamma * cfg.lam * (1 - done) * adv
        return (adv, val), adv

    _, adv = jax.lax.scan(
        back,
        (jnp.zeros_like(last_val), last_val),
        (batch.rew, batch.val, batch.done.astype(batch.rew.dtype)),
        reverse=True,
    )
    return adv, adv + batch.val


def ppo_loss(agent: Agent, obs, act, logp_old, adv, ret, cfg: Config):
    logp = jax.vmap(log_prob, in_axes=(None, 0, 0))(agent, obs, act)
    ratio = jnp.exp(logp - logp_old)  # adv: normalised over the minibatch by the caller
    pg = -jnp.mean(jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - cfg.clip, 1 + cfg.clip) * adv))
    v = jax.vmap(agent.value)(obs)
    vf = 0.5 * jnp.mean((v - ret) ** 2)
    ent = jnp.sum(agent.log_std + 0.5 * jnp.log(2 * jnp.pi * jnp.e))
    return pg + cfg.vf_coef * vf - cfg.ent_coef * ent


def make_mesh(cfg: Config, devices: int):
    """A 1-D mesh (axis ``"env"``) over the first ``devices`` JAX devices.

    The env batch is split over it: each device (a CPU core under ``jax_num_cpu_devices``)
    steps ``n_envs / devices`` envs and computes the PPO gradient of its part of each
    minibatch; the gradients are averaged over the devices (``pmean``), so every device applies
    the same Adam step to its copy of the agent (data-parallel PPO).
    """
    n = min(devices, len(jax.devices()))
    if n < 1 or cfg.n_envs % n != 0:
        raise ConfigError(
            "devices", devices, f"a divisor of n_envs = {cfg.n_envs}", "pick --devices 1 or 2"
        )
    return jax.sharding.Mesh(jax.devices()[:n], ("env",))


def make_update(params: MorphGapParams, cfg: Config, opt, mesh, static):
    """One PPO update (rollout, GAE, epochs of minibatches, normaliser), shard-mapped.

    ``static`` is the agent's non-array part (``eqx.partition``); the update takes and returns
    its array part (replicated), the optimiser state (replicated) and the envs (split).
    """
    n_dev = mesh.devices.size
    n_local = cfg.n_envs // n_dev
    rollout = make_rollout(params, cfg, n_local)
    grad = eqx.filter_value_and_grad(ppo_loss)
    ax = "env"

    def local(arrays, opt_state, obs, state, key, d, lr_scale):
        agent = eqx.combine(arrays, static)
        key = jax.random.fold_in(key, jax.lax.axis_index(ax))  # each shard its own draws
        k_roll, k_perm = jax.random.split(key)
        obs, state, b = rollout(agent, d, obs, state, k_roll)
        adv, ret = gae(b, jax.vmap(agent.value)(obs), cfg)
        n = cfg.n_steps * n_local
        flat = jax.tree_util.tree_map(
            lambda x: x.reshape((n,) + x.shape[2:]), (b.obs, b.act, b.logp, adv, ret)
        )

        def epoch(carry, k):
            def minibatch(carry, idx):
                arrays, opt_state = carry
                o, a, lp, adv, ret = jax.tree_util.tree_map(lambda x: x[idx], flat)
                m = jax.lax.pmean(adv.mean(), ax)  # over the whole minibatch (all shards)
                sd = jnp.sqrt(jax.lax.pmean(jnp.mean((adv - m) ** 2), ax))
                adv = (adv - m) / (sd + 1e-8)
                loss, g = grad(eqx.combine(arrays, static), o, a, lp, adv, ret, cfg)
                g = jax.lax.pmean(eqx.filter(g, eqx.is_array), ax)
                upd, opt_state = opt.update(g, opt_state, arrays)
                upd = jax.tree_util.tree_map(lambda u: lr_scale * u, upd)  # Adam: lr x scale
                return (eqx.apply_updates(arrays, upd), opt_state), jax.lax.pmean(loss, ax)

            perm = jax.random.permutation(k, n).reshape(cfg.minibatches, -1)
            return jax.lax.scan(minibatch, carry, perm)

        (arrays, opt_state), losses = jax.lax.scan(
            epoch, (arrays, opt_state), jax.random.split(k_perm, cfg.epochs)
        )
        agent = update_normaliser(eqx.combine(arrays, static), b.obs, ax)

        def total(x):
            return jax.lax.psum(x.sum(), ax)

        stats = {
            "reward_per_step": jax.lax.pmean(b.rew.mean(), ax),
            "episodes_ended": total(b.ended),
            "successes": total(b.success),
            "contacts": total(b.contact),
            "crashes": total(b.crash),
            "fold_mean": jax.lax.pmean(jnp.mean(b.act[..., 3]), ax)
            if cfg.head == "fold"
            else jnp.zeros(()),
            "loss": losses.mean(),
            "mean_std": jnp.exp(agent.log_std).mean(),
        }
        return eqx.filter(agent, eqx.is_array), opt_state, obs, state, stats

    env, rep = P(ax), P()
    update = jax.shard_map(
        local,
        mesh=mesh,
        in_specs=(rep, rep, env, env, rep, rep, rep),
        out_specs=(rep, rep, env, env, rep),
        check_vma=False,
    )
    return eqx.filter_jit(update, compiler_options=FAST_COMPILE_OPTIONS)


def make_eval(params: MorphGapParams, mesh):
    """Held-out episodes (:func:`episode_outcomes`), their keys split over the mesh's devices.

    Each episode is computed as it would be alone (the envs never interact); a number of
    episodes that the devices do not divide runs on one device.
    """

    def run(policy, keys, delay):
        if keys.shape[0] % mesh.devices.size != 0:
            return episode_outcomes(params, policy, keys, delay)
        arrays, static = eqx.partition(policy, eqx.is_array)

        def local(arrays, keys, delay):
            return episode_outcomes(params, eqx.combine(arrays, static), keys, delay)

        return jax.shard_map(
            local,
            mesh=mesh,
            in_specs=(P(), P("env"), P()),
            out_specs=P("env"),
            check_vma=False,
        )(arrays, keys, delay)

    return eqx.filter_jit(run, compiler_options=FAST_COMPILE_OPTIONS)


def success_of(evaluate, policy, n: int, delay=None) -> dict[str, Any]:
    keys = jax.random.split(jax.random.PRNGKey(HELD_OUT_SEED), n)
    out = jax.device_get(evaluate(policy, keys, None if delay is None else jnp.asarray(delay)))
    k = int(out["success"].sum())
    return {
        "n": n,
        "success": k / n,
        "wilson95": wilson_interval(k, n),
        "contact": float(out["contact"].mean()),
        "crash": float(out["crash"].mean()),
        "timeout": float(out["timeout"].mean()),
    }


def behaviour_clone(agent: Agent, params: MorphGapParams, cfg: Config, key: jax.Array) -> Agent:
    """Warm start (``--bc-updates N``, off by default): fit the policy's mean to the scripted
    baseline's actions on one rollout of it (``cfg.n_envs`` episodes of the training task).

    The fold head's target fold is +1 where the baseline commands its passage shape, -1 at the
    X shape. N Adam steps of the mean-squared error on minibatches of 1024 samples.
    """
    pol = ScriptedPolicy(jnp.asarray(scripted_shape(params)))

    def collect(key):
        def one(k):
            obs, state = curriculum_reset(k, params, cfg, jnp.asarray(1.0))

            def body(c, i):
                obs, state = c
                a = scripted_policy(pol, obs, params)
                obs2, state2, *_ = step(jax.random.fold_in(k, i), state, a, params)
                return (obs2, state2), (obs, a)

            _, out = jax.lax.scan(body, (obs, state), jnp.arange(params.max_episode_steps))
            return out

        return jax.vmap(one)(jax.random.split(key, cfg.n_envs))

    k_c, k_fit = jax.random.split(key)
    obs, act = jax.jit(collect)(k_c)
    obs, act = obs.reshape(-1, obs.shape[-1]), act.reshape(-1, act.shape[-1])
    if cfg.head == "fold":
        folded = act[:, 3] < 2.0 * (X_SHAPE - agent.arm_lo) / (agent.arm_hi - agent.arm_lo) - 1.0
        act = jnp.concatenate([act[:, :3], jnp.where(folded, 1.0, -1.0)[:, None]], axis=1)
    agent = update_normaliser(agent, obs)
    opt = optax.adam(1e-3)
    arrays, static = eqx.partition(agent, eqx.is_array)
    opt_state = opt.init(arrays)

    def loss(arrays, o, a):
        ag = eqx.combine(arrays, static)
        return jnp.mean((jax.vmap(ag.mean)(o) - a) ** 2)

    @jax.jit
    def fit(arrays, opt_state, k):
        def body(c, k):
            arrays, opt_state = c
            idx = jax.random.randint(k, (1024,), 0, obs.shape[0])
            val, g = jax.value_and_grad(loss)(arrays, obs[idx], act[idx])
            upd, opt_state = opt.update(g, opt_state, arrays)
            return (optax.apply_updates(arrays, upd), opt_state), val

        return jax.lax.scan(body, (arrays, opt_state), jax.random.split(k, cfg.bc_updates))

    (arrays, _), losses = fit(arrays, opt_state, k_fit)
    print(f"behaviour cloning: {obs.shape[0]} samples, MSE {float(losses[-1]):.4f}", flush=True)
    return eqx.combine(arrays, static)


def make_optimizer(cfg: Config):
    return optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(cfg.lr, eps=1e-5))


def train(
    params: MorphGapParams,
    eval_params: MorphGapParams,
    cfg: Config,
    minutes: float,
    seed: int,
    devices: int = 1,
) -> dict:
    """Train for ``minutes`` of wall clock (compilation and evaluations included)."""
    t0 = time.perf_counter()
    key = jax.random.PRNGKey(seed)
    k_agent, k_env, key = jax.random.split(key, 3)
    agent = Agent(params, cfg, k_agent)
    if cfg.bc_updates > 0:
        agent = behaviour_clone(agent, params, cfg, jax.random.fold_in(k_agent, 1))
    mesh = make_mesh(cfg, devices)
    # strong dtypes, replicated on the mesh: the types and shardings that the update returns,
    # so its second call does not compile again
    rep = NamedSharding(mesh, P())
    arrays, static = eqx.partition(agent, eqx.is_array)
    arrays = jax.device_put(jax.tree_util.tree_map(lambda x: jnp.asarray(x, x.dtype), arrays), rep)
    opt = make_optimizer(cfg)
    opt_state = jax.device_put(
        jax.tree_util.tree_map(lambda x: jnp.asarray(x, x.dtype), opt.init(arrays)), rep
    )
    n_dev = mesh.devices.size
    print(f"{n_dev} device(s) of {len(jax.devices())}, {cfg.n_envs // n_dev} envs each", flush=True)
    update = make_update(params, cfg, opt, mesh, static)
    evaluate = make_eval(eval_params, mesh)
    d = 0.0 if cfg.curriculum else 1.0
    obs, state = jax.jit(
        lambda k, d: jax.vmap(curriculum_reset, in_axes=(0, None, None, None))(k, params, cfg, d),
        out_shardings=NamedSharding(mesh, P("env")),
    )(jax.random.split(k_env, cfg.n_envs), jnp.asarray(d))
    curve: list[dict[str, Any]] = []
    i, last_eval, lr_scale = 0, -1e9, 1.0
    while True:
        key, k = jax.random.split(key)
        t_up = time.perf_counter()
        arrays, opt_state, obs, state, stats = update(
            arrays, opt_state, obs, state, k, jnp.asarray(d), jnp.asarray(lr_scale)
        )
        stats = jax.device_get(stats)  # waits for the update
        t_up = time.perf_counter() - t_up
        agent = eqx.combine(arrays, static)
        i += 1
        row = {k2: float(v) for k2, v in stats.items()}
        rate = row["successes"] / max(row["episodes_ended"], 1.0)
        row.update(update=i, env_steps=i * cfg.n_steps * cfg.n_envs, difficulty=d)
        row.update(train_success=rate, load1=os.getloadavg()[0], update_s=t_up)
        row["update_env_steps_per_s"] = cfg.n_steps * cfg.n_envs / t_up
        if cfg.curriculum and row["episodes_ended"] >= 8 and rate >= cfg.curriculum_threshold:
            d = min(1.0, d + cfg.curriculum_step)
        wall = time.perf_counter() - t0
        last = wall > 60 * minutes
        row["lr"] = cfg.lr * lr_scale  # this update's
        if cfg.anneal_lr:  # linear to 0 over the wall-clock budget (PPO's usual annealing)
            lr_scale = max(0.0, 1.0 - wall / max(60.0 * minutes, 1e-9))
        if wall - last_eval >= cfg.eval_every_s or last:
            ev = success_of(evaluate, agent.act, cfg.eval_episodes)
            last_eval = time.perf_counter() - t0
            row.update({f"eval_{k2}": ev[k2] for k2 in ("success", "contact", "crash", "timeout")})
            print(
                f"update {i:4d} steps {row['env_steps']:8d} {wall:6.0f} s  d {d:.2f}  "
                f"reward/step {row['reward_per_step']:+.3f}  train success {rate:.2f} "
                f"(ended {row['episodes_ended']:.0f}, contacts {row['contacts']:.0f}, "
                f"crashes {row['crashes']:.0f}, fold {row['fold_mean']:+.2f})  "
                f"held-out success {ev['success']:.2f} (contact {ev['contact']:.2f}, "
                f"crash {ev['crash']:.2f})  load {row['load1']:.1f}",
                flush=True,
            )
        row["wall_s"] = time.perf_counter() - t0
        curve.append(row)
        if last:
            break
    return {"agent": agent, "curve": curve, "evaluate": evaluate, "devices": mesh.devices.size}


def delay_stress(params: MorphGapParams, agent: Agent, evaluate, n: int) -> list[dict[str, Any]]:
    pol = ScriptedPolicy(jnp.asarray(scripted_shape(params)))

    def scripted(o):
        return scripted_policy(pol, o, params)

    rows = []
    for ms in DELAYS_MS:
        d = round(ms / 1000 / params.agent_dt)
        rows.append(
            {
                "delay_ms": ms,
                "ppo": success_of(evaluate, agent.act, n, d),
                "scripted_adrc": success_of(evaluate, scripted, n, d),
            }
        )
        print(
            f"delay {ms:3d} ms: PPO {rows[-1]['ppo']['success']:.3f}  "
            f"scripted {rows[-1]['scripted_adrc']['success']:.3f}",
            flush=True,
        )
    return rows


def write(out: Path, curve: list[dict[str, Any]], stress: list[dict[str, Any]], meta: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    keys = sorted({k for r in curve for k in r})
    with open(out / "curve.csv", "w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(curve)
    (out / "curve.json").write_text(json.dumps({"meta": meta, "curve": curve}, indent=1) + "\n")
    (out / "delay_stress.json").write_text(
        json.dumps({"meta": meta, "rows": stress}, indent=1) + "\n"
    )


def parse(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--minutes", type=float, default=15.0, help="training budget (wall clock)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("runs/morphgap_ppo"))
    ap.add_argument("--stress-episodes", type=int, default=200)
    ap.add_argument("--x64", action="store_true", help="float64 (jax_enable_x64)")
    ap.add_argument("--train-substeps", type=int, default=None, help="RK4 substeps in training")
    ap.add_argument(
        "--reward",
        type=float,
        nargs=5,
        default=None,
        metavar=("PROGRESS", "ALIGNMENT", "RATE", "SUCCESS", "CRASH"),
        help="training reward weights (RewardWeights); evaluation counts successes only",
    )
    ap.add_argument(
        "--layout",
        choices=("array", "scalar"),
        default="scalar",
        help="MorphGapParams.layout of the envs (scalar: faster batches, longer compile)",
    )
    ap.add_argument("--smoke", action="store_true", help="a tiny run end to end")
    ap.add_argument(
        "--devices",
        type=int,
        default=2,
        help="CPU devices (cores) to split the envs over (jax_num_cpu_devices)",
    )
    for f, default in Config._field_defaults.items():
        name = "--" + f.replace("_", "-")
        if isinstance(default, bool):
            ap.add_argument(name, action="store_true", default=default)
        elif f != "head":
            ap.add_argument(name, type=type(default), default=default)
    ap.add_argument("--head", choices=("fold", "free"), default=Config().head)
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> dict:
    args = parse(argv)
    if args.x64:
        jax.config.update("jax_enable_x64", True)
    use_cpu_devices(argv if argv is not None else sys.argv[1:])  # no-op if JAX runs already
    cfg = Config(**{f: getattr(args, f) for f in Config._fields})
    eval_params = MorphGapParams(layout=args.layout)  # the layout: how, not what, it computes
    train_kw: dict[str, Any] = {}
    if args.train_substeps is not None:
        train_kw["physics_substeps"] = args.train_substeps
    if args.reward is not None:
        train_kw["reward"] = RewardWeights(*args.reward)
    stress_n, minutes = args.stress_episodes, args.minutes
    if args.smoke:
        cfg = cfg._replace(
            n_envs=4, n_steps=4, epochs=1, minibatches=1, eval_episodes=2, final_episodes=2
        )
        eval_params = MorphGapParams(max_episode_steps=8, layout=args.layout)
        train_kw["max_episode_steps"] = 8
        minutes, stress_n = 0.0, 2
    params = MorphGapParams(**{**_kwargs_of(eval_params), **train_kw})
    t0 = time.perf_counter()
    res = train(params, eval_params, cfg, minutes, args.seed, args.devices)
    train_s = time.perf_counter() - t0
    final = success_of(res["evaluate"], res["agent"].act, cfg.final_episodes)
    print(f"final held-out success {final['success']:.3f} {final['wilson95']}", flush=True)
    stress = delay_stress(eval_params, res["agent"], res["evaluate"], stress_n)
    meta = {
        "config": cfg._asdict(),
        "argv": sys.argv[1:] if argv is None else argv,
        "minutes": minutes,
        "seed": args.seed,
        "held_out_seed": HELD_OUT_SEED,
        "x64": bool(jax.config.read("jax_enable_x64")),
        "train_overrides": {k: str(v) for k, v in train_kw.items()},
        "devices": res["devices"],
        "train_wall_s": train_s,
        "final_held_out": final,
        "load_avg_end": os.getloadavg(),
        "total_wall_s": time.perf_counter() - t0,
    }
    write(args.out, res["curve"], stress, meta)
    eqx.tree_serialise_leaves(args.out / "agent.eqx", res["agent"])
    return {"curve": res["curve"], "stress": stress, "meta": meta, "final": final}


def _kwargs_of(p: MorphGapParams) -> dict[str, Any]:
    """The fields of ``p`` that its constructor takes (all but the built template)."""
    return {f: getattr(p, f) for f in p.__dataclass_fields__ if f != "template"}


if __name__ == "__main__":
    main()
