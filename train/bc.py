"""Behaviour cloning: maximise the masked log-likelihood of expert actions; ``train`` is the
imitation phase of other algorithms, ``make_train`` the program of BC alone."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import optax

from train import hyper
from train.distributions import MaskedCategorical
from train.networks import env_spec, make_actor_critic
from train.rollout import RunningEpisodes, collect, reset_batch
from train.runner import Runner
from train.trainer import Trainer, example_obs, train_env


def loss(params, logits_fn, batch):
    """Mean negative log-likelihood of ``batch["action"]`` and the accuracy of the policy mode."""
    dist = MaskedCategorical.create(logits_fn(params, batch["obs"]), batch["obs"].action_mask)
    nll = -jnp.mean(dist.log_prob(batch["action"]))
    accuracy = jnp.mean(dist.mode() == batch["action"])
    return nll, {"bc_loss": nll, "bc_accuracy": accuracy}


def sample(expert: dict, key: jax.Array, batch_size: int) -> dict:
    """A uniform minibatch (with replacement) of expert (obs, action) pairs."""
    size = expert["action"].shape[0]
    idx = jax.random.randint(key, (batch_size,), 0, size)
    return jax.tree.map(lambda x: x[idx], expert)


def fit(params, opt_state, tx, logits_fn, expert: dict, keys: jax.Array, batch_size: int):
    """One optimiser step per key on random expert minibatches, in one ``lax.scan``:
    ``(params, opt_state), metrics``."""

    def step(carry, k):
        params, opt_state = carry
        grads, info = jax.grad(loss, has_aux=True)(params, logits_fn, sample(expert, k, batch_size))
        updates, opt_state = tx.update(grads, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), info

    return jax.lax.scan(step, (params, opt_state), keys)


def train(params, logits_fn, expert: dict, key: jax.Array, *, steps: int, batch_size: int, lr: float):
    """``steps`` Adam steps on random expert minibatches, in one ``lax.scan``; returns params and metrics."""
    tx = optax.adam(lr)
    (params, _), info = fit(params, tx.init(params), tx, logits_fn, expert, jax.random.split(key, steps), batch_size)
    return params, info


def make_train(config, env, expert, pretrain=None) -> Trainer:
    """Behaviour cloning alone: each chunk is ``steps / chunks`` gradient steps; the progress line
    reports greedy episodes of the current policy (``num_envs`` envs, ``num_steps`` steps).
    ``pretrain`` is not used (BC is itself imitation)."""
    a, i = config.algo, config.imitation
    ac = make_actor_critic(config.network, env_spec(env))
    example = example_obs(env)
    steps_per_chunk = max(1, math.ceil(i.steps / config.train.chunks))

    def init(key, env, expert, h=None):
        h = hyper.constants(config) if h is None else h
        k_net, k_env, key = jax.random.split(key, 3)
        params = ac.init(k_net, example)
        env_state, obs = reset_batch(env, k_env, a.num_envs)
        return Runner(params, optax.adam(h["lr"]).init(params), env_state, obs, RunningEpisodes.create(a.num_envs),
                      key, jnp.int32(0), h)

    def chunk(runner: Runner, env, expert):
        tx = optax.adam(runner.hyper["lr"])
        env = train_env(env, jax.random.fold_in(runner.key, 1), config.env.bank_size)
        key, k_fit, k_roll = jax.random.split(runner.key, 3)
        (params, opt_state), info = fit(runner.params, runner.opt_state, tx, ac.logits, expert,
                                        jax.random.split(k_fit, steps_per_chunk), i.batch_size)
        (env_state, obs, stats, _), _ = collect(
            env, ac.apply, None, params, runner.env_state, runner.obs, runner.stats.cleared(), k_roll, a.num_steps,
            greedy=True,
        )
        runner = runner.replace(params=params, opt_state=opt_state, env_state=env_state, obs=obs, stats=stats, key=key,
                                updates=runner.updates + steps_per_chunk)
        return runner, {**jax.tree.map(jnp.mean, info), **stats.summary()}

    return Trainer(config, env, expert, init, chunk, lambda r: r.params, ac.logits, 1, a.num_envs * a.num_steps)
