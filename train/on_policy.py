"""The on-policy program A2C, PPO and GAIL share: collect a rollout, (GAIL: relabel its rewards
with the discriminator), GAE, then the algorithm's update rule on the flat batch.

An algorithm supplies a ``Rule`` (GAE's lambda and the update, ``a2c.RULE``, ``ppo.RULE``) and,
for GAIL, a ``RewardModel`` whose state rides in a ``runner.Runner`` subclass.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import optax

from train import gae, hyper
from train.config import Config
from train.networks import env_spec, make_actor_critic
from train.rollout import RunningEpisodes, collect, reset_batch
from train.runner import Runner
from train.trainer import Trainer, chunk_layout, chunked, example_obs, flat, no_pretraining


@dataclasses.dataclass(frozen=True)
class Rule:
    """An on-policy update rule: GAE's lambda of a lane, and one update of a flat batch
    ``update(algo config, hyper, params, opt_state, optimizer, apply_fn, batch, key)
    -> (params, opt_state, metrics)``."""

    lam: Callable[[dict], Any]
    update: Callable


@dataclasses.dataclass(frozen=True)
class RewardModel:
    """A learned reward (GAIL's): ``init(key, hyper)`` gives the extra fields of a
    ``runner_type`` runner; ``relabel(runner, traj, expert, key) -> (reward, fields, metrics)``
    rewards a rollout and updates those fields."""

    runner_type: type
    init: Callable
    relabel: Callable


def actor_critic_optimizer(h: dict, params: dict) -> optax.GradientTransformation:
    """Adam with the actor's and the critic's learning rates (Table I), after global-norm clipping;
    ``h`` holds the lane's hyper-parameters (``train.hyper``)."""
    labels = {k: ("critic" if k == "critic" else "actor") for k in params}
    return optax.chain(
        optax.clip_by_global_norm(h["max_grad_norm"]),
        optax.multi_transform({"actor": optax.adam(h["lr_actor"]), "critic": optax.adam(h["lr_critic"])}, labels),
    )


def make_train(config: Config, env, expert, rule: Rule, pretrain: Callable | None = None,
               reward_model: RewardModel | None = None) -> Trainer:
    """The on-policy ``Trainer`` of ``rule``; ``pretrain(env, expert, ac, params, key, hyper)``
    initialises the actor (``train.imitation``), ``reward_model`` replaces the env's reward."""
    a = config.algo
    ac = make_actor_critic(config.network, env_spec(env))
    pretrain = pretrain or no_pretraining
    updates_per_chunk, per_update = chunk_layout(config)
    example = example_obs(env)
    runner_type = Runner if reward_model is None else reward_model.runner_type

    def value_fn(params, obs):
        return ac.apply(params, obs)[1]

    def init(key, env, expert, h=None):
        h = hyper.constants(config) if h is None else h
        k_net, k_il, k_env, k_reward, key = jax.random.split(key, 5)
        params = pretrain(env, expert, ac, ac.init(k_net, example), k_il, h)
        tx = actor_critic_optimizer(h, params)
        env_state, obs = reset_batch(env, k_env, a.num_envs)
        extra = {} if reward_model is None else reward_model.init(k_reward, h)
        return runner_type(params, tx.init(params), env_state, obs, RunningEpisodes.create(a.num_envs), key,
                           jnp.int32(0), h, **extra)

    def iteration(runner: Runner, env, expert):
        h = runner.hyper
        tx = actor_critic_optimizer(h, runner.params)
        key, k_roll, k_upd, k_reward = jax.random.split(runner.key, 4)
        (env_state, obs, stats, _), traj = collect(
            env, ac.apply, value_fn, runner.params, runner.env_state, runner.obs, runner.stats, k_roll, a.num_steps,
            unroll=config.train.unroll,
        )
        reward, extra, info = traj["reward"], {}, {}
        if reward_model is not None:
            reward, extra, info = reward_model.relabel(runner, traj, expert, k_reward)
        done = traj["terminated"] | traj["truncated"]
        targets, adv = gae.returns_and_advantages(
            reward, traj["value"], traj["next_value"], traj["terminated"], done, h["gamma"], rule.lam(h),
            unroll=config.train.unroll,
        )
        batch = flat({"obs": traj["obs"], "action": traj["action"], "logp": traj["logp"],
                      "value": traj["value"], "advantage": adv, "target": targets})
        params, opt_state, upd = rule.update(a, h, runner.params, runner.opt_state, tx, ac.apply, batch, k_upd)
        runner = runner.replace(params=params, opt_state=opt_state, env_state=env_state, obs=obs, stats=stats, key=key,
                                updates=runner.updates + 1, **extra)
        return runner, {**upd, **info}

    return Trainer(
        config, env, expert, init, chunked(iteration, updates_per_chunk, config.env.bank_size), lambda r: r.params,
        ac.logits, updates_per_chunk, per_update,
    )
