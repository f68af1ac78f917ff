"""The jitted training program: chunks under jit with vmap over seeds, exact resume, learning."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from train_helpers import tiny_config, tiny_suite

from reconfig.core import rules
from reconfig.core.task import load_suite
from train import algorithms, loop
from train.checkpoint import Checkpointer, load_policy
from train.evaluate import evaluate, summary
from train.policy_planner import plan_with_policy
from train.rollout import RunningEpisodes, collect, reset_batch


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    return tiny_suite(tmp_path_factory.mktemp("suite"))


@pytest.mark.parametrize(
    "algo, imitation, goals",
    [("a2c", "bc", 0), ("sac", "none", 16), ("gail", "none", 16)],
)
def test_one_chunk_runs_under_jit_vmapped_over_two_seeds(suite, tmp_path, algo, imitation, goals):
    """Suite tasks with reference-plan experts, or generated walks (a fresh bank per chunk)."""
    chex.clear_trace_counter()
    config = tiny_config(suite, tmp_path, algo={"name": algo}, imitation={"kind": imitation},
                         env={"goals": goals, "max_depth": 3, "bank_size": 8})
    trainer = algorithms.make_train(config)
    keys = jax.random.split(jax.random.PRNGKey(0), 2)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def chunk(runner, env, expert):
        return jax.vmap(trainer.chunk, in_axes=(0, None, None))(runner, env, expert)

    runner = jax.jit(jax.vmap(trainer.init, in_axes=(0, None, None)))(keys, trainer.env, trainer.expert)
    runner, metrics = chunk(runner, trainer.env, trainer.expert)
    runner, metrics = chunk(runner, trainer.env, trainer.expert)  # no retrace
    leaves = jax.tree.leaves(trainer.policy_params(runner))
    assert all(x.shape[0] == 2 for x in leaves)
    assert any(not np.allclose(x[0], x[1]) for x in leaves)  # seeds differ
    assert np.all(np.asarray(runner.updates) == 2 * trainer.updates_per_chunk)
    for name in ("mean_return", "episodes"):
        assert metrics[name].shape == (2,)
    finite = [k for k, v in metrics.items() if np.all(np.isfinite(np.asarray(v)))]
    assert "episodes" in finite


def test_a_checkpoint_of_the_untyped_runner_still_restores(tmp_path):
    """Checkpoints saved before the runner was typed keep GAIL's discriminator in a dict ``extra``."""
    from train.gail import GailRunner, RunningStats
    from train.runner import legacy_tree

    runner = GailRunner({"actor": jnp.arange(3.0)}, {"mu": jnp.ones(3)}, {"positions": jnp.zeros((2, 4, 3), jnp.int32)},
                        jnp.ones((2, 5)), RunningEpisodes.create(2), jax.random.PRNGKey(0), jnp.int32(7),
                        {"lr_actor": jnp.float32(1e-3)}, {"w": jnp.full(4, 2.0)}, {"m": jnp.zeros(4)},
                        RunningStats.create())
    assert set(legacy_tree(runner)["extra"]) == {"disc", "disc_opt", "reward_stats"}
    ckpt = Checkpointer(tmp_path / "run")
    ckpt.save(1, legacy_tree(runner), {"params": runner.params})
    restored = ckpt.restore(1, runner)
    ckpt.close()
    assert type(restored) is GailRunner
    chex.assert_trees_all_equal(restored, runner)


def test_a_checkpoint_saved_before_env_states_carried_their_words_still_restores(tmp_path):
    """A factored env's runner saved without ``EnvState.moves``, ``neighbourhood`` and ``goals``
    (as code before them wrote it) restores with them derived: equal to the runner that carries
    them."""
    import envs
    from reconfig.core import generate
    from train.runner import Runner

    env = envs.from_suite(generate.make_suite("scramble", 6, 2, seed=1, depth=3, bounds=3), actions="factored")
    keys = jax.random.split(jax.random.PRNGKey(0), 6).reshape(2, 3, 2)  # seeds x envs
    state, ts = jax.jit(jax.vmap(jax.vmap(env.reset)))(keys)
    runner = Runner({"actor": jnp.arange(3.0)}, {}, state, ts.observation, RunningEpisodes.create(3),
                    jax.random.PRNGKey(1), jnp.int32(2), {})
    ckpt = Checkpointer(tmp_path / "run")
    ckpt.save(1, runner.replace(env_state=state.replace(moves=None, neighbourhood=None, goals=None)), {"params": runner.params})
    restored = ckpt.restore(1, runner)
    ckpt.close()
    chex.assert_trees_all_equal(restored, runner)


def _params(run_dir):
    return load_policy(run_dir)[1]["params"]


def test_resume_reproduces_the_uninterrupted_run_exactly(suite, tmp_path):
    config = tiny_config(suite, tmp_path, train={"chunks": 3, "total_steps": 48})
    whole, split = tmp_path / "whole", tmp_path / "split"
    loop.run(config, out=whole, print_fn=lambda *_: None)
    loop.run(config, out=split, print_fn=lambda *_: None, stop_after=1)
    assert Checkpointer(split).latest() == 1
    lines = []
    loop.run(config, out=split, print_fn=lines.append)
    assert any(line.startswith("resumed") for line in lines)
    a, b = _params(whole), _params(split)
    chex.assert_trees_all_equal(a, b)
    assert (whole / "metrics.jsonl").read_text().count("\n") == 3
    assert (whole / "tb").is_dir()


def test_trained_policy_beats_random_play(suite, tmp_path):
    config = tiny_config(
        suite, tmp_path,
        network={"hidden": [64]},
        algo={"name": "ppo", "num_envs": 16, "num_steps": 8, "lr_actor": 3e-3, "lr_critic": 3e-3, "update_epochs": 2},
        train={"total_steps": 4096, "chunks": 2},
    )
    loop.run(config, out=tmp_path, print_fn=lambda *_: None)
    _, entries = load_suite(suite)
    trainer = algorithms.make_train(config)
    params = _params(tmp_path)
    result = evaluate(trainer.env, trainer.logits, params, entries)
    trained = summary(result)["success_rate"]

    def uniform(params, obs):
        return jnp.zeros(obs.action_mask.shape), jnp.zeros(obs.action_mask.shape[0])

    state, obs = reset_batch(trainer.env, jax.random.PRNGKey(1), 64)
    (_, _, stats, _), _ = collect(trainer.env, uniform, None, None, state, obs, RunningEpisodes.create(64),
                                  jax.random.PRNGKey(2), 64)
    random_rate = float(stats.summary()["success_rate"])
    assert trained >= 0.75, (trained, random_rate)
    assert trained > random_rate + 0.2, (trained, random_rate)

    plan = plan_with_policy(entries[0].task, tmp_path)
    check = rules.check_plan(entries[0].task, plan.actions)
    assert check.steps == len(plan.actions) and plan.extra["solved"] == check.solved
