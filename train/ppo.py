"""PPO with the clipped surrogate, GAE, and minibatch epochs in ``lax.scan``."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax

from train.a2c import policy_terms


def loss(params, apply_fn, batch, *, clip_eps: float, ent_coef: float, vf_coef: float):
    """Clipped PPO loss; the mask stored with each transition is applied again here."""
    logits, value = apply_fn(params, batch["obs"])
    logp, entropy = policy_terms(logits, batch["obs"].action_mask, batch["action"])
    adv = batch["advantage"]
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    ratio = jnp.exp(logp - batch["logp"])
    policy_loss = -jnp.mean(jnp.minimum(ratio * adv, jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps) * adv))
    v_clipped = batch["value"] + jnp.clip(value - batch["value"], -clip_eps, clip_eps)
    value_loss = 0.5 * jnp.mean(jnp.maximum((value - batch["target"]) ** 2, (v_clipped - batch["target"]) ** 2))
    ent = jnp.mean(entropy)
    total = policy_loss + vf_coef * value_loss - ent_coef * ent
    approx_kl = jnp.mean(batch["logp"] - logp)
    return total, {"policy_loss": policy_loss, "value_loss": value_loss, "entropy": ent, "approx_kl": approx_kl}


def update(params, opt_state, optimizer, apply_fn, batch, key, *, epochs: int, minibatches: int,
           clip_eps: float, ent_coef: float, vf_coef: float):
    """``epochs`` passes over the flat batch in ``minibatches`` shuffled minibatches."""
    size = batch["action"].shape[0]

    def minibatch_step(carry, mb):
        params, opt_state = carry
        grads, info = jax.grad(loss, has_aux=True)(
            params, apply_fn, mb, clip_eps=clip_eps, ent_coef=ent_coef, vf_coef=vf_coef
        )
        updates, opt_state = optimizer.update(grads, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), info

    def epoch(carry, k):
        perm = jax.random.permutation(k, size)
        shuffled = jax.tree.map(lambda x: x[perm].reshape((minibatches, -1) + x.shape[1:]), batch)
        return jax.lax.scan(minibatch_step, carry, shuffled)

    (params, opt_state), info = jax.lax.scan(epoch, (params, opt_state), jax.random.split(key, epochs))
    return params, opt_state, jax.tree.map(jnp.mean, info)
