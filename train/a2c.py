"""A2C: the synchronous, vectorised form of A3C (the paper's RL algorithm).

A3C runs 32 asynchronous workers that push gradients to shared parameters; here the 32 workers
are ``num_envs`` environments stepped in lock-step under ``vmap`` and their n-step gradients are
averaged into one synchronous update. Same estimator (n-step returns bootstrapped from the
critic, entropy bonus), no asynchrony, no stale gradients; deterministic given the seed.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax

from train.distributions import MaskedCategorical
from train.grads import mean_grad


def returns_and_advantages(rewards, values, next_values, terminated, episode_end, gamma: float, lam: float,
                           unroll: int = 1):
    """GAE over a (T, ...) rollout; ``lam = 1`` gives the n-step returns of A3C.

    ``next_values[t]`` is the critic at the observation after step ``t`` before any auto-reset, so
    a truncated episode bootstraps from its last state and a terminated one does not.
    ``episode_end`` (terminated or truncated) stops the advantage from leaking across episodes.
    """

    def backward(carry, x):
        r, v, nv, term, end = x
        delta = r + gamma * (1.0 - term) * nv - v
        adv = delta + gamma * lam * (1.0 - end) * carry
        return adv, adv

    _, adv = jax.lax.scan(
        backward,
        jnp.zeros_like(values[0]),
        (rewards, values, next_values, terminated.astype(values.dtype), episode_end.astype(values.dtype)),
        reverse=True,
        unroll=unroll,
    )
    return adv + values, adv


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
