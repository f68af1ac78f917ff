"""Checks every ``envs.Env`` should pass, in the spirit of Jumanji's ``check_env_does_not_smoke``
and Pgx's API test: random legal rollouts of auto-reset envs with the reset and the step each
jitted and traced once (``chex.assert_max_traces``: a state whose shapes or dtypes drift fails),
and the invariants of every step and every state visited."""

from __future__ import annotations

from collections.abc import Iterable

import chex
import jax
import numpy as np

from envs.env import Env
from envs.wrappers import AutoReset, batch_reset, draw_actions, step_many

_FACES = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))


def configuration_problem(positions, bounds: int) -> str:
    """What is wrong with a configuration of module cells (N, 3): two modules in one cell, a
    module outside the bounds (``|x| <= bounds`` on each axis), modules not face-connected;
    ``""`` when nothing is."""
    cells = [tuple(int(v) for v in p) for p in np.asarray(positions)]
    occupied = set(cells)
    if len(occupied) != len(cells):
        return "two modules share a cell"
    if max(abs(v) for cell in cells for v in cell) > bounds:
        return f"a module is outside the bounds {bounds}"
    seen, todo = {cells[0]}, [cells[0]]
    while todo:
        x, y, z = todo.pop()
        for dx, dy, dz in _FACES:
            nxt = (x + dx, y + dy, z + dz)
            if nxt in occupied and nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return "" if len(seen) == len(cells) else "the modules are not face-connected"


def _expect(ok, where: str, what: str) -> None:
    if not bool(np.all(ok)):
        raise AssertionError(f"{where}: {what}")


def _finite(tree) -> bool:
    return all(np.all(np.isfinite(x)) for x in jax.tree.leaves(tree) if np.issubdtype(np.asarray(x).dtype, np.floating))


def _check_states(states, masks, where: str, envs: Iterable[int]) -> None:
    stuck, mask_empty = np.asarray(states.stuck), ~np.asarray(masks).any(axis=-1)
    _expect(stuck == mask_empty, where, "the state's stuck flag disagrees with its action mask")
    positions, bounds = np.asarray(states.positions), np.asarray(states.task.bounds)
    for b in envs:
        problem = configuration_problem(positions[b], int(bounds[b]))
        _expect(not problem, f"{where}, env {b}", problem)


def check_env_does_not_smoke(env: Env, key: jax.Array | None = None, *, num_envs: int = 4,
                             num_steps: int = 24) -> dict:
    """Run ``num_envs`` auto-reset copies of ``env`` for ``num_steps`` uniformly random legal
    actions, the reset and the step jitted and traced once each, and check after every step:
    no legal action judged illegal; finite rewards and observations; ``discount`` 0 exactly at
    termination; never terminated and truncated at once; truncation exactly at ``max_steps``
    and no episode longer; solved implies terminated; the step counter counts the episode;
    the stuck flag agrees with the mask; every configuration in bounds, without two modules in
    one cell, face-connected. Raises AssertionError naming the step, env and invariant.

    Returns host arrays for further checks: ``positions``, ``steps``, ``goal_positions`` of
    the states after each step (T, B, ...), ``last`` and ``solved`` (T, B), and ``lengths``
    of the finished episodes."""
    key = jax.random.key(0) if key is None else key
    auto = AutoReset(env)
    reset = jax.jit(chex.assert_max_traces(lambda k: batch_reset(auto, k, num_envs), n=1))
    step = jax.jit(chex.assert_max_traces(lambda s, m, k: step_many(auto, s, draw_actions(k, m)), n=1))
    first, key = jax.random.split(key)
    states, ts = reset(first)
    _check_states(states, ts.observation.action_mask, "reset", range(num_envs))
    _expect(_finite(ts.observation), "reset", "a non-finite observation")
    length = np.zeros(num_envs, np.int64)
    finished, record = [], {"positions": [], "steps": [], "goal_positions": [], "last": [], "solved": []}
    max_steps = env.params.max_steps
    for t, k in enumerate(jax.random.split(key, num_steps)):
        had_legal = np.asarray(ts.observation.action_mask).any(axis=-1)
        states, ts = step(states, ts.observation.action_mask, k)
        where = f"step {t}"
        terminated, truncated = np.asarray(ts.terminated), np.asarray(ts.truncated)
        solved, last = np.asarray(ts.extras["solved"]), np.asarray(ts.last())
        length += 1
        _expect(~(np.asarray(ts.extras["illegal"]) & had_legal), where, "a legal action was judged illegal")
        _expect(np.isfinite(np.asarray(ts.reward)), where, "a non-finite reward")
        _expect(_finite(ts.observation), where, "a non-finite observation")
        _expect(np.asarray(ts.discount) == np.where(terminated, 0.0, 1.0), where, "discount is not 0 exactly at termination")
        _expect(~(terminated & truncated), where, "terminated and truncated at once")
        _expect(~solved | terminated, where, "solved but not terminated")
        _expect((length == max_steps) <= (truncated | terminated), where, f"an episode ran past max_steps = {max_steps}")
        _expect(~truncated | (length == max_steps), where, "truncated before max_steps")
        finished += length[last].tolist()
        length[last] = 0
        _expect(np.asarray(states.steps) == length, where, "the step counter disagrees with the episode length")
        _check_states(states, ts.observation.action_mask, where, range(num_envs))
        for name, value in (("positions", states.positions), ("steps", states.steps),
                            ("goal_positions", states.task.goal_positions), ("last", last), ("solved", solved)):
            record[name].append(np.asarray(value))
    return {**{k: np.stack(v) for k, v in record.items()}, "lengths": np.asarray(finished, np.int64)}
