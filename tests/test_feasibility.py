"""Arm-feasibility mask: shaped like the env's action mask, a necessary condition of a single
transfer (the handling, without relays, executes none of the moves it masks out), and usable
as the env's optional arm mask."""

import jax
import numpy as np
import pytest

from envs import env as envs_env
from reconfig import feasibility, generate, handling, rules

MASK = jax.jit(feasibility.feasibility_mask, static_argnums=2)


@pytest.fixture(scope="module")
def scrambled():
    entry = generate.scrambled_task(0, 12, 6)
    task = entry.task
    mask = np.asarray(MASK(task.positions, task.rotations, 1))
    legal = rules.legal_mask(task, rules.State(task.positions, task.rotations)).reshape(-1)
    return task, mask, legal


def test_shape_and_some_moves_masked(scrambled):
    task, mask, legal = scrambled
    assert mask.shape == (int(np.prod(rules.action_shape(task))),) and mask.dtype == bool
    assert 0 < int((legal & ~mask).sum()) < int(legal.sum())


def test_masked_moves_are_not_executable_by_one_transfer(scrambled):
    task, mask, legal = scrambled
    masked = np.nonzero(legal & ~mask)[0][:4]
    kept = np.nonzero(legal & mask)[0][:2]
    for a in masked:
        motion = handling.execute_plan(task, [rules.unflatten(task, int(a))], max_relays=0)
        assert not motion.report[0]["executable"], motion.report[0]
    assert any(
        handling.execute_plan(task, [rules.unflatten(task, int(a))], max_relays=0).report[0]["executable"] for a in kept
    )


def test_roll_actions_shape():
    entry = generate.scrambled_task(1, 5, 3, roll_actions=True)
    task = entry.task
    mask = np.asarray(MASK(task.positions, task.rotations, 4))
    assert mask.shape == (5 * 5 * 6 * 4,)
    assert mask.any()


def test_env_applies_the_mask(scrambled):
    task, mask, legal = scrambled
    env = envs_env.from_task(task, arm_mask_fn=feasibility.arm_mask_fn(task.roll_actions))
    _, timestep = jax.jit(env.reset)(jax.random.PRNGKey(0))
    np.testing.assert_array_equal(np.asarray(timestep.observation.action_mask), legal & mask)
