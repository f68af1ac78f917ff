"""Task generators: seeds are explicit, scrambles are solved by their reversed walk."""

import numpy as np
import pytest

from reconfig.core import generate, rules
from reconfig.core.task import parse_task


@pytest.mark.parametrize("roll_actions", [False, True])
def test_scramble_reference_plan_solves_within_depth(roll_actions):
    for seed in range(6):
        entry = generate.scrambled_task(seed, 8, 7, roll_actions=roll_actions)
        result = rules.check_plan(entry.task, entry.reference_plan)
        assert result.ok, result.message
        assert len(entry.reference_plan) <= 7
        assert rules.distance(entry.task, rules.State.of(entry.task)) > 0


def test_seeds_are_reproducible_and_differ():
    a = generate.scrambled_task(3, 10, 8).task.to_dict()
    b = generate.scrambled_task(3, 10, 8).task.to_dict()
    c = generate.scrambled_task(4, 10, 8).task.to_dict()
    assert a == b and a != c


def test_paper_case_has_sixteen_functions():
    task = generate.paper_task(0, 20).task
    assert task.n_modules == 16 and len(set(task.module_types)) == 16
    parse_task(task.to_dict())


def test_independent_task_is_well_formed_and_keeps_types():
    for seed in range(5):
        task = generate.independent_task(seed, 9).task
        assert sorted(task.module_types) == sorted(g.type for g in task.goal)
        assert task.goal[0].pos == (0, 0, 0)


def test_polycube_connected_within_bounds():
    cells = generate.random_polycube(np.random.default_rng(0), 30, 2)
    assert len({tuple(c) for c in cells}) == 30 and np.abs(cells).max() <= 2
    with pytest.raises(ValueError):
        generate.random_polycube(np.random.default_rng(0), 30, 1)


def test_committed_suites_are_regenerated_not_edited(tmp_path):
    from pathlib import Path

    from reconfig.commands.suite import STANDARD_SUITES, write_suite

    name = "heldout-n8"
    write_suite(name, tmp_path / "s.json", **STANDARD_SUITES[name])
    committed = Path(__file__).parents[2] / "experiments" / "suites" / f"{name}.json"
    assert committed.read_text() == (tmp_path / "s.json").read_text()
