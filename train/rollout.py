"""Rollouts of a batch of environments under ``lax.scan`` (``envs.AutoReset``) and running episode sums.

Each step records the observation (its action mask included, so losses re-apply the mask), the
action, its log-probability, the critic's value, the reward, ``terminated`` and ``truncated``,
and the critic's value at the true next observation (before any reset): a truncated episode
bootstraps from it, a terminated one does not.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
from flax import struct

from envs.wrappers import AutoReset
from train.distributions import MaskedCategorical


@struct.dataclass
class RunningEpisodes:
    """Running return and length of each env's current episode, and sums over finished ones."""

    ret: jax.Array  # (B,)
    length: jax.Array  # (B,)
    episodes: jax.Array  # () finished episodes
    return_sum: jax.Array
    success_sum: jax.Array
    length_sum: jax.Array

    @classmethod
    def create(cls, num_envs: int) -> RunningEpisodes:
        z = jnp.zeros(())
        return cls(jnp.zeros(num_envs), jnp.zeros(num_envs), z, z, z, z)

    def record(self, reward, done, solved) -> RunningEpisodes:
        ret, length = self.ret + reward, self.length + 1
        d = done.astype(jnp.float32)
        return RunningEpisodes(
            ret * (1 - d), length * (1 - d), self.episodes + d.sum(), self.return_sum + (ret * d).sum(),
            self.success_sum + (solved * d).sum(), self.length_sum + (length * d).sum(),
        )

    def cleared(self) -> RunningEpisodes:
        """Keep the running episodes, forget the finished sums (start of a chunk)."""
        z = jnp.zeros(())
        return RunningEpisodes(self.ret, self.length, z, z, z, z)

    def summary(self) -> dict[str, jax.Array]:
        n = jnp.maximum(self.episodes, 1.0)
        nan = jnp.float32(jnp.nan)
        some = self.episodes > 0
        return {
            "episodes": self.episodes,
            "mean_return": jnp.where(some, self.return_sum / n, nan),
            "success_rate": jnp.where(some, self.success_sum / n, nan),
            "mean_length": jnp.where(some, self.length_sum / n, nan),
        }


def reset_batch(env, key: jax.Array, num_envs: int):
    """``num_envs`` fresh episodes: (env states, observations)."""
    state, ts = jax.vmap(env.reset)(jax.random.split(key, num_envs))
    return state, ts.observation


def collect(env, policy: Callable, value_fn: Callable | None, params, state, obs, stats: RunningEpisodes,
            key: jax.Array, num_steps: int, *, greedy: bool = False, with_next_obs: bool = False, unroll: int = 1):
    """``num_steps`` steps of all envs. ``policy(params, obs) -> (logits, value)``; ``value_fn(params,
    obs) -> value`` evaluates the pre-reset next observation (None: no critic, zeros).

    Returns ``(state, obs, stats, key), traj`` with traj fields of shape (T, B, ...); ``next_obs``
    (the pre-reset next observation) only ``with_next_obs`` (replay buffers need it). ``unroll``
    steps share one iteration of the compiled loop (same results, fewer loop trips).
    """

    def one(carry, _):
        state, obs, stats, key = carry
        key, k_act = jax.random.split(key)
        logits, value = policy(params, obs)
        dist = MaskedCategorical.create(logits, obs.action_mask)
        action = dist.mode() if greedy else dist.sample(k_act)
        state, ts = jax.vmap(AutoReset(env).step)(state, action)
        final_obs = ts.extras["final_observation"]
        next_value = jnp.zeros_like(ts.reward) if value_fn is None else value_fn(params, final_obs)
        stats = stats.record(ts.reward, ts.last(), ts.extras["solved"].astype(jnp.float32))
        traj = {
            "obs": obs, "action": action, "logp": dist.log_prob(action), "value": value, "reward": ts.reward,
            "next_value": next_value, "terminated": ts.terminated,
            "truncated": ts.truncated, "solved": ts.extras["solved"],
        }
        if with_next_obs:
            traj["next_obs"] = final_obs
        return (state, ts.observation, stats, key), traj

    return jax.lax.scan(one, (state, obs, stats, key), None, length=num_steps, unroll=unroll)
