"""Behaviour cloning: maximise the masked log-likelihood of expert actions."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax

from train.distributions import MaskedCategorical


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


def train(params, logits_fn, expert: dict, key: jax.Array, *, steps: int, batch_size: int, lr: float):
    """``steps`` Adam steps on random expert minibatches, in one ``lax.scan``; returns params and metrics."""
    tx = optax.adam(lr)

    def step(carry, k):
        params, opt_state = carry
        grads, info = jax.grad(loss, has_aux=True)(params, logits_fn, sample(expert, k, batch_size))
        updates, opt_state = tx.update(grads, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), info

    (params, _), info = jax.lax.scan(step, (params, tx.init(params)), jax.random.split(key, steps))
    return params, info
