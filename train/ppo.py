"""PPO with the clipped surrogate, GAE, and minibatch epochs in ``lax.scan``; ``make_train`` is the
program (``train.on_policy`` with ``RULE``)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax

from train import on_policy
from train.a2c import policy_terms
from train.grads import mean_grad


def normalised(adv):
    return (adv - adv.mean()) / (adv.std() + 1e-8)


def loss(params, apply_fn, batch, *, clip_eps: float, ent_coef: float, vf_coef: float, normalise: bool = True):
    """Clipped PPO loss; the mask stored with each transition is applied again here. The advantages
    are normalised over ``batch`` unless ``normalise`` is False (already normalised by the caller)."""
    logits, value = apply_fn(params, batch["obs"])
    logp, entropy = policy_terms(logits, batch["obs"].action_mask, batch["action"])
    adv = normalised(batch["advantage"]) if normalise else batch["advantage"]
    ratio = jnp.exp(logp - batch["logp"])
    policy_loss = -jnp.mean(jnp.minimum(ratio * adv, jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps) * adv))
    v_clipped = batch["value"] + jnp.clip(value - batch["value"], -clip_eps, clip_eps)
    value_loss = 0.5 * jnp.mean(jnp.maximum((value - batch["target"]) ** 2, (v_clipped - batch["target"]) ** 2))
    ent = jnp.mean(entropy)
    total = policy_loss + vf_coef * value_loss - ent_coef * ent
    approx_kl = jnp.mean(batch["logp"] - logp)
    return total, {"policy_loss": policy_loss, "value_loss": value_loss, "entropy": ent, "approx_kl": approx_kl}


def update(params, opt_state, optimizer, apply_fn, batch, key, *, epochs: int, minibatches: int,
           clip_eps: float, ent_coef: float, vf_coef: float, microbatch_size: int = 0):
    """``epochs`` passes over the flat batch in ``minibatches`` shuffled minibatches; each
    minibatch's gradient is accumulated over microbatches of ``microbatch_size`` (0: none), with
    the advantages normalised over the whole minibatch."""
    size = batch["action"].shape[0]

    def minibatch_step(carry, mb):
        params, opt_state = carry
        mb = {**mb, "advantage": normalised(mb["advantage"])}
        grads, info = mean_grad(
            lambda p, b: loss(p, apply_fn, b, clip_eps=clip_eps, ent_coef=ent_coef, vf_coef=vf_coef, normalise=False),
            params, mb, microbatch_size,
        )
        updates, opt_state = optimizer.update(grads, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), info

    def epoch(carry, k):
        perm = jax.random.permutation(k, size)
        shuffled = jax.tree.map(lambda x: x[perm].reshape((minibatches, -1) + x.shape[1:]), batch)
        return jax.lax.scan(minibatch_step, carry, shuffled)

    (params, opt_state), info = jax.lax.scan(epoch, (params, opt_state), jax.random.split(key, epochs))
    return params, opt_state, jax.tree.map(jnp.mean, info)


def _rule_update(a, h, params, opt_state, tx, apply_fn, batch, key):
    return update(params, opt_state, tx, apply_fn, batch, key, epochs=a.update_epochs, minibatches=a.num_minibatches,
                  clip_eps=h["clip_eps"], ent_coef=h["ent_coef"], vf_coef=h["vf_coef"], microbatch_size=a.microbatch_size)


#: PPO's on-policy rule: GAE with the lane's lambda, then clipped minibatch epochs.
RULE = on_policy.Rule(lam=lambda h: h["gae_lambda"], update=_rule_update)


def make_train(config, env, expert, pretrain=None):
    """The PPO ``Trainer`` (``train.on_policy``); ``pretrain`` as ``train.imitation.pretrainer``."""
    return on_policy.make_train(config, env, expert, RULE, pretrain)
