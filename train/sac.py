"""Discrete SAC for masked action arrays, with a uniform replay buffer in device memory
(``train.replay``); ``make_train`` is the program.

Twin critics output Q(s, .) over the whole flat action array; the policy is a masked softmax.
Expectations over actions use the masked probabilities, so illegal actions carry no weight. The
temperature follows a target entropy of ``scale * log(number of legal actions)`` per state, so a
state with one legal action asks for zero entropy and one with hundreds asks for more.
"""

from __future__ import annotations

from typing import ClassVar

import jax
import jax.numpy as jnp
import optax
from flax import struct

from train import hyper, replay
from train.distributions import MaskedCategorical, legal_count
from train.networks import env_spec, make_actor_critic, make_q_network
from train.rollout import RunningEpisodes, collect, reset_batch
from train.runner import Runner
from train.trainer import Trainer, chunk_layout, chunked, example_obs, flat, no_pretraining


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


@struct.dataclass
class SacRunner(Runner):
    """A SAC lane: ``params`` is the ``SACState`` (networks and their optimisers), ``opt_state``
    is empty, and the replay buffer rides along."""

    buffer: replay.Buffer

    LEGACY_EXTRA: ClassVar[tuple[str, ...]] = ("buffer",)


def make_train(config, env, expert, pretrain=None) -> Trainer:
    """The SAC ``Trainer``: each update collects a rollout into the buffer, then (once it holds
    ``learning_starts`` transitions) takes ``updates_per_rollout`` gradient steps; ``pretrain``
    (``train.imitation``) initialises the actor."""
    a = config.algo
    spec = env_spec(env)
    ac = make_actor_critic(config.network, spec)  # the actor (and an imitation critic, unused)
    q_init, q_apply = make_q_network(config.network, spec)
    pretrain = pretrain or no_pretraining
    updates_per_chunk, per_update = chunk_layout(config)
    example = example_obs(env)

    def optimizers(h):
        """(policy, twin critics, temperature) optimisers of a lane."""
        clip = optax.clip_by_global_norm(h["max_grad_norm"])
        return (optax.chain(clip, optax.adam(h["lr_actor"])), optax.chain(clip, optax.adam(h["lr_critic"])),
                optax.adam(h["lr_actor"]))

    def pi_apply(pi, obs):
        return ac.logits({"actor": pi}, obs)

    def policy(pi, obs):
        logits = pi_apply(pi, obs)
        return logits, jnp.zeros(logits.shape[:-1])

    def init(key, env, expert, h=None):
        h = hyper.constants(config) if h is None else h
        k_net, k_q1, k_q2, k_il, k_env, key = jax.random.split(key, 6)
        params = pretrain(env, expert, ac, ac.init(k_net, example), k_il, h)
        state = init_state(params["actor"], (q_init(k_q1, example), q_init(k_q2, example)), h["init_alpha"],
                           *optimizers(h))
        env_state, obs = reset_batch(env, k_env, a.num_envs)
        zero = {"obs": example, "action": jnp.int32(0), "reward": jnp.float32(0), "next_obs": example,
                "terminated": jnp.float32(0)}
        return SacRunner(state, (), env_state, obs, RunningEpisodes.create(a.num_envs), key, jnp.int32(0), h,
                         replay.init(zero, a.buffer_size))

    def sgd(s, key, buffer, h):
        batch = replay.sample(buffer, key, a.batch_size)
        return update(s, batch, pi_apply, q_apply, *optimizers(h), gamma=h["gamma"], tau=h["tau"],
                      target_entropy_scale=h["target_entropy_scale"])

    def iteration(runner: SacRunner, env, expert):
        key, k_roll, k_upd = jax.random.split(runner.key, 3)
        s = runner.params
        (env_state, obs, stats, _), traj = collect(
            env, policy, None, s.pi, runner.env_state, runner.obs, runner.stats, k_roll, a.num_steps,
            with_next_obs=True, unroll=config.train.unroll,
        )
        buffer = replay.add(runner.buffer, flat({
            "obs": traj["obs"], "action": traj["action"], "reward": traj["reward"], "next_obs": traj["next_obs"],
            "terminated": traj["terminated"].astype(jnp.float32),
        }))

        def learn(s):
            s, info = jax.lax.scan(lambda s, k: sgd(s, k, buffer, runner.hyper), s,
                                   jax.random.split(k_upd, a.updates_per_rollout))
            return s, jax.tree.map(jnp.mean, info)

        info_shape = jax.eval_shape(learn, s)[1]
        s, info = jax.lax.cond(
            buffer.size >= a.learning_starts, learn,
            lambda s: (s, jax.tree.map(lambda x: jnp.full(x.shape, jnp.nan, x.dtype), info_shape)), s,
        )
        return runner.replace(params=s, env_state=env_state, obs=obs, stats=stats, key=key, updates=runner.updates + 1,
                              buffer=buffer), info

    return Trainer(
        config, env, expert, init, chunked(iteration, updates_per_chunk, config.env.bank_size),
        lambda r: {"actor": r.params.pi}, ac.logits, updates_per_chunk, per_update,
    )
