"""The on-device reversed random walk: legal expert plans that solve the generated starts."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import envs
from envs import generator
from reconfig.core import generate, rules


def _host_task(goals, walk, b):
    """The reconfig task of walk b: its goal's task started at the walk's end."""
    goal_cells = np.asarray(walk.task.goal_positions[b])
    task = next(t for t in goals if np.array_equal([e.pos for e in t.goal], goal_cells))
    return task.with_state(np.asarray(walk.task.positions[b]), np.asarray(walk.task.rotations[b]))


@pytest.mark.parametrize("roll", [False, True])
def test_walks_reverse_into_legal_solving_plans(roll):
    goals = [generate.random_goal_task(s, 6, bounds=3, roll_actions=roll) for s in range(3)]
    env = generator.from_generator(goals, 2, 7)
    bank, walks = jax.jit(generator.make_bank, static_argnums=2)(env.source, jax.random.key(roll), 16)
    assert bank.size == 16
    depth, length = np.asarray(walks.depth), np.asarray(walks.length)
    assert depth.min() >= 2 and depth.max() <= 7 and len(set(depth)) > 3
    assert np.all((1 <= length) & (length <= depth))
    starts = set()
    for b in range(16):
        task = _host_task(goals, walks, b)
        plan = np.asarray(walks.plan[b])
        assert np.all(plan[length[b]:] == -1)
        check = rules.check_plan(task, [rules.unflatten(task, a) for a in plan[: length[b]]])
        assert check.ok and check.distances[0] > 0, check.message
        starts.add(task.positions.tobytes() + task.rotations.tobytes())
    assert len(starts) > 12


def test_env_from_generator_resets_to_fresh_scrambles():
    entries = generate.make_suite("scramble", 5, 2, seed=7, depth=3, bounds=3)
    env = generator.from_generator(entries, 3, 3)  # unsolved entries reach their goal by their plans
    states, ts = jax.jit(lambda k: envs.batch_reset(env, k, 16))(jax.random.key(0))
    assert np.all(np.asarray(states.distance) > 0)
    assert len({np.asarray(p).tobytes() for p in states.positions}) > 8
    for b in range(16):
        goal = next(e.task for e in entries
                    if np.array_equal([g.pos for g in e.task.goal], np.asarray(states.task.goal_positions[b])))
        task = goal.with_state(np.asarray(states.positions[b]), np.asarray(states.rotations[b]))
        mask = np.asarray(ts.observation.action_mask[b]).reshape(env.action_shape)
        np.testing.assert_array_equal(mask, rules.legal_mask(task, rules.State.of(task)))


def test_goals_must_be_reachable():
    entry = generate.scrambled_task(1, 4, 2, bounds=3)
    with pytest.raises(ValueError, match="not solved"):
        generator.from_generator([entry.task], 1, 2)
    with pytest.raises(ValueError, match="min_depth"):
        generator.from_generator([entry], 0, 2)
