"""A2C: the synchronous, vectorised form of A3C (the paper's RL algorithm).

A3C runs 32 asynchronous workers that push gradients to shared parameters; here the 32 workers
are ``num_envs`` environments stepped in lock-step under ``vmap`` and their n-step gradients are
averaged into one synchronous update. Same estimator (n-step returns bootstrapped from the
critic, entropy bonus), no asynchrony, no stale gradients; deterministic given the seed.
``make_train`` is the program (``train.on_policy`` with ``RULE``: GAE with lambda 1, one step).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax

from train import on_policy
from train.distributions import MaskedCategorical
from train.grads import mean_grad


def policy_terms(logits, mask, actions):
    """Log-probabilities of ``actions`` and entropies under the masked policy."""
    dist = MaskedCategorical.create(logits, mask)
    return dist.log_prob(actions), dist.entropy()


def loss(params, apply_fn, batch, *, ent_coef: float, vf_coef: float):
    """A2C loss on a flat batch with ``obs``, ``action``, ``advantage``, ``target``."""
    logits, value = apply_fn(params, batch["obs"])
    logp, entropy = policy_terms(logits, batch["obs"].action_mask, batch["action"])
    policy_loss = -jnp.mean(jax.lax.stop_gradient(batch["advantage"]) * logp)
    value_loss = 0.5 * jnp.mean((batch["target"] - value) ** 2)
    ent = jnp.mean(entropy)
    total = policy_loss + vf_coef * value_loss - ent_coef * ent
    return total, {"policy_loss": policy_loss, "value_loss": value_loss, "entropy": ent}


def update(params, opt_state, optimizer, apply_fn, batch, *, ent_coef: float, vf_coef: float,
           microbatch_size: int = 0):
    """One synchronous gradient step on the whole rollout (all workers, all steps), its gradient
    accumulated over microbatches of ``microbatch_size`` (0: one pass)."""
    grads, info = mean_grad(lambda p, b: loss(p, apply_fn, b, ent_coef=ent_coef, vf_coef=vf_coef), params, batch,
                            microbatch_size)
    updates, opt_state = optimizer.update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state, info


def _rule_update(a, h, params, opt_state, tx, apply_fn, batch, key):
    return update(params, opt_state, tx, apply_fn, batch, ent_coef=h["ent_coef"], vf_coef=h["vf_coef"],
                  microbatch_size=a.microbatch_size)


#: A2C's on-policy rule: the n-step returns (GAE with lambda 1) and one step on the whole rollout.
RULE = on_policy.Rule(lam=lambda h: 1.0, update=_rule_update)


def make_train(config, env, expert, pretrain=None):
    """The A2C ``Trainer`` (``train.on_policy``); ``pretrain`` as ``train.imitation.pretrainer``."""
    return on_policy.make_train(config, env, expert, RULE, pretrain)
