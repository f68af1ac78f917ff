"""Policy-guided beam search and best-of-K sampling (train.beam) with a tiny trained checkpoint."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs import state as st
from reconfig.commands import planners
from reconfig.core import generate, rules
from reconfig.plan.search import astar
from train.beam import SearchOptions, describe, state_hash


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A 4-module attention policy (it works for any N) after a few behaviour cloning steps on the
    tiny suite's reversed walks, saved as ``reconfig train`` saves it."""
    from train_helpers import tiny_config, tiny_suite

    from train import bc
    from train.checkpoint import Checkpointer, save_config, save_spec
    from train.data import make_env, make_expert
    from train.networks import env_spec, make_actor_critic

    folder = tmp_path_factory.mktemp("beam")
    suite = tiny_suite(folder)
    run = folder / "run"
    config = tiny_config(suite, run, network={"kind": "attention"}, imitation={"kind": "bc"},
                         env={"suite": str(suite), "max_steps": 12})
    env = make_env(config)
    ac = make_actor_critic(config.network, env_spec(env))
    _, ts = env.reset(jax.random.PRNGKey(0))
    params = ac.init(jax.random.PRNGKey(1), ts.observation)
    params, _ = bc.train(params, ac.logits, make_expert(config, env), jax.random.PRNGKey(2), steps=16,
                         batch_size=16, lr=3e-3)
    save_config(run, config)
    save_spec(run, env.n_modules, env.n_rolls, env.type_names)
    ckpt = Checkpointer(run)
    ckpt.save(1, {"params": params}, {"params": params})
    ckpt.close()
    return run


def _tasks(n, count=4, depth=3, seed=0):
    return [generate.scrambled_task(seed + s, n, depth).task for s in range(count)]


def test_hash_merges_interchangeable_modules_and_nothing_else():
    task = generate.random_goal_task(3, 6, types={"core": None, "structure": None, "camera": 0},
                                     module_types=["core", "structure", "structure", "camera", "camera", "structure"])
    arrays = st.task_arrays(task)
    p, q = arrays.positions, arrays.rotations
    base = state_hash(arrays, p, q)
    swap = np.array([0, 2, 1, 3, 4, 5])  # modules 1 and 2 are both orientation-free structure
    assert np.array_equal(state_hash(arrays, p[swap], q[swap]), base)
    # two cameras swap cells: equal only when their facings are equal after the swap
    cams = np.array([0, 1, 2, 4, 3, 5])
    same_facing = int(st.facing(arrays, q)[3]) == int(st.facing(arrays, q)[4])
    assert np.array_equal(state_hash(arrays, p[cams], q), state_hash(arrays, p, q)) == same_facing
    assert np.array_equal(state_hash(arrays, p[cams], q[cams]), base)  # camera and its pose move together
    # a structure module and a camera swapping cells is a different configuration
    assert not np.array_equal(state_hash(arrays, p[np.array([0, 3, 2, 1, 4, 5])], q), base)
    moved = p.at[5].set(p[5] + jnp.array([0, 0, 5]))
    assert not np.array_equal(state_hash(arrays, moved, q), base)


def test_beam_1_is_the_greedy_rollout(checkpoint):
    from train.policy import Policy

    tasks = _tasks(4, count=6, depth=4) + _tasks(5, count=0)
    policy = Policy.load(checkpoint)
    greedy = policy.evaluate(tasks)
    out = policy.search(tasks, policy.search_options(width=1))
    np.testing.assert_array_equal(out["solved"], greedy["solved"])
    np.testing.assert_array_equal(out["moves"], greedy["moves"])
    for m in range(len(tasks)):
        np.testing.assert_array_equal(out["actions"][m][: out["moves"][m]], greedy["actions"][m][: greedy["moves"][m]])


def test_the_beam_is_refilled_when_its_preselection_holds_only_duplicates(checkpoint):
    from train.policy import Policy

    # one candidate per slot: the W most likely successors are mostly the same few states, so
    # the preselection alone leaves the beam part empty; refilled, it holds W states at every
    # depth after the first (nodes = 1 + W per further depth), and every plan is legal
    tasks = _tasks(5, count=4, depth=5, seed=100)
    policy = Policy.load(checkpoint)
    w = 8
    full = policy.search(tasks, policy.search_options(max_steps=6, width=w, preselect=1))
    once = policy.search(tasks, policy.search_options(max_steps=6, width=w, preselect=1, refill=False))
    np.testing.assert_array_equal(full["nodes"], 1 + w * (full["moves"] - 1))
    assert np.all(once["nodes"] < 1 + w * (once["moves"] - 1))
    for out in (full, once):
        for m, task in enumerate(tasks):
            actions = [rules.unflatten(task, int(a)) for a in out["actions"][m][: out["moves"][m]]]
            check = rules.check_plan(task, actions)
            assert check.steps == len(actions) and check.solved == bool(out["solved"][m])


@pytest.mark.parametrize("options", [{"beam": 1}, {"beam": 8}, {"beam": 8, "rank": "logp+value"},
                                     {"beam": 8, "rank": "logp+distance"}, {"beam": 8, "temperature": 2.0},
                                     {"samples": 8}])
