"""``actions = "factored"``: the env, the generator and the arm-mask env with the factorised
rules step exactly like the dense ones, pass the env checks, and hold more than 32 modules."""

from __future__ import annotations

import chex
import jax
import numpy as np
import pytest

import envs
from envs.generator import from_generator
from envs.testing import check_env_does_not_smoke
from envs.wrappers import draw_actions
from reconfig.arm.feasibility import with_arm_mask
from reconfig.core import generate


@pytest.fixture(scope="module")
def entries():
    return generate.make_suite("scramble", 7, 6, seed=11, depth=5, bounds=3)


def test_a_factored_action_steps_to_the_dense_next_state(entries):
    """Both envs stepped with the same random legal actions: every mask and state agree."""
    pair = [envs.from_suite(entries), envs.from_suite(entries, actions="factored")]
    resets = [jax.jit(jax.vmap(env.reset)) for env in pair]
    steps = [jax.jit(jax.vmap(env.step)) for env in pair]
    (sd, td), (sf, tf) = (reset(jax.random.split(jax.random.key(0), 4)) for reset in resets)
    for t, key in enumerate(jax.random.split(jax.random.key(1), 8)):
        np.testing.assert_array_equal(td.observation.action_mask, tf.observation.action_mask, err_msg=f"step {t}")
        for field in ("positions", "rotations", "steps", "distance", "stuck"):
            np.testing.assert_array_equal(getattr(sd, field), getattr(sf, field), err_msg=f"step {t} {field}")
        actions = draw_actions(key, td.observation.action_mask)
        (sd, td), (sf, tf) = steps[0](sd, actions), steps[1](sf, actions)
        assert not np.any(np.asarray(td.extras["illegal"])) and not np.any(np.asarray(tf.extras["illegal"]))


def test_factored_generator_walks_equal_the_dense_ones(entries):
    key = jax.random.split(jax.random.key(3), 4)
    a, b = (jax.jit(jax.vmap(from_generator(entries, 2, 4, actions=actions).source.walk))(key)
            for actions in ("dense", "factored"))
    chex.assert_trees_all_equal(a, b)


@pytest.mark.parametrize("kind", ["generator", "arm-mask"])
def test_env_does_not_smoke(entries, kind):
    chex.clear_trace_counter()
    if kind == "generator":
        env = from_generator(entries, 2, 3)
    else:
        env = with_arm_mask(envs.from_suite(entries))
    out = check_env_does_not_smoke(env, num_envs=3, num_steps=6)
    assert out["positions"].shape == (6, 3, 7, 3)


def test_more_than_32_modules_need_the_factored_form():
    suite = generate.make_suite("scramble", 40, 2, seed=5, depth=3, bounds=6)
    with pytest.raises(ValueError, match='actions = "factored"'):
        envs.from_suite(suite)
    env = envs.from_suite(suite, actions="factored")
    assert env.num_actions == 40 * 40 * 6
    chex.clear_trace_counter()
    check_env_does_not_smoke(env, num_envs=2, num_steps=6)
