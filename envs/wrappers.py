"""Wrappers: same-step auto-reset that draws a new task, episode statistics, batched stepping
and random legal actions for benchmarks and env checks."""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from envs.env import Env, TimeStep


def _select(flag, when_true, when_false):
    return jax.tree.map(lambda a, b: jnp.where(flag, a, b), when_true, when_false)


class AutoReset(struct.PyTreeNode):
    """On the step that ends an episode, return the terminal reward/flags with the first
    observation of a new episode whose task is drawn afresh from the env's source (with the
    state's key, so every env of a batch draws its own). ``extras["final_observation"]`` is the
    observation the episode ended in (for bootstrapping at truncation; free when unused under jit)."""

    env: Env

    def reset(self, key: jax.Array):
        state, ts = self.env.reset(key)
        return state, ts.replace(extras={**ts.extras, "final_observation": ts.observation})

    def observe(self, state):
        return self.env.observe(state)

    def step(self, state, action: jax.Array):
        nxt, reward, terminated, truncated, extras = self.env.transition(state, action)
        done = terminated | truncated
        chosen = _select(done, self.env.init_state(nxt.key), nxt)
        obs = self.env.observe(chosen)
        chosen = chosen.replace(stuck=~jnp.any(obs.action_mask))
        extras = {**extras, "final_observation": self.env.observe(nxt)}
        discount = jnp.where(terminated, 0.0, 1.0).astype(jnp.float32)
        return chosen, TimeStep(obs, reward, discount, terminated, truncated, extras)


@struct.dataclass
class StatsState:
    """An inner env state with the running return and length of its episode."""

    inner: Any
    episode_return: jax.Array
    episode_length: jax.Array


class EpisodeStats(struct.PyTreeNode):
    """Adds ``extras["episode"] = {"done", "return", "length", "solved"}``: the finished
    episode's figures where ``done``, zeros elsewhere. Wrap it around ``AutoReset``."""

    env: Any

    def reset(self, key: jax.Array):
        state, ts = self.env.reset(key)
        no = jnp.bool_(False)
        episode = {"done": no, "return": jnp.float32(0.0), "length": jnp.int32(0), "solved": no}
        return StatsState(state, jnp.float32(0.0), jnp.int32(0)), ts.replace(extras={**ts.extras, "episode": episode})

    def step(self, state: StatsState, action: jax.Array):
        inner, ts = self.env.step(state.inner, action)
        ret = state.episode_return + ts.reward
        length = state.episode_length + 1
        done = ts.last()
        episode = {
            "done": done,
            "return": jnp.where(done, ret, 0.0),
            "length": jnp.where(done, length, 0).astype(jnp.int32),
            "solved": done & ts.extras["solved"],
        }
        new = StatsState(inner, jnp.where(done, 0.0, ret).astype(jnp.float32), jnp.where(done, 0, length).astype(jnp.int32))
        return new, ts.replace(extras={**ts.extras, "episode": episode})


def batch_reset(env, key: jax.Array, batch_size: int):
    """Reset ``batch_size`` envs with independent keys."""
    return jax.vmap(env.reset)(jax.random.split(key, batch_size))


def step_many(env, states, actions: jax.Array):
    """Step a batch of envs (leading axis) at once."""
    return jax.vmap(env.step)(states, actions)


_EXACT = jax.lax.Precision.HIGHEST


def _sums(x: jax.Array, products: bool) -> jax.Array:
    """Sums over the last axis: a float32 product with ones, or an integer reduction."""
    if products:
        return jnp.dot(x.astype(jnp.float32), jnp.ones(x.shape[-1], jnp.float32), precision=_EXACT)
    return jnp.sum(x, axis=-1, dtype=jnp.int32)


def _prefix_sums(x: jax.Array, products: bool) -> jax.Array:
    """Inclusive prefix sums of a short vector: a product with an upper-triangular matrix of
    ones, or a triangular masked integer sum (no scan either way)."""
    if products:
        return jnp.dot(x.astype(jnp.float32), jnp.triu(jnp.ones((x.shape[0],) * 2, jnp.float32)), precision=_EXACT)
    idx = jnp.arange(x.shape[0])
    return jnp.sum(jnp.where(idx[:, None] >= idx[None, :], x[None, :], 0), axis=1, dtype=jnp.int32)


def pick_legal(u: jax.Array, mask: jax.Array, *, products: bool | None = None) -> jax.Array:
    """The legal action of rank ``floor(u * count)`` in a flat mask, for ``u`` in [0, 1):
    uniform over legal actions when ``u`` is uniform. Index 0 if none is legal.

    Two levels (rows of the smallest divisor of A from sqrt(A) up), so no prefix sum runs over
    the whole mask. ``products`` (default: on the CPU) does the counting as float32 matrix
    products at full precision, exact below 2**24 and much faster than XLA's CPU integer
    reductions; elsewhere integer reductions fuse and read the mask as bytes."""
    if products is None:
        products = jax.default_backend() == "cpu"
    size = mask.shape[-1]
    width = next(w for w in range(math.isqrt(size - 1) + 1, size + 1) if size % w == 0) if size > 1 else 1
    rows = size // width
    grid = mask.reshape(rows, width)
    per_row = _sums(grid, products).astype(jnp.int32)
    ends = _prefix_sums(per_row, products).astype(jnp.int32)
    count = ends[-1]
    rank = jnp.minimum((u * count).astype(jnp.int32), jnp.maximum(count - 1, 0))
    row = jnp.minimum(jnp.sum(ends <= rank), rows - 1)
    within = rank - (ends[row] - per_row[row])
    line = _prefix_sums(grid[row], products).astype(jnp.int32)
    column = jnp.minimum(jnp.sum(line <= within), width - 1)
    return jnp.where(count > 0, row * width + column, 0).astype(jnp.int32)


def random_legal_action(key: jax.Array, mask: jax.Array) -> jax.Array:
    """A uniformly random legal action of a flat mask (index 0 if none is legal)."""
    return pick_legal(jax.random.uniform(key), mask)


def random_rollout(env: Env, key: jax.Array, batch_size: int, n_steps: int):
    """Run ``batch_size`` auto-reset envs for ``n_steps`` random legal actions each (the mask
    is computed every step). Returns the final states and per-step counts of illegal actions
    and finished episodes, each (n_steps,). Jit it with static sizes."""
    auto = AutoReset(env)
    key, first = jax.random.split(key)
    states, ts = batch_reset(auto, first, batch_size)

    def body(carry, step_key):
        states, mask = carry
        actions = jax.vmap(pick_legal)(jax.random.uniform(step_key, (batch_size,)), mask)
        states, ts = step_many(auto, states, actions)
        counts = (jnp.sum(ts.extras["illegal"]), jnp.sum(ts.last()))
        return (states, ts.observation.action_mask), counts

    (states, _), (illegal, finished) = jax.lax.scan(
        body, (states, ts.observation.action_mask), jax.random.split(key, n_steps)
    )
    return states, illegal, finished