def test_every_plan_passes_check_plan_and_reports_like_astar(checkpoint, options):
    for task in _tasks(4, count=3, depth=4, seed=20):
        result = planners.plan(task, "policy", checkpoint=checkpoint, **options)
        check = rules.check_plan(task, result.actions)
        assert check.steps == len(result.actions)  # every move legal
        assert result.solved == check.solved and result.status in ("solved", "failed")
        assert result.nodes >= len(result.actions) and result.time_s > 0
        assert 1 <= result.lower_bound <= len(astar(task).actions)
        assert result.plan is None or result.plan.extra["nodes"] == result.nodes


def test_a_solved_policy_plan_is_shortened_unless_the_policy_plans_under_the_arm_mask(checkpoint):
    import dataclasses

    from reconfig.core.successors import MoveModel
    from reconfig.plan.shorten import shorten
    from train.policy import Policy

    policy = Policy.load(checkpoint)
    solved = 0
    for task in _tasks(4, count=4, depth=4, seed=60):
        found = policy.plan(task, width=8, shortened=False)
        plan = policy.plan(task, width=8)
        assert plan.extra["found_moves"] == found.extra["found_moves"] == len(found.actions)
        assert plan.extra["solved"] == found.extra["solved"]
        assert plan.actions == (shorten(MoveModel(task), found.actions) if found.extra["solved"] else found.actions)
        assert rules.check_plan(task, plan.actions).solved == plan.extra["solved"]
        solved += plan.extra["solved"]
    assert solved
    # a detour of one module (two moves the shortening merges) is kept by a policy under the arm mask
    task = _tasks(4, count=1, depth=4, seed=60)[0]
    start = rules.State.of(task)
    detours = [(tuple(a), tuple(b)) for a in np.argwhere(rules.legal_mask(task, start))
               for b in np.argwhere(rules.legal_mask(task, rules.apply(task, start, a))) if b[0] == a[0]]
    detour = next(d for d in detours if len(shorten(MoveModel(task), d)) < 2)
    assert len(policy.shorten(task, detour)) < 2
    armed = dataclasses.replace(policy.config, env=dataclasses.replace(policy.config.env, arm_mask=True))
    assert Policy(policy.run_dir, armed, policy.spec, policy.params).shorten(task, detour) == detour


def test_the_factored_action_form_plans_exactly_like_the_dense_one(checkpoint):
    from envs.mask import MAX_MODULES
    from train.beam import run_search
    from train.policy import loaded

    # above 32 modules Policy.env switches to envs.factored, whose mask has the dense flat
    # (i, j, k, r) layout the beam decodes: forced at N = 4 it must plan move for move alike
    # (the dense program is the one the test above compiled: same policy object, options, shapes)
    policy = loaded(checkpoint)
    assert policy.env(_tasks(MAX_MODULES + 1, count=1, depth=1)).actions == "factored"
    opt = policy.search_options(width=8)
    solved = 0
    for task in _tasks(4, count=3, depth=4, seed=120):
        dense = policy.env([task], opt.max_steps).replace(source=None)
        assert dense.actions == "dense"
        outs = [run_search(env, policy.network(4), policy.params, [task], opt)
                for env in (dense, dense.replace(actions="factored"))]
        for key in ("solved", "moves", "actions", "nodes"):
            np.testing.assert_array_equal(outs[1][key], outs[0][key], err_msg=f"{task.name}: {key}")
        solved += int(outs[0]["solved"][0])
    assert solved


@pytest.mark.parametrize("n", [3, 4, 5])
def test_a_wide_beam_finds_the_optimal_length(checkpoint, n):
    tasks = _tasks(n, count=3, depth=4, seed=40)
    for task in tasks:
        result = planners.plan(task, "policy", checkpoint=checkpoint, beam=256, max_steps=8)
        optimum = astar(task)
        assert optimum.solved and result.solved
        assert len(result.actions) == len(optimum.actions)


def test_more_samples_never_do_worse_than_the_deterministic_slot(checkpoint):
    from train.policy import Policy

    tasks = _tasks(4, count=6, depth=4, seed=60)
    policy = Policy.load(checkpoint)
    one = policy.search(tasks, policy.search_options(samples=1))  # slot 0 only: no noise
    many = policy.search(tasks, policy.search_options(samples=16))
    assert np.all(many["solved"] >= one["solved"])
    assert np.all(many["moves"][one["solved"]] <= one["moves"][one["solved"]])
    assert np.all(many["nodes"] >= one["nodes"])


def test_bad_options_are_errors():
    with pytest.raises(ValueError, match="not both"):
        SearchOptions(width=4, samples=4)
    with pytest.raises(ValueError, match="unknown ranking"):
        SearchOptions(rank="value")
    with pytest.raises(ValueError, match="beam width"):
        SearchOptions(width=0)
    with pytest.raises(ValueError, match="preselect"):
        SearchOptions(width=4, preselect=0)
    assert describe(SearchOptions(width=4, temperature=2, refill=False)) == "beam 4 (T 2, no refill)"


