"""Planners at large bounds and large N: memory bounded by the structure, plans that check."""

from __future__ import annotations

import tracemalloc

import pytest

from reconfig import generate, planners, rules


@pytest.mark.parametrize("planner", ["astar", "wastar", "greedy"])
def test_huge_bounds_plan_in_small_memory(planner):
    """A 2-module one-move task with bounds 200 (a box of 401**3 cells) plans in a few MB."""
    task = generate.scrambled_task(0, 2, 1, bounds=200).task
    tracemalloc.start()
    try:
        result = planners.plan(task, planner)
        _current, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert result.solved and rules.check_plan(task, result.actions).ok
    assert peak < 5 * 2**20, f"{planner} peaked at {peak / 2**20:.1f} MiB"


def test_large_suites_are_regenerated_not_edited():
    """The first task of each part of heldout-n32 is what ``suite make-all`` generates."""
    from reconfig.commands.suite import MIXED_SUITES
    from reconfig.task import load_suite

    n, bounds, parts = MIXED_SUITES["heldout-n32"]
    _name, entries = load_suite("experiments/suites/heldout-n32.json")
    assert len(entries) == sum(part[1] for part in parts)
    first = 0
    for kind, count, seed, depth in parts:
        made = generate.make_suite(kind, n, 1, seed, depth=depth, bounds=bounds)[0]
        assert made.task.to_dict() == entries[first].task.to_dict()
        assert made.reference_plan == entries[first].reference_plan
        first += count
