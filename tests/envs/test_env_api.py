"""The environment API: traces, rollouts, vmap, auto-reset, episode ends, observations."""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import networkx as nx
import numpy as np
import pytest

import envs
from envs import wrappers
from envs.testing import check_env_does_not_smoke, configuration_problem
from reconfig.core import generate, rules
from reconfig.core.task import save_suite, save_task

N = 6


@pytest.fixture(scope="module")
def entries():
    return generate.make_suite("scramble", N, 6, seed=3, depth=4, bounds=3)


def test_configuration_problem_agrees_with_networkx():
    """The env checks' connectivity and overlap test against networkx as an independent oracle."""
    rng = np.random.default_rng(0)
    for _ in range(200):
        cells = rng.integers(-2, 3, size=(int(rng.integers(2, 7)), 3))
        graph = nx.Graph()
        graph.add_nodes_from(map(tuple, cells))
        graph.add_edges_from((tuple(a), tuple(b)) for a in cells for b in cells if np.abs(a - b).sum() == 1)
        valid = len(graph) == len(cells) and nx.is_connected(graph)
        assert (configuration_problem(cells, 2) == "") == valid, cells
    assert configuration_problem([[0, 0, 0], [3, 0, 0]], 2) == "a module is outside the bounds 2"


def test_jitted_step_traces_once(entries):
    env = envs.from_suite(entries)
    chex.clear_trace_counter()
    step = jax.jit(chex.assert_max_traces(env.step, n=1))
    state, ts = jax.jit(env.reset)(jax.random.key(0))
    pick = jax.jit(envs.random_legal_action)
    for t in range(5):
        state, ts = step(state, pick(jax.random.key(t), ts.observation.action_mask))
    state, ts = step(state, jnp.int32(-3))  # an out-of-range action takes the same trace
    assert bool(ts.extras["illegal"])


def _stats_rollout(env, key, batch, steps):
    runner = wrappers.EpisodeStats(wrappers.AutoReset(env))
    states, ts = wrappers.batch_reset(runner, key, batch)

    def body(carry, step_key):
        states, ts = carry
        u = jax.random.uniform(step_key, (batch,))
        actions = jax.vmap(wrappers.pick_legal)(u, ts.observation.action_mask)
        states, ts = wrappers.step_many(runner, states, actions)
        return (states, ts), (ts.extras["episode"], ts.discount, ts.truncated)

    _, outs = jax.lax.scan(body, (states, ts), jax.random.split(key, steps))
    return outs


def test_episode_stats_count_the_finished_episodes(entries):
    env = envs.from_suite(entries, params=envs.EnvParams(max_steps=15))
    rollout = jax.jit(_stats_rollout, static_argnums=(2, 3))
    episode, discount, truncated = rollout(env, jax.random.key(1), 4, 40)
    done = np.asarray(episode["done"])
    assert done.sum() >= 8  # every env finished at least two episodes
    lengths = np.asarray(episode["length"])[done]
    assert lengths.min() >= 1 and lengths.max() <= 15
    assert np.all(np.asarray(discount)[np.asarray(truncated)] == 1.0)


def test_vmap_over_64_envs_equals_single_runs(entries):
    env = envs.from_suite(entries)

    def run(key):
        state, ts = env.reset(key)

        def body(carry, u):
            state, ts = carry
            state, ts = env.step(state, wrappers.pick_legal(u, ts.observation.action_mask))
            return (state, ts), (ts.reward, state.positions, state.rotations, ts.observation.action_mask)

        return jax.lax.scan(body, (state, ts), jax.random.uniform(key, (8,)))[1]

    keys = jax.random.split(jax.random.key(2), 64)
    batched = jax.jit(jax.vmap(run))(keys)
    single = jax.jit(run)
    for b in range(64):
        one = single(keys[b])
        for x, y in zip(batched, one):
            np.testing.assert_array_equal(np.asarray(x[b]), np.asarray(y))


def test_random_legal_rollouts_pass_the_env_checks_and_auto_reset_draws_new_tasks(entries):
    out = check_env_does_not_smoke(envs.from_suite(entries, params=envs.EnvParams(max_steps=3)), jax.random.key(4),
                                   num_envs=2, num_steps=30)
    last = out["last"]
    assert len(out["lengths"]) >= 16 and out["lengths"].max() <= 3
    drawn = {g.tobytes() for g in out["goal_positions"][last]}
    assert len(drawn) >= 3  # the state after an end is a fresh episode of a task drawn afresh
    starts = {e.task.positions.astype(np.int32).tobytes() for e in entries}
    assert all(p.tobytes() in starts for p in out["positions"][last])


