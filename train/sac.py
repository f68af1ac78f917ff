"""Discrete SAC for masked action arrays, with a uniform replay buffer in device memory.

Twin critics output Q(s, .) over the whole flat action array; the policy is a masked softmax.
Expectations over actions use the masked probabilities, so illegal actions carry no weight. The
temperature follows a target entropy of ``scale * log(number of legal actions)`` per state, so a
state with one legal action asks for zero entropy and one with hundreds asks for more.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax
from flax import struct

from train.distributions import MaskedCategorical, legal_count


@struct.dataclass
class Buffer:
    """Circular buffer of transitions (a pytree with a leading ``capacity`` axis)."""

    data: dict
    ptr: jax.Array
    size: jax.Array

    @property
    def capacity(self) -> int:
        return jax.tree.leaves(self.data)[0].shape[0]


def buffer_init(example: dict, capacity: int) -> Buffer:
    """An empty buffer shaped like one ``example`` transition."""
    data = jax.tree.map(lambda x: jnp.zeros((capacity,) + jnp.shape(x), jnp.asarray(x).dtype), example)
    return Buffer(data, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32))


def buffer_add(buffer: Buffer, batch: dict) -> Buffer:
    """Append a flat batch of transitions, overwriting the oldest when full."""
    n = jax.tree.leaves(batch)[0].shape[0]
    idx = (buffer.ptr + jnp.arange(n)) % buffer.capacity
    data = jax.tree.map(lambda d, x: d.at[idx].set(x), buffer.data, batch)
    return Buffer(data, (buffer.ptr + n) % buffer.capacity, jnp.minimum(buffer.size + n, buffer.capacity))


def buffer_sample(buffer: Buffer, key: jax.Array, batch_size: int) -> dict:
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buffer.size, 1))
    return jax.tree.map(lambda d: d[idx], buffer.data)


def _policy(pi_apply, params, obs):
    dist = MaskedCategorical.create(pi_apply(params, obs), obs.action_mask)
    return dist.probs(), dist.log_probs(), dist.entropy()


def _expect(p, x):
    """sum_a p(a) x(a), with illegal actions (p == 0) contributing nothing even if x is huge."""
    return jnp.sum(jnp.where(p == 0, 0.0, p * x), axis=-1)


def critic_loss(q_params, target_q, pi_params, log_alpha, pi_apply, q_apply, batch, gamma: float):
    p_next, logp_next, _ = _policy(pi_apply, pi_params, batch["next_obs"])
    q_next = jnp.minimum(q_apply(target_q[0], batch["next_obs"]), q_apply(target_q[1], batch["next_obs"]))
    v_next = _expect(p_next, q_next - jnp.exp(log_alpha) * logp_next)
    y = jax.lax.stop_gradient(batch["reward"] + gamma * (1.0 - batch["terminated"]) * v_next)
    losses = []
    for q in q_params:
        qa = jnp.take_along_axis(q_apply(q, batch["obs"]), batch["action"][:, None], axis=-1)[:, 0]
        losses.append(0.5 * jnp.mean((qa - y) ** 2))
    return losses[0] + losses[1], {"q_loss": losses[0] + losses[1], "q_target": jnp.mean(y)}


def actor_loss(pi_params, q_params, log_alpha, pi_apply, q_apply, batch):
    p, logp, entropy = _policy(pi_apply, pi_params, batch["obs"])
    q = jax.lax.stop_gradient(jnp.minimum(q_apply(q_params[0], batch["obs"]), q_apply(q_params[1], batch["obs"])))
    loss = jnp.mean(_expect(p, jnp.exp(log_alpha) * logp - q))
    return loss, entropy


def alpha_loss(log_alpha, entropy, mask, scale: float):
    target = scale * jnp.log(legal_count(mask).astype(entropy.dtype))
    return jnp.mean(jnp.exp(log_alpha) * jax.lax.stop_gradient(entropy - target))


@struct.dataclass
class SACState:
    pi: dict
    q: tuple
    target_q: tuple
    log_alpha: jax.Array
    pi_opt: optax.OptState
    q_opt: optax.OptState
    alpha_opt: optax.OptState


def init_state(pi_params, q_params, init_alpha: float, pi_tx, q_tx, alpha_tx) -> SACState:
    log_alpha = jnp.log(jnp.asarray(init_alpha, jnp.float32))
    return SACState(pi_params, q_params, q_params, log_alpha, pi_tx.init(pi_params), q_tx.init(q_params),
                    alpha_tx.init(log_alpha))


def update(s: SACState, batch: dict, pi_apply, q_apply, pi_tx, q_tx, alpha_tx, *, gamma: float, tau: float,
           target_entropy_scale: float):
    """One gradient step of the critics, the actor and the temperature, then a soft target update."""
    (_, q_info), q_grads = jax.value_and_grad(critic_loss, has_aux=True)(
        s.q, s.target_q, s.pi, s.log_alpha, pi_apply, q_apply, batch, gamma
    )
    q_updates, q_opt = q_tx.update(q_grads, s.q_opt, s.q)
    q = optax.apply_updates(s.q, q_updates)
    (pi_loss, entropy), pi_grads = jax.value_and_grad(actor_loss, has_aux=True)(
        s.pi, q, s.log_alpha, pi_apply, q_apply, batch
    )
    pi_updates, pi_opt = pi_tx.update(pi_grads, s.pi_opt, s.pi)
    pi = optax.apply_updates(s.pi, pi_updates)
    a_loss, a_grad = jax.value_and_grad(alpha_loss)(s.log_alpha, entropy, batch["obs"].action_mask, target_entropy_scale)
    a_updates, alpha_opt = alpha_tx.update(a_grad, s.alpha_opt, s.log_alpha)
    log_alpha = optax.apply_updates(s.log_alpha, a_updates)
    target_q = optax.incremental_update(q, s.target_q, tau)
    info = {**q_info, "policy_loss": pi_loss, "entropy": jnp.mean(entropy), "alpha": jnp.exp(log_alpha),
            "alpha_loss": a_loss}
    return SACState(pi, q, target_q, log_alpha, pi_opt, q_opt, alpha_opt), info