def test_unknown_type_names_are_one_clear_error(checkpoint):
    from reconfig.core.io import FormatError

    task = generate.paper_task(0, 4).task  # the paper's 16 functions: not in the catalogue vocabulary
    with pytest.raises(FormatError, match=r"types \[.*'lidar'.*\] were not seen in training"):
        planners.plan(task, "policy", checkpoint=checkpoint, beam=4)


def test_the_minimal_shipped_copy_plans_like_the_run(checkpoint, tmp_path):
    from experiments.ship_policy import install, minimal_copy

    staging = tmp_path / ".n4.staging"
    minimal_copy(checkpoint, staging)
    install(staging, tmp_path / "n4")
    assert not (tmp_path / "n4" / "checkpoints" / "1" / "state").exists() and not staging.exists()
    task = _tasks(4, count=1, seed=80)[0]
    here = planners.plan(task, "policy", checkpoint=checkpoint, beam=4)
    shipped = planners.plan(task, "policy", checkpoint=tmp_path / "n4", beam=4)
    assert shipped.actions == here.actions


def test_eval_command_runs_the_beam_on_a_suite(checkpoint, tmp_path, capsys):
    import json

    from train_helpers import tiny_suite

    from reconfig.cli import main

    suite = tiny_suite(tmp_path, count=4)
    assert main(["eval", "--checkpoint", str(checkpoint), "--suite", str(suite), "--beam", "4", "--max-steps", "10",
                 "--out", str(tmp_path / "r.json")]) == 0
    out = capsys.readouterr().out
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["search"] == "beam 4" and report["tasks"] == 4 and report["mean_nodes"] >= 1
    assert "policy (beam 4)" in out and "states expanded per task" in out
    pairs = [(m, f) for m, f in zip(report["moves"], report["found_moves"]) if m is not None]
    assert pairs and all(m <= f for m, f in pairs)  # solved plans shortened, never lengthened
    assert report["mean_moves"] == np.mean([m for m, _ in pairs])
    assert report["mean_found_moves"] == np.mean([f for _, f in pairs])
    assert main(["eval", "--checkpoint", str(checkpoint), "--suite", str(suite), "--beam", "2",
                 "--samples", "2"]) == 2


def test_the_cost_ranking_plans_legal_moves(checkpoint):
    from pathlib import Path

    from reconfig.core.io import FormatError

    # the committed 8-module cost-to-go: the catalogue vocabulary, and its encoder takes any N
    cost = Path(__file__).resolve().parents[2] / "experiments" / "cost_to_go" / "n8"
    for task in _tasks(4, count=2, depth=4, seed=90):
        result = planners.plan(task, "policy", checkpoint=checkpoint, beam=8, rank="cost", cost_checkpoint=str(cost))
        check = rules.check_plan(task, result.actions)
        assert check.steps == len(result.actions) and result.solved == check.solved
    with pytest.raises(FormatError, match="needs a cost-to-go run folder"):
        planners.plan(task, "policy", checkpoint=checkpoint, beam=8, rank="logp+cost")


def test_policy_load_names_the_directory_that_is_not_a_run(checkpoint, tmp_path):
    import shutil

    from reconfig.core.io import FormatError
    from train.policy import Policy

    with pytest.raises(FormatError, match=f"{tmp_path / 'gone'}: no such training run directory"):
        Policy.load(tmp_path / "gone")
    run = tmp_path / "run"
    run.mkdir()
    with pytest.raises(FormatError, match=rf"{run}: not a training run directory \(no config.json\)"):
        Policy.load(run)
    shutil.copy(checkpoint / "config.json", run)
    with pytest.raises(FormatError, match=rf"{run}: not a training run directory \(no spec.json\)"):
        Policy.load(run)
    shutil.copy(checkpoint / "spec.json", run)
    with pytest.raises(FormatError, match=f"{run}: no checkpoint saved yet"):
        Policy.load(run)
    policy = Policy.load(checkpoint)
    assert (policy.n_modules, policy.n_rolls) == (4, 1) and policy.network(5) is policy.network(5)
    with pytest.raises(FormatError, match=rf"types \[.*'lidar'.*\] were not seen in training the policy of {checkpoint}"):
        policy.plan(generate.paper_task(0, 4).task)


def test_the_distance_ranking_preselects_by_the_goal_distance_of_every_legal_move(checkpoint):
    from train.policy import Policy

    # one depth, a weight that makes the distance decide: the kept path (slot 0) is a legal move of
    # least goal distance, whatever the policy's few most likely moves are
    tasks = _tasks(8, count=8, depth=6, seed=300)
    policy = Policy.load(checkpoint)
    out = policy.search(tasks, policy.search_options(max_steps=1, width=2, preselect=1, rank="logp+distance",
                                                     value_weight=1000.0))
    for m, task in enumerate(tasks):
        state = rules.State.of(task)
        best = min(rules.distance(task, rules.apply(task, state, rules.unflatten(task, int(a))))
                   for a in np.flatnonzero(rules.legal_mask(task, state).reshape(-1)))
        taken = rules.apply(task, state, rules.unflatten(task, int(out["actions"][m][0])))
        assert rules.distance(task, taken) == best, task.name
