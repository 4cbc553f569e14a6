"""PPO on MorphGap in pure JAX with optax (docs/morphgap.md, "Training example").

Why a hand-written PPO and not a library: the env is a pair of pure JAX functions, so the
whole rollout (``lax.scan`` over a ``vmap`` of :func:`morphquad.envs.step`) and the update
compile into one XLA program, with no host round trip per step; Stable-Baselines3 or CleanRL's
PyTorch agents would step the env through Gymnasium from Python, one call per step (PureJaxRL,
Lu et al., NeurIPS 2022, measured the difference). The algorithm is PPO-clip (Schulman et al.,
arXiv 1707.06347, 2017) with GAE (Schulman et al., ICLR 2016), a Gaussian policy with a
learned state-independent log std and separate policy and value MLPs.

Run: ``python examples/train_morphgap_ppo.py --minutes 15 --out runs/ppo`` (writes
``curve.csv``, ``curve.json`` and ``delay_stress.json``); ``--smoke`` runs a tiny
configuration end to end.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
import warnings
from pathlib import Path
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import optax

from morphquad.envs import MorphGapParams, reset, step
from morphquad.envs.baseline import ScriptedPolicy, scripted_policy, scripted_shape
from morphquad.envs.evaluate import episode_outcomes, wilson_interval
from morphquad.scalarize import FAST_COMPILE_OPTIONS

warnings.filterwarnings("ignore", message=".*propellers overlap.*")  # the reference vehicle

DELAYS_MS = (0, 20, 40, 80)
HELD_OUT_SEED = 2026  # evaluation keys; training draws from --seed


class Config(NamedTuple):
    n_envs: int = 64
    n_steps: int = 64  # rollout length per update (agent steps)
    epochs: int = 4
    minibatches: int = 4
    gamma: float = 0.99
    lam: float = 0.95
    clip: float = 0.2
    lr: float = 3e-4
    vf_coef: float = 0.5
    ent_coef: float = 0.0
    max_grad_norm: float = 0.5
    hidden: int = 64
    eval_episodes: int = 64
    eval_every: int = 20  # updates


class Agent(eqx.Module):
    pi: eqx.nn.MLP
    v: eqx.nn.MLP
    log_std: jax.Array

    def __init__(self, obs_dim: int, act_dim: int, hidden: int, key: jax.Array) -> None:
        k1, k2 = jax.random.split(key)
        self.pi = eqx.nn.MLP(obs_dim, act_dim, hidden, 2, activation=jnp.tanh, key=k1)
        self.v = eqx.nn.MLP(obs_dim, "scalar", hidden, 2, activation=jnp.tanh, key=k2)
        self.log_std = jnp.full(act_dim, -0.7)

    def mean(self, obs: jax.Array) -> jax.Array:
        return self.pi(obs)

    def act(self, obs: jax.Array) -> jax.Array:  # deterministic, for evaluation
        return jnp.clip(self.pi(obs), -1.0, 1.0)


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


def make_rollout(params: MorphGapParams, cfg: Config):
    """One rollout of ``cfg.n_steps`` over ``cfg.n_envs`` envs, resetting an env where it ends."""

    def env_step(agent, carry, key):
        obs, state = carry
        k_a, k_s, k_r = jax.random.split(key, 3)
        mu = jax.vmap(agent.mean)(obs)
        a = mu + jnp.exp(agent.log_std) * jax.random.normal(k_a, mu.shape)
        logp = jax.vmap(log_prob, in_axes=(None, 0, 0))(agent, obs, a)
        val = jax.vmap(agent.v)(obs)
        ks = jax.random.split(k_s, cfg.n_envs)
        obs2, state2, rew, term, trunc, info = jax.vmap(step, in_axes=(0, 0, 0, None))(
            ks, state, a, params
        )
        done = term | trunc
        # a truncation bootstraps from the value of the state reached (it is not an end)
        rew = rew + cfg.gamma * jnp.where(trunc & ~term, jax.vmap(agent.v)(obs2), 0.0)
        obs_r, state_r = jax.vmap(reset, in_axes=(0, None))(
            jax.random.split(k_r, cfg.n_envs), params
        )

        def pick(x, y):
            return jnp.where(done.reshape((-1,) + (1,) * (x.ndim - 1)), x, y)

        state2 = jax.tree_util.tree_map(pick, state_r, state2)
        obs2 = pick(obs_r, obs2)
        batch = Batch(obs, a, logp, val, rew, term | trunc, info["success"], done)
        return (obs2, state2), batch

    def rollout(agent, obs, state, key):
        keys = jax.random.split(key, cfg.n_steps)

        def body(carry, k):
            return env_step(agent, carry, k)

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
    ratio = jnp.exp(logp - logp_old)
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    pg = -jnp.mean(jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - cfg.clip, 1 + cfg.clip) * adv))
    v = jax.vmap(agent.v)(obs)
    vf = 0.5 * jnp.mean((v - ret) ** 2)
    ent = jnp.sum(agent.log_std + 0.5 * jnp.log(2 * jnp.pi * jnp.e))
    return pg + cfg.vf_coef * vf - cfg.ent_coef * ent


def make_update(params: MorphGapParams, cfg: Config, opt):
    rollout = make_rollout(params, cfg)
    grad = eqx.filter_value_and_grad(ppo_loss)

    def update(agent, opt_state, obs, state, key):
        k_roll, k_perm = jax.random.split(key)
        obs, state, b = rollout(agent, obs, state, k_roll)
        adv, ret = gae(b, jax.vmap(agent.v)(obs), cfg)
        n = cfg.n_steps * cfg.n_envs
        flat = jax.tree_util.tree_map(
            lambda x: x.reshape((n,) + x.shape[2:]), (b.obs, b.act, b.logp, adv, ret)
        )

        arrays, static = eqx.partition(agent, eqx.is_array)  # scan carries arrays only

        def epoch(carry, k):
            def minibatch(carry, idx):
                arrays, opt_state = carry
                agent = eqx.combine(arrays, static)
                mb = jax.tree_util.tree_map(lambda x: x[idx], flat)
                loss, g = grad(agent, *mb, cfg)
                upd, opt_state = opt.update(g, opt_state, arrays)
                return (eqx.apply_updates(arrays, upd), opt_state), loss

            perm = jax.random.permutation(k, n).reshape(cfg.minibatches, -1)
            return jax.lax.scan(minibatch, carry, perm)

        (arrays, opt_state), losses = jax.lax.scan(
            epoch, (arrays, opt_state), jax.random.split(k_perm, cfg.epochs)
        )
        agent = eqx.combine(arrays, static)
        stats = {
            "reward_per_step": b.rew.mean(),
            "episodes_ended": b.ended.sum(),
            "successes": b.success.sum(),
            "loss": losses.mean(),
        }
        return agent, opt_state, obs, state, stats

    return eqx.filter_jit(update, compiler_options=FAST_COMPILE_OPTIONS)


def make_eval(params: MorphGapParams):
    def run(policy, keys, delay):
        return episode_outcomes(params, policy, keys, delay)

    return eqx.filter_jit(run, compiler_options=FAST_COMPILE_OPTIONS)


def success_of(evaluate, policy, n: int, delay=None) -> dict[str, Any]:
    keys = jax.random.split(jax.random.PRNGKey(HELD_OUT_SEED), n)
    out = jax.device_get(evaluate(policy, keys, None if delay is None else jnp.asarray(delay)))
    k = int(out["success"].sum())
    return {
        "success": k / n,
        "wilson95": wilson_interval(k, n),
        "contact": float(out["contact"].mean()),
        "crash": float(out["crash"].mean()),
        "timeout": float(out["timeout"].mean()),
    }


def train(params: MorphGapParams, cfg: Config, minutes: float, seed: int, out: Path) -> dict:
    key = jax.random.PRNGKey(seed)
    k_agent, k_env, key = jax.random.split(key, 3)
    agent = Agent(params.obs_dim, params.action_dim, cfg.hidden, k_agent)
    opt = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(cfg.lr))
    opt_state = opt.init(eqx.filter(agent, eqx.is_array))
    update = make_update(params, cfg, opt)
    evaluate = make_eval(params)
    obs, state = jax.jit(jax.vmap(reset, in_axes=(0, None)))(
        jax.random.split(k_env, cfg.n_envs), params
    )
    curve: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    i = 0
    while True:
        key, k = jax.random.split(key)
        agent, opt_state, obs, state, stats = update(agent, opt_state, obs, state, k)
        i += 1
        row = {k2: float(v) for k2, v in jax.device_get(stats).items()}
        row.update(
            update=i, env_steps=i * cfg.n_steps * cfg.n_envs, wall_s=time.perf_counter() - t0
        )
        last = time.perf_counter() - t0 > 60 * minutes
        if i % cfg.eval_every == 0 or last or i == 1:
            ev = success_of(evaluate, agent.act, cfg.eval_episodes)
            row.update(
                eval_success=ev["success"],
                eval_contact=ev["contact"],
                eval_crash=ev["crash"],
                eval_timeout=ev["timeout"],
            )
            print(
                f"update {i:4d} steps {row['env_steps']:8d} {row['wall_s']:6.0f} s  "
                f"reward/step {row['reward_per_step']:+.3f}  held-out success {ev['success']:.2f}",
                flush=True,
            )
        curve.append(row)
        if last:
            break
    return {"agent": agent, "curve": curve, "evaluate": evaluate}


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


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=15.0, help="training budget (wall clock)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("runs/morphgap_ppo"))
    ap.add_argument("--stress-episodes", type=int, default=200)
    ap.add_argument("--smoke", action="store_true", help="a tiny run end to end")
    args = ap.parse_args(argv)
    cfg = Config()
    params = MorphGapParams()
    stress_n = args.stress_episodes
    if args.smoke:
        cfg = cfg._replace(n_envs=4, n_steps=4, epochs=1, minibatches=1, eval_episodes=2)
        params = MorphGapParams(max_episode_steps=8)
        args.minutes, stress_n = 0.0, 2
    t0 = time.perf_counter()
    res = train(params, cfg, args.minutes, args.seed, args.out)
    stress = delay_stress(params, res["agent"], res["evaluate"], stress_n)
    meta = {
        "config": cfg._asdict(),
        "minutes": args.minutes,
        "seed": args.seed,
        "held_out_seed": HELD_OUT_SEED,
        "x64": bool(jax.config.read("jax_enable_x64")),
        "total_wall_s": time.perf_counter() - t0,
    }
    write(args.out, res["curve"], stress, meta)
    return {"curve": res["curve"], "stress": stress, "meta": meta}


if __name__ == "__main__":
    main()
