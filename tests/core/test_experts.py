"""Expert datasets: built from planners or the reversed walks, saved as NPZ, read back, replayed."""

from __future__ import annotations

import numpy as np
import pytest

from reconfig.cli import main
from reconfig.commands.experts import build_experts
from reconfig.core import generate, rules
from reconfig.core.experts import load_experts, save_experts
from reconfig.core.io import FormatError
from reconfig.core.task import save_suite


@pytest.fixture(scope="module")
def entries():
    return generate.make_suite("scramble", 6, 4, seed=0, depth=6)


def _replay_matches(data, entries):
    a = data.arrays
    for t, entry in enumerate(entries):
        lo, n = int(a["offsets"][t]), int(a["lengths"][t])
        state = rules.State.of(entry.task)
        for s in range(lo, lo + n):
            assert a["task_index"][s] == t and a["step"][s] == s - lo
            np.testing.assert_array_equal(a["positions"][s], state.positions)
            np.testing.assert_array_equal(a["rotations"][s], state.rotations)
            state = rules.apply(entry.task, state, rules.unflatten(entry.task, int(a["action"][s])))
        assert rules.solved(entry.task, state)


@pytest.mark.parametrize("source", ["astar", "wastar", "greedy", "reversed_walk"])
def test_experts_round_trip_and_replay_to_the_goal(source, entries, tmp_path):
    data = build_experts("mini", entries, source)
    path = tmp_path / f"{source}.npz"
    save_experts(data, path)
    loaded = load_experts(path)
    assert loaded.source == source and loaded.suite == "mini" and loaded.n_tasks == len(entries)
    assert set(loaded.arrays) == set(data.arrays)
    for k, v in data.arrays.items():
        np.testing.assert_array_equal(loaded.arrays[k], v)
    _replay_matches(loaded, entries)
    a = loaded.arrays
    assert a["solved"].all() and a["lengths"].sum() == loaded.n_steps
    np.testing.assert_array_equal(a["reference_lengths"], [len(e.reference_plan) for e in entries])
    for t, entry in enumerate(entries):
        rebuilt = loaded.task(t)
        np.testing.assert_array_equal(rebuilt.positions, entry.task.positions)
        assert rebuilt.goal == entry.task.goal and rebuilt.module_types == entry.task.module_types
        assert rules.check_plan(rebuilt, loaded.actions(t)).ok
    index, positions, rotations, steps, actions = loaded.pairs()
    assert positions.shape == (loaded.n_steps, 6, 3) and actions.shape == (loaded.n_steps,)


def test_optimal_experts_are_never_longer_than_the_reversed_walks(entries):
    optimal = build_experts("mini", entries, "astar").arrays["lengths"]
    walks = build_experts("mini", entries, "reversed_walk").arrays["lengths"]
    assert (optimal <= walks).all() and optimal.sum() < walks.sum()


def test_unsolved_tasks_are_marked_and_have_no_steps(entries):
    data = build_experts("mini", entries, "astar", {"node_budget": 1})
    a = data.arrays
    assert not a["solved"].all()
    assert (a["lengths"][~a["solved"]] == 0).all()
    assert data.n_steps == a["lengths"].sum()


def test_reversed_walk_needs_reference_plans_and_files_are_checked(tmp_path):
    entries = generate.make_suite("independent", 5, 2, seed=0)
    with pytest.raises(FormatError, match="no reference_plan"):
        build_experts("x", entries, "reversed_walk")
    bad = tmp_path / "bad.npz"
    np.savez(bad, format=np.array("something-else/1"))
    with pytest.raises(FormatError, match="format"):
        load_experts(bad)


def test_experts_command_writes_the_file_and_compares_lengths(entries, tmp_path, capsys):
    suite = tmp_path / "suite.json"
    save_suite("mini", entries, suite)
    out = tmp_path / "e.npz"
    assert main(["experts", str(suite), "--source", "astar", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"wrote {out}: 4 tasks, 4 solved" in text and "vs walk" in text
    assert load_experts(out).n_tasks == 4
    assert main(["experts", str(suite), "--source", "reversed_walk", "--weight", "2", "--out", str(out)]) == 2
