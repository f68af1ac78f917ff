"""GAIL: a discriminator D(s, a) against expert pairs, and a policy rewarded by the discriminator.

The discriminator loss is the paper's eq. (1), ``L = -E_expert[log D] - E_policy[log(1 - D)]``
(expert pairs labelled 1). The policy reward is ``-log(1 - D(s, a))`` from the current
discriminator, normalised by running statistics; the discriminator and policy updates are
interleaved in the same jitted program (``make_train``: ``train.on_policy`` with PPO's or A2C's
rule and the discriminator as its ``RewardModel``), one rollout at a time.
"""

from __future__ import annotations

from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import optax
from flax import struct

from train import a2c, bc, on_policy, ppo
from train.grads import mean_grad
from train.networks import env_spec, make_discriminator
from train.runner import Runner
from train.trainer import example_obs, flat


@struct.dataclass
class RunningStats:
    """Running mean and variance of a scalar stream (parallel Welford merge)."""

    mean: jax.Array
    var: jax.Array
    count: jax.Array

    @classmethod
    def create(cls) -> RunningStats:
        return cls(jnp.zeros(()), jnp.ones(()), jnp.asarray(1e-4))

    def update(self, x: jax.Array) -> RunningStats:
        x = x.reshape(-1)
        n = x.shape[0]
        b_mean, b_var = jnp.mean(x), jnp.var(x)
        total = self.count + n
        delta = b_mean - self.mean
        mean = self.mean + delta * n / total
        m2 = self.var * self.count + b_var * n + delta**2 * self.count * n / total
        return RunningStats(mean, m2 / total, total)

    def normalise(self, x: jax.Array) -> jax.Array:
        return (x - self.mean) / jnp.sqrt(self.var + 1e-8)


def discriminator_loss(params, disc_apply, expert: dict, policy: dict):
    """Eq. (1) with logits: ``softplus(-l)`` is ``-log D`` and ``softplus(l)`` is ``-log(1 - D)``."""
    l_exp = disc_apply(params, expert["obs"], expert["action"])
    l_pol = disc_apply(params, policy["obs"], policy["action"])
    loss = jnp.mean(jax.nn.softplus(-l_exp)) + jnp.mean(jax.nn.softplus(l_pol))
    accuracy = 0.5 * (jnp.mean(l_exp > 0) + jnp.mean(l_pol < 0))
    return loss, {"disc_loss": loss, "disc_accuracy": accuracy}


def reward(params, disc_apply, obs, action) -> jax.Array:
    """The policy's GAIL reward ``-log(1 - D(s, a))`` = ``softplus(logit)``."""
    return jax.nn.softplus(disc_apply(params, obs, action))


def update_discriminator(params, opt_state, tx, disc_apply, expert: dict, policy: dict, microbatch_size: int = 0):
    """One step on equal-sized expert and policy batches, the gradient accumulated over
    microbatches of ``microbatch_size`` pairs (0: one pass)."""
    grads, info = mean_grad(lambda p, b: discriminator_loss(p, disc_apply, b["expert"], b["policy"]), params,
                            {"expert": expert, "policy": policy}, microbatch_size)
    updates, opt_state = tx.update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state, info


@struct.dataclass
class GailRunner(Runner):
    """A GAIL lane: the policy's runner, the discriminator, its optimiser and reward statistics."""

    disc: Any
    disc_opt: Any
    reward_stats: RunningStats

    LEGACY_EXTRA: ClassVar[tuple[str, ...]] = ("disc", "disc_opt", "reward_stats")


def discriminator_reward(config, env) -> on_policy.RewardModel:
    """The discriminator as the on-policy program's reward: each rollout is rewarded by the
    current discriminator, which then takes ``algo.disc_steps`` steps against expert pairs."""
    a = config.algo
    disc_init, disc_apply = make_discriminator(config.network, env_spec(env))
    example = example_obs(env)
    per_update = a.num_envs * a.num_steps

    def init(key, h):
        d = disc_init(key, example, jnp.int32(0))
        return {"disc": d, "disc_opt": optax.adam(h["disc_lr"]).init(d), "reward_stats": RunningStats.create()}

    def relabel(runner: GailRunner, traj, expert, key):
        disc_tx = optax.adam(runner.hyper["disc_lr"])
        pairs = flat({"obs": traj["obs"], "action": traj["action"]})
        raw = reward(runner.disc, disc_apply, pairs["obs"], pairs["action"]).reshape(traj["reward"].shape)
        reward_stats = runner.reward_stats.update(raw)
        d, d_opt = runner.disc, runner.disc_opt
        for k in jax.random.split(key, a.disc_steps):
            d, d_opt, d_info = update_discriminator(d, d_opt, disc_tx, disc_apply, bc.sample(expert, k, per_update),
                                                    pairs, a.microbatch_size)
        fields = {"disc": d, "disc_opt": d_opt, "reward_stats": reward_stats}
        return reward_stats.normalise(raw), fields, {**d_info, "gail_reward": jnp.mean(raw)}

    return on_policy.RewardModel(GailRunner, init, relabel)


def make_train(config, env, expert, pretrain=None):
    """The GAIL ``Trainer``: ``algo.policy``'s rule (PPO or A2C) on the discriminator's reward."""
    rule = {"ppo": ppo.RULE, "a2c": a2c.RULE}[config.algo.policy]
    return on_policy.make_train(config, env, expert, rule, pretrain, discriminator_reward(config, env))
