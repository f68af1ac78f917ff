"""Generalised advantage estimation over a rollout (A2C's n-step returns are the case ``lam = 1``)."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def returns_and_advantages(rewards, values, next_values, terminated, episode_end, gamma: float, lam: float,
                           unroll: int = 1):
    """GAE over a (T, ...) rollout: ``(value targets, advantages)``; ``lam = 1`` gives the n-step
    returns of A3C.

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