def test_termination_truncation_and_illegal_no_op():
    entry = generate.scrambled_task(11, N, 1, bounds=3)
    task = entry.task
    env = envs.from_task(task, params=envs.EnvParams(max_steps=2))
    step = jax.jit(env.step)
    state, ts = jax.jit(env.reset)(jax.random.key(0))
    assert int(state.distance) == rules.distance(task, rules.State.of(task)) > 0
    solve = rules.flat_index(task, entry.reference_plan[0])
    done_state, ts = step(state, jnp.int32(solve))
    assert bool(ts.terminated) and not bool(ts.truncated) and float(ts.discount) == 0.0
    assert bool(ts.extras["solved"]) and float(ts.reward) == pytest.approx(1.0 - 0.01)
    illegal = int(np.flatnonzero(~np.asarray(ts.observation.action_mask))[0])
    s1, ts1 = step(state, jnp.int32(illegal))
    s2, ts2 = step(s1, jnp.int32(env.num_actions))  # out of range
    for s, t in ((s1, ts1), (s2, ts2)):
        assert bool(t.extras["illegal"]) and float(t.reward) < -1.0
        np.testing.assert_array_equal(np.asarray(envs.positions(s)), task.positions)
        np.testing.assert_array_equal(np.asarray(envs.poses(s)), task.poses())
    assert not bool(ts1.last())
    assert bool(ts2.truncated) and not bool(ts2.terminated) and float(ts2.discount) == 1.0


def test_observation_carries_goal_and_matches_observation_of(entries, tmp_path):
    task = entries[0].task
    save_task(task, tmp_path / "task.json")
    env = envs.from_task(tmp_path / "task.json")
    _, ts = jax.jit(env.reset)(jax.random.key(0))
    obs = ts.observation
    arrays = envs.task_arrays(task, env.type_names)
    again = jax.jit(env.observation_of)(arrays, arrays.positions, arrays.rotations)
    jax.tree.map(np.testing.assert_array_equal, obs, again)
    np.testing.assert_array_equal(np.asarray(obs.goal_positions), [g.pos for g in task.goal])
    np.testing.assert_array_equal(np.asarray(obs.matrix[:, 10:13]), [g.pos for g in task.goal])
    np.testing.assert_array_equal(np.asarray(obs.matrix[:, 3:9]), task.poses())
    t = env.n_types
    assert obs.action_mask.shape == (N * N * 6,) and obs.action_mask.dtype == jnp.bool_
    assert obs.module_features.shape == (N, 3 + 24 + 7 + t + 2)
    assert obs.goal_features.shape == (N, 3 + 7 + t + 1)
    ref = rules.legal_mask(task, rules.State.of(task))
    np.testing.assert_array_equal(np.asarray(obs.action_mask).reshape(env.action_shape), ref)
    want = [rules.entry_satisfied(task, rules.State.of(task), g) for g in range(N)]
    np.testing.assert_array_equal(np.asarray(obs.satisfied), want)


def test_suite_file_with_rolls(tmp_path):
    suite = generate.make_suite("scramble", 4, 3, seed=0, depth=3, roll_actions=True, bounds=3)
    save_suite("rolls", suite, tmp_path / "suite.json")
    env = envs.from_suite(tmp_path / "suite.json")
    assert env.action_shape == (4, 4, 6, 4) and env.num_actions == 4 * 4 * 6 * 4
    state, ts = jax.jit(env.reset)(jax.random.key(5))
    ref_task = next(e.task for e in suite if np.array_equal(e.task.positions, np.asarray(state.positions)))
    ref = rules.legal_mask(ref_task, rules.State.of(ref_task))
    np.testing.assert_array_equal(np.asarray(ts.observation.action_mask).reshape(env.action_shape), ref)


def test_arm_mask_is_anded_and_a_full_block_ends_the_episode(entries):
    task = entries[1].task

    def no_module_one(task_arrays, positions, rotations):
        return (jnp.arange(N * N * 6) // (N * 6)) != 1

    env = envs.from_task(task, arm_mask_fn=no_module_one)
    _, ts = jax.jit(env.reset)(jax.random.key(0))
    ref = rules.legal_mask(task, rules.State.of(task)).reshape(-1)
    np.testing.assert_array_equal(np.asarray(ts.observation.action_mask), ref & np.asarray(no_module_one(0, 0, 0)))

    blocked = envs.from_task(task, arm_mask_fn=lambda *_: jnp.zeros(N * N * 6, bool))
    state, ts = jax.jit(blocked.reset)(jax.random.key(0))
    assert not np.any(np.asarray(ts.observation.action_mask)) and bool(ts.extras["dead_end"])
    _, ts = jax.jit(blocked.step)(state, jnp.int32(int(np.flatnonzero(ref)[0])))  # legal by the rules: executed
    assert not bool(ts.extras["illegal"]) and bool(ts.terminated) and bool(ts.extras["dead_end"])


def test_a_bank_built_on_the_host_equals_the_stacked_task_arrays(entries):
    """``bank_arrays`` (one transfer per field; thousands of goals in seconds) gives the arrays
    of ``task_arrays`` stacked, and names the task whose types are not in the vocabulary."""
    from envs import state as st

    tasks = [e.task for e in entries]
    names = st.type_vocabulary(tasks)
    bank = st.bank_arrays(tasks, names)
    jax.tree.map(np.testing.assert_array_equal, bank, st.stack([st.task_arrays(t, names) for t in tasks]))
    assert bank.positions.shape == (len(tasks), N, 3) and bank.positions.dtype == jnp.int32
    with pytest.raises(ValueError, match=f"task {tasks[0].name}: types .* are not in the vocabulary"):
        st.bank_arrays(tasks, names[:1])
