"""The compiled-once training program every algorithm's factory returns, and the pieces they share.

A ``Trainer``'s ``init(key, env, expert, hyper)`` makes a lane's ``runner.Runner`` and
``chunk(runner, env, expert)`` advances it by ``updates_per_chunk`` updates in one ``lax.scan``
(PureJaxRL style); ``trainer(key, hyper)`` is the whole budget as one jittable function.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import jax
import jax.numpy as jnp

from envs.env import Env
from envs.generator import WalkGenerator, make_bank
from train import hyper
from train.config import Config


@dataclasses.dataclass(frozen=True)
class Trainer:
    """A compiled-once training program; see the module docstring."""

    config: Config
    env: Env
    expert: dict | None
    init: Callable  # (key, env, expert, hyper=None) -> Runner (hyper None: the config's values)
    chunk: Callable  # (runner, env, expert) -> (runner, metrics)
    policy_params: Callable  # runner -> params of the acting network (for planning, eval)
    logits: Callable  # (policy params, obs batch) -> logits
    updates_per_chunk: int
    steps_per_update: int

    @property
    def steps_per_chunk(self) -> int:
        return self.updates_per_chunk * self.steps_per_update

    @property
    def total_steps(self) -> int:
        return self.steps_per_chunk * self.config.train.chunks

    def __call__(self, key: jax.Array, h: dict | None = None):
        """The whole run for one seed: (final runner, per-chunk metrics); ``h`` the float
        hyper-parameters (default: the config's, ``train.hyper.constants``)."""
        runner = self.init(key, self.env, self.expert, hyper.constants(self.config) if h is None else h)
        return jax.lax.scan(lambda r, _: self.chunk(r, self.env, self.expert), runner, None,
                            length=self.config.train.chunks)


def chunk_layout(config: Config) -> tuple[int, int]:
    """(updates per chunk, env steps per update) of a rollout-based algorithm."""
    per_update = config.algo.num_envs * config.algo.num_steps
    updates = max(1, math.ceil(config.train.total_steps / (per_update * config.train.chunks)))
    return updates, per_update


def train_env(env: Env, key: jax.Array, bank_size: int) -> Env:
    """The env a chunk steps: itself over a suite; a fresh bank of generated walks otherwise."""
    if isinstance(env.source, WalkGenerator):
        return env.over(make_bank(env.source, key, bank_size)[0])
    return env


def chunked(iteration: Callable, updates: int, bank_size: int) -> Callable:
    """``updates`` iterations in one ``lax.scan``; metrics averaged, episode sums over the chunk."""

    def chunk(runner, env, expert):
        env = train_env(env, jax.random.fold_in(runner.key, 1), bank_size)
        runner = runner.replace(stats=runner.stats.cleared())
        runner, info = jax.lax.scan(lambda r, _: iteration(r, env, expert), runner, None, length=updates)
        return runner, {**jax.tree.map(jnp.nanmean, info), **runner.stats.summary()}

    return chunk


def no_pretraining(env, expert, ac, params, key, h):
    """The ``pretrain`` of a run without imitation (``train.imitation``): the parameters as they are."""
    return params


def example_obs(env: Env):
    """One observation of ``env`` (the shape networks are initialised with)."""
    _, ts = env.reset(jax.random.PRNGKey(0))
    return ts.observation


def flat(tree):
    """Merge the leading (time, env) axes of a rollout's leaves into one batch axis."""
    return jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), tree)
