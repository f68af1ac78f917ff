"""Data preparation, once per run, before any program is built: the training env of ``[env]``
and the expert (observation, action) pairs of BC and GAIL. The suite is read once."""

from __future__ import annotations

import dataclasses

import jax

from envs.env import Env, EnvParams, from_suite
from envs.generator import WalkGenerator, from_generator
from reconfig.arm.feasibility import with_arm_mask
from reconfig.core import generate
from reconfig.core.task import SuiteEntry, load_suite
from train import expert as expert_data
from train.config import Config, ConfigError, EnvConfig


def env_params(e: EnvConfig) -> EnvParams:
    """The env's episode length and reward weights: every ``EnvParams`` field from the ``[env]``
    key of the same name."""
    return EnvParams(**{f.name: getattr(e, f.name) for f in dataclasses.fields(EnvParams)})


def load_entries(config: Config) -> list[SuiteEntry]:
    """The entries of ``env.suite``; ConfigError naming the key for a file that is not a suite."""
    try:
        return load_suite(config.env.suite)[1]
    except ValueError as err:
        raise ConfigError(f"env.suite: {config.env.suite}: {err}") from None


def make_env(config: Config, entries: list[SuiteEntry] | None = None) -> Env:
    """The training env of ``[env]``: tasks drawn uniformly from the suite's ``entries`` (read
    from ``env.suite`` if not given) at every reset or, with ``env.goals > 0``, from reversed
    random walks (``envs.generator``) of random goal structures with the suite's module count
    and type catalogue (``trainer.train_env`` turns those into a bank per chunk); with
    ``env.arm_mask`` the arm-feasibility mask is ANDed into the action mask; ``env.actions``
    picks the dense or factorised evaluation of the rules (``envs.factored``)."""
    e = config.env
    entries = load_entries(config) if entries is None else entries
    params = env_params(e)
    try:
        if not e.goals:
            env = from_suite(entries, params=params, actions=e.actions)
        else:
            first = entries[0].task
            goals = [generate.random_goal_task(e.goal_seed + g, first.n_modules, bounds=first.bounds,
                                               roll_actions=first.roll_actions, types=first.types)
                     for g in range(e.goals)]
            env = from_generator(goals, e.min_depth, e.max_depth, params=params, actions=e.actions)
    except ValueError as err:
        raise ConfigError(f"env.suite: {e.suite}: {err}") from None
    return with_arm_mask(env, e.arm_mask)


def needs_expert(config: Config) -> bool:
    """Whether the run imitates (BC, GAIL, or an imitation phase before RL)."""
    return config.algo.name in ("bc", "gail") or config.imitation.kind != "none"


def make_expert(config: Config, env: Env, entries: list[SuiteEntry] | None = None) -> dict | None:
    """Expert pairs when the run imitates (else None): ``imitation.expert`` (a ``reconfig-experts/1``
    file), else generated walks or the reference plans (reversed random walks) of the suite's
    ``entries`` (read from ``env.suite`` if not given)."""
    if not needs_expert(config):
        return None
    if config.imitation.expert:
        try:
            return expert_data.from_file(env, config.imitation.expert)
        except ValueError as err:
            raise ConfigError(f"imitation.expert: {err}") from None
    if isinstance(env.source, WalkGenerator):
        return expert_data.from_walks(env, jax.random.PRNGKey(config.env.goal_seed), config.env.bank_size * 4)
    entries = load_entries(config) if entries is None else entries
    try:
        return expert_data.dataset(env, entries)
    except ValueError as err:
        raise ConfigError(f"env.suite: {config.env.suite}: {err}") from None


def prepare(config: Config) -> tuple[Env, dict | None]:
    """(training env, expert pairs or None) of ``config``, the suite read once."""
    entries = load_entries(config)
    env = make_env(config, entries)
    return env, make_expert(config, env, entries)
