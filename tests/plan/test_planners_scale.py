"""Planners at large bounds and large N: memory bounded by the structure, plans that check."""

from __future__ import annotations

import tracemalloc

import pytest

from reconfig.commands import planners
from reconfig.core import generate, rules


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
    from reconfig.core.task import load_suite

    n, bounds, parts = MIXED_SUITES["heldout-n32"]
    _name, entries = load_suite("experiments/suites/heldout-n32.json")
    assert len(entries) == sum(part[1] for part in parts)
    first = 0
    for kind, count, seed, depth in parts:
        made = generate.make_suite(kind, n, 1, seed, depth=depth, bounds=bounds)[0]
        assert made.task.to_dict() == entries[first].task.to_dict()
        assert made.reference_plan == entries[first].reference_plan
        first += count


def test_greedy_plans_check_at_64_modules():
    """Greedy solves a scramble and an independent pair of heldout-n64 with legal plans."""
    from reconfig.core.task import load_suite

    entries = load_suite("experiments/suites/heldout-n64.json")[1]
    for entry in (entries[0], entries[15]):
        result = planners.plan(entry.task, "greedy", time_budget=60)
        assert result.solved and rules.check_plan(entry.task, result.actions).ok
        assert len(result.actions) >= result.lower_bound


def test_greedy_plans_check_on_a_generated_64_module_pair():
    """A freshly generated independent 64-module pair (not a suite task): solved, legal, and
    never below the assignment bound it reports."""
    task = generate.independent_task(7, 64, bounds=12).task
    result = planners.plan(task, "greedy", time_budget=60)
    assert result.solved and rules.check_plan(task, result.actions).ok
    assert result.lower_bound >= 50 and len(result.actions) >= result.lower_bound


@pytest.mark.parametrize("roll", [False, True])
def test_greedy_candidate_filter_keeps_every_lowering_move(roll):
    """Every successor that lowers the assignment bound is among the moves greedy generates."""
    from reconfig.core.successors import MoveModel
    from reconfig.plan.greedy import _Greedy

    for seed in range(3):
        entry = generate.scrambled_task(seed, 10, 6, bounds=4, roll_actions=roll)
        run = _Greedy(entry.task, 3, 300, 0, 3, None, None, 32, 64)
        model, h = run.model, run.h
        cells, rots = model.start()
        for action in entry.reference_plan:
            key = model.key(cells, rots)
            value = h.value(key)
            lowering = set()
            for a, cell, rot in model.successors(cells, rots):
                new_key = MoveModel.replace_element(key, model.element(a[0], cells[a[0]], rots[a[0]]),
                                                    model.element(a[0], cell, rot))
                if h.value(new_key) < value:
                    lowering.add(a)
            kept = {a for a, _c, _r in model.successors(cells, rots, run._may_lower(cells))}
            assert lowering <= kept
            cells, rots = model.apply(cells, rots, action)
