"""``actions = "factored"``: the env, the generator and the arm-mask env with the factorised
rules step exactly like the dense ones, pass the env checks, and hold more than 32 modules."""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs import factored
from envs.bank import TaskBank
from envs.generator import from_generator
from envs.state import GoalStatus
from envs.testing import check_env_does_not_smoke
from envs.wrappers import AutoReset, draw_actions
from reconfig.arm.feasibility import with_arm_mask
from reconfig.core import generate, moves
from train.trainer import train_env


@pytest.fixture(scope="module")
def entries():
    return generate.make_suite("scramble", 7, 6, seed=11, depth=5, bounds=3)


def test_a_factored_action_steps_to_the_dense_next_state(entries):
    """Both envs stepped with the same random legal actions: every mask and state agree."""
    pair = [envs.from_suite(entries), envs.from_suite(entries, actions="factored")]
    resets = [jax.jit(jax.vmap(env.reset)) for env in pair]
    steps = [jax.jit(jax.vmap(env.step)) for env in pair]
    (sd, td), (sf, tf) = (reset(jax.random.split(jax.random.key(0), 4)) for reset in resets)
    allows = jax.jit(lambda obs, a: obs.allows(a))
    for t, key in enumerate(jax.random.split(jax.random.key(1), 8)):
        assert isinstance(tf.observation, envs.FactoredObservation)
        np.testing.assert_array_equal(td.observation.action_mask, tf.observation.action_mask, err_msg=f"step {t}")
        np.testing.assert_array_equal(td.observation.adjacency, tf.observation.adjacency, err_msg=f"step {t}")
        np.testing.assert_array_equal(td.observation.any_legal(), tf.observation.any_legal())
        some = jax.random.randint(key, (4,), 0, pair[0].num_actions)
        np.testing.assert_array_equal(allows(td.observation, some), allows(tf.observation, some))
        for outside in (-1, pair[0].num_actions):
            assert not np.any(allows(td.observation, jnp.full(4, outside))) and not np.any(allows(tf.observation, jnp.full(4, outside)))
        for field in ("positions", "rotations", "steps", "distance", "stuck"):
            np.testing.assert_array_equal(getattr(sd, field), getattr(sf, field), err_msg=f"step {t} {field}")
        actions = draw_actions(key, td.observation.action_mask)
        assert np.all(allows(tf.observation, actions)) and np.all(allows(td.observation, actions))
        (sd, td), (sf, tf) = steps[0](sd, actions), steps[1](sf, actions)
        assert not np.any(np.asarray(td.extras["illegal"])) and not np.any(np.asarray(tf.extras["illegal"]))


def test_a_step_checks_its_move_against_the_carried_moves_as_against_the_rules(entries):
    """Every state a factored env returns (reset, step, auto-reset) carries its ``MoveWords``;
    its transition equals that of the same state without them (the full rule check), for legal
    and random (mostly illegal) actions, across episode ends."""
    env = AutoReset(envs.from_suite(entries, actions="factored", params=envs.EnvParams(max_steps=4)))
    reset, step = jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))
    transition = jax.jit(jax.vmap(env.env.transition))
    state, ts = reset(jax.random.split(jax.random.key(3), 8))
    illegal = []
    for key in jax.random.split(jax.random.key(4), 10):
        assert state.moves is not None
        draw, pick = jax.random.split(key)
        actions = jnp.where(jnp.arange(8) < 4, draw_actions(draw, ts.observation.action_mask),
                            jax.random.randint(pick, (8,), 0, env.env.num_actions))
        carried = transition(state, actions)
        chex.assert_trees_all_equal(carried, transition(state.replace(moves=None), actions))
        illegal.append(np.asarray(carried[4]["illegal"]))
        state, ts = step(state, actions)
    illegal = np.stack(illegal)
    assert not illegal[:, :4].any() and illegal[:, 4:].any()


