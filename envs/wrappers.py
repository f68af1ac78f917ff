"""Wrappers: same-step auto-reset that draws a new task, episode statistics, batched stepping
and random legal actions for benchmarks and env checks."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct
from jax import lax

from envs.env import Env, TimeStep, select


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
        chosen = select(done, self.env.init_state(nxt.key), nxt)
        obs = self.env.observe(chosen)
        chosen = self.env.observed(chosen, obs)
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


def _u32(x):
    return jnp.asarray(x, jnp.uint32)


def pack_bits(mask: jax.Array) -> jax.Array:
    """A flat bool mask (A,) as ceil(A / 32) uint32 words; bit b of word w is ``mask[32 w + b]``."""
    size = mask.shape[-1]
    rows = jnp.pad(mask, (0, -size % 32)).reshape(-1, 32)
    return jnp.sum(jnp.where(rows, _u32(1) << jnp.arange(32, dtype=jnp.uint32), _u32(0)), axis=1, dtype=jnp.uint32)


def _inclusive_sums(x: jax.Array) -> jax.Array:
    """Inclusive prefix sums of a short vector by log2(len) shifted adds (elementwise only)."""
    shift = 1
    while shift < x.shape[0]:
        x = x + jnp.concatenate([jnp.zeros(shift, x.dtype), x[:-shift]])
        shift *= 2
    return x


def _nth_set_bit(word: jax.Array, n: jax.Array) -> jax.Array:
    """Position of the set bit of rank ``n`` (0-based, from bit 0) of a uint32 word with more
    than ``n`` set bits: a binary search on the population counts of its low halves."""
    position = jnp.int32(0)
    for width in (16, 8, 4, 2, 1):
        low = lax.population_count(word & _u32((1 << width) - 1)).astype(jnp.int32)
        up = n >= low
        n = jnp.where(up, n - low, n)
        word = jnp.where(up, word >> width, word)
        position = position + jnp.where(up, width, 0)
    return position


def _rank(u: jax.Array, count: jax.Array) -> jax.Array:
    """``floor(u * count)`` in [0, count) for a float ``u`` in [0, 1), or exactly
    ``floor(bits * count / 2**32)`` for uint32 random ``bits`` (16-bit halves, no overflow for
    count <= 2**16)."""
    if jnp.issubdtype(u.dtype, jnp.unsignedinteger):
        bits, n = u.astype(jnp.uint32), count.astype(jnp.uint32)
        high = (bits >> 16) * n + (((bits & 0xFFFF) * n) >> 16)
        return (high >> 16).astype(jnp.int32)
    return jnp.minimum((u * count).astype(jnp.int32), jnp.maximum(count - 1, 0))


def pick_legal(u: jax.Array, mask: jax.Array) -> jax.Array:
    """The legal action of rank ``floor(u * count)`` in a flat mask (A,): uniform over the legal
    actions when ``u`` is uniform. ``u`` is a float in [0, 1), or uint32 random bits for an
    exact rank ``floor(bits * count / 2**32)``. Index 0 if none is legal.

    Integer operations only and no gather, the same program on every backend: the mask packed
    into 32-bit words, population counts, prefix sums by shifted adds over the words, the word
    holding the rank chosen by comparisons, then the bit within it by binary search."""
    if mask.shape[-1] > 2**16:
        raise ValueError(f"pick_legal: at most 2**16 actions, got {mask.shape[-1]}")
    words = pack_bits(mask)
    counts = lax.population_count(words).astype(jnp.int32)
    ends = _inclusive_sums(counts)
    count = ends[-1]
    rank = _rank(jnp.asarray(u), count)
    index = jnp.minimum(jnp.sum(ends <= rank, dtype=jnp.int32), words.shape[0] - 1)
    hit = jnp.arange(words.shape[0]) == index
    word = jnp.sum(jnp.where(hit, words, _u32(0)), dtype=jnp.uint32)
    before = jnp.sum(jnp.where(hit, ends - counts, 0), dtype=jnp.int32)
    return jnp.where(count > 0, index * 32 + _nth_set_bit(word, rank - before), 0).astype(jnp.int32)


def argmax_legal(key: jax.Array, mask: jax.Array) -> jax.Array:
    """A uniformly random legal action of a flat mask by the arg-max of independent 31-bit random
    keys over the legal actions (the integer form of Gumbel-max; ties, at most about
    A / 2**32 likely, go to the lowest index). Index 0 if none is legal. One elementwise pass
    and one reduction, but A random words per draw: the alternative to ``pick_legal``."""
    keys = (jax.random.bits(key, mask.shape, jnp.uint32) >> 1).astype(jnp.int32)
    return jnp.argmax(jnp.where(mask, keys, -1)).astype(jnp.int32)


def random_legal_action(key: jax.Array, mask: jax.Array) -> jax.Array:
    """A uniformly random legal action of a flat mask (index 0 if none is legal)."""
    return pick_legal(jax.random.bits(key, (), jnp.uint32), mask)


#: The action draws of ``random_rollout``: ``pick_legal`` on 32 random bits, or ``argmax_legal``.
DRAWS = ("rank", "argmax")


def draw_actions(key: jax.Array, masks: jax.Array, draw: str = "rank") -> jax.Array:
    """One uniformly random legal action per row of ``masks`` (B, A), by ``draw`` (``DRAWS``)."""
    if draw == "rank":
        return jax.vmap(pick_legal)(jax.random.bits(key, masks.shape[:1], jnp.uint32), masks)
    if draw == "argmax":
        return jax.vmap(argmax_legal)(jax.random.split(key, masks.shape[0]), masks)
    raise ValueError(f"draw: expected one of {DRAWS}, got {draw!r}")


def draw_checks(env, states, masks: jax.Array, actions: jax.Array, illegal: jax.Array) -> dict:
    """Counts over a batch that are zero when the draw, the carried mask and the env agree:
    ``drawn_not_in_mask`` (the action is false in the mask the draw read, though some action is
    legal), ``mask_not_fresh`` (that mask differs from one computed afresh from ``states``),
    ``env_illegal_in_mask`` (the env judged a masked-legal action illegal); and
    ``no_legal_action`` (states without a legal action, whose draw is illegal by necessity)."""
    drawn = jnp.any(masks & (jnp.arange(masks.shape[-1]) == actions[:, None]), axis=-1)  # no gather
    has_legal = jnp.any(masks, axis=-1)
    fresh = jax.vmap(lambda s: env.observe(s).action_mask)(states)
    return {
        "drawn_not_in_mask": jnp.sum(has_legal & ~drawn, dtype=jnp.int32),
        "mask_not_fresh": jnp.sum(jnp.any(masks != fresh, axis=-1), dtype=jnp.int32),
        "env_illegal_in_mask": jnp.sum(illegal & drawn, dtype=jnp.int32),
        "no_legal_action": jnp.sum(~has_legal, dtype=jnp.int32),
    }


def random_rollout(env: Env, key: jax.Array, batch_size: int, n_steps: int, *, draw: str = "rank",
                   check_draws: bool = False):
    """Run ``batch_size`` auto-reset envs for ``n_steps`` random legal actions each (the mask
    is computed every step; ``draw`` picks the draw, see ``DRAWS``). Returns the final states and
    per-step counts of illegal actions and finished episodes, each (n_steps,); with
    ``check_draws`` also the per-step ``draw_checks`` counts (dict of (n_steps,) int32). Jit it
    with static sizes and options."""
    auto = AutoReset(env)
    key, first = jax.random.split(key)
    states, ts = batch_reset(auto, first, batch_size)

    def body(carry, step_key):
        states, mask = carry
        actions = draw_actions(step_key, mask, draw)
        nxt, ts = step_many(auto, states, actions)
        counts = {"illegal": jnp.sum(ts.extras["illegal"]), "finished": jnp.sum(ts.last())}
        if check_draws:
            counts["checks"] = draw_checks(auto, states, mask, actions, ts.extras["illegal"])
        return (nxt, ts.observation.action_mask), counts

    (states, _), counts = jax.lax.scan(body, (states, ts.observation.action_mask), jax.random.split(key, n_steps))
    if check_draws:
        return states, counts["illegal"], counts["finished"], counts["checks"]
    return states, counts["illegal"], counts["finished"]