@pytest.mark.parametrize("kind, n_modules, rolls", [("scramble", 7, False), ("scramble", 40, False), ("paper", 16, True)])
def test_a_carried_neighbourhood_and_goal_status_equal_the_looked_up_ones_after_every_step(kind, n_modules, rolls):
    """Every state of a factored env (reset, legal and illegal steps, auto-resets) carries the
    ``Neighbourhood`` that a look-up of its cells gives and the ``GoalStatus`` that comparing
    every module with every entry gives, and its observation equals the one made from scratch
    (the paper's tasks: a facing for every entry, moves that roll)."""
    tasks = generate.make_suite(kind, n_modules, 3, seed=5, depth=6, bounds=6, roll_actions=rolls)
    env = AutoReset(envs.from_suite(tasks, actions="factored", params=envs.EnvParams(max_steps=5)))
    reset, step = jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))
    look_up = jax.jit(jax.vmap(lambda p: factored.Neighbourhood.of(p, "sorted")))
    goal_status = jax.jit(jax.vmap(GoalStatus.of))
    afresh = jax.jit(jax.vmap(lambda s: env.observe(s.replace(neighbourhood=None, goals=None))))
    state, ts = reset(jax.random.split(jax.random.key(6), 6))
    for key in jax.random.split(jax.random.key(7), 12):
        chex.assert_trees_all_equal(state.neighbourhood, look_up(state.positions))
        chex.assert_trees_all_equal(state.goals, goal_status(state.task, state.positions, state.rotations))
        np.testing.assert_array_equal(state.distance, state.goals.distance)
        chex.assert_trees_all_equal(ts.observation, afresh(state))
        draw, pick = jax.random.split(key)
        actions = jnp.where(jnp.arange(6) < 4, draw_actions(draw, ts.observation.action_mask),
                            jax.random.randint(pick, (6,), 0, env.env.num_actions))
        state, ts = step(state, actions)


def test_a_factored_bank_keeps_its_start_words_and_resets_step_as_without_them(entries):
    """A factorised env's bank (a suite's, and each chunk's bank of walks) keeps every task's
    ``StartWords``; a dense env's keeps none. Auto-resetting from the kept words gives the same
    states, observations and rewards as deriving them at every reset."""
    cached = envs.from_suite(entries, actions="factored", params=envs.EnvParams(max_steps=3))
    assert cached.source.starts is not None and envs.from_suite(entries).source.starts is None
    walks = from_generator(entries, 1, 3, actions="factored")
    assert train_env(walks, jax.random.key(0), 4).source.starts is not None
    derived = cached.replace(source=TaskBank(cached.source.tasks))
    runs = []
    for env in (AutoReset(cached), AutoReset(derived)):
        reset, step = jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))
        state, ts = reset(jax.random.split(jax.random.key(8), 6))
        run = [(state, ts)]
        for key in jax.random.split(jax.random.key(9), 8):
            state, ts = step(state, draw_actions(key, ts.observation.action_mask))
            run.append((state, ts))
        runs.append(run)
    chex.assert_trees_all_equal(*runs)
    assert sum(int(np.sum(ts.last())) for _, ts in runs[0]) >= 6  # every lane auto-reset (max_steps 3)


def test_the_factored_observation_is_linear_in_n_and_composes_every_row(entries):
    """No field of the factorised observation has two axes of N; its rows agree with the dense
    mask, and so does the one-move rule check (R5 for the mover alone) on every action."""
    env = envs.from_suite(entries, actions="factored")
    state, ts = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.key(2), 3))
    obs, p, q, bounds = ts.observation, state.positions[0], state.rotations[0], state.task.bounds[0]
    n = env.n_modules
    assert all(x.shape[1:].count(n) <= 1 for x in jax.tree.leaves(obs))  # (B, N, columns) at most
    dense = np.asarray(jax.jit(envs.legal_mask, static_argnums=3)(p, q, bounds, 1)).reshape(n, n, 6)
    rows = jax.jit(jax.vmap(lambda i: obs.target_mask(i)))(jnp.arange(n))  # (N_i, B, N, 6)
    np.testing.assert_array_equal(np.asarray(rows[:, 0]), dense)
    i, j, k, _r, _ok = moves.decode(jnp.arange(env.num_actions), n, 1)
    legal = jax.jit(jax.vmap(factored.action_legal, in_axes=(None, None, None, 0, 0, 0)))(p, q, bounds, i, j, k)
    np.testing.assert_array_equal(np.asarray(legal), dense.reshape(-1))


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
