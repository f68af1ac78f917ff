"""Search planners: optimality against an independent breadth-first search, plans checked by the
NumPy rules, scramble bounds, budgets, and the registry."""

from __future__ import annotations

import numpy as np
import pytest

from reconfig.commands import planners
from reconfig.core import generate, rules
from reconfig.core.io import FormatError
from reconfig.core.task import parse_task
from reconfig.plan.search import astar


def _identity(task, state):
    return frozenset(
        (task.module_types[m], tuple(int(x) for x in state.positions[m]), rules.facing(task, state, m))
        for m in range(1, task.n_modules)
    )


def bfs_length(task) -> int:
    """Optimal plan length by plain breadth-first search over rules.legal_mask (no heuristics)."""
    state = rules.State.of(task)
    if rules.solved(task, state):
        return 0
    seen = {_identity(task, state)}
    frontier = [state]
    depth = 0
    while frontier:
        depth += 1
        following = []
        for state in frontier:
            for action in np.argwhere(rules.legal_mask(task, state)):
                i, j, k, r = (int(x) for x in action)
                positions, rotations = state.positions.copy(), state.rotations.copy()
                positions[i] = rules.target_cell(state, j, k)
                rotations[i] = generate.lattice.ROLL[rules.docking_direction(state, j, k), r, state.rotations[i]]
                child = rules.State(positions, rotations)
                ident = _identity(task, child)
                if ident in seen:
                    continue
                if rules.solved(task, child):
                    return depth
                seen.add(ident)
                following.append(child)
        frontier = following
    raise AssertionError("no plan exists")


def line_task(types, goal_types):
    """Modules on a line along +x from the base, whose goal is the same line with other types."""
    return parse_task({
        "format": "reconfig-task/1", "name": "line-" + "-".join(types[1:]), "bounds": 4,
        "types": {"core": None, "battery": None, "structure": None},
        "modules": [{"type": t, "pos": [x, 0, 0]} for x, t in enumerate(types)],
        "goal": [{"type": t, "pos": [x, 0, 0]} for x, t in enumerate(goal_types)],
    })


BFS_CASES = [
    generate.scrambled_task(seed, n, depth, bounds=2).task
    for seed, n, depth in [(0, 6, 4), (1, 4, 4), (5, 5, 5), (8, 5, 4), (9, 4, 4)]
] + [
    generate.scrambled_task(7, 4, 4, bounds=2, roll_actions=True, facing_prob=1.0).task,
    generate.independent_task(8, 4, bounds=2).task,
    # Swapping the order of a line takes detours: optimal 4 and 6 moves for 2 unmet entries.
    line_task(["core", "battery", "structure"], ["core", "structure", "battery"]),
    line_task(["core", "battery", "structure", "structure"], ["core", "structure", "structure", "battery"]),
]


@pytest.mark.parametrize("task", BFS_CASES, ids=lambda t: t.name)
def test_astar_length_is_optimal_against_breadth_first_search(task):
    optimal = bfs_length(task)
    for heuristic in ("misplaced", "assignment"):
        result = astar(task, heuristic=heuristic)
        assert result.solved and result.bound == 1.0
        assert len(result.actions) == optimal == result.lower_bound
        assert rules.check_plan(task, result.actions).ok
    weighted = astar(task, weight=2.0)
    assert weighted.solved and len(weighted.actions) <= 2.0 * optimal
    assert weighted.lower_bound <= optimal
    greedy = planners.plan(task, "greedy")
    assert greedy.lower_bound <= optimal
    if task.name.startswith("line"):  # improving needs more than the lookahead: greedy may fail, and say so
        assert greedy.solved or (greedy.status == "stuck" and greedy.plan is None)
    else:
        assert greedy.solved
    if greedy.solved:
        assert len(greedy.actions) >= optimal and rules.check_plan(task, greedy.actions).ok


def _scrambles():
    return [generate.scrambled_task(seed, n, depth) for seed, (n, depth) in
            enumerate([(6, 4), (8, 8), (10, 6), (12, 12), (16, 10)])] + [
        generate.scrambled_task(5, 8, 8, roll_actions=True),
        generate.paper_task(6, 12),
        generate.independent_task(7, 8),
    ]


@pytest.fixture(scope="module")
def scrambles():
    return _scrambles()


@pytest.mark.parametrize("name", ["astar", "wastar", "greedy"])
def test_every_plan_passes_the_rules_check_and_scrambles_stay_within_their_depth(name, scrambles):
    for entry in scrambles:
        result = planners.plan(entry.task, name, time_budget=30.0)
        assert result.solved, result.message
        check = rules.check_plan(entry.task, result.plan.actions)
        assert check.ok, check.message
        assert result.plan.planner == name and result.plan.extra["nodes"] == result.nodes
        if entry.scramble_depth is not None and name == "astar":
            assert len(result.actions) <= entry.scramble_depth
            assert len(result.actions) <= len(entry.reference_plan)


def test_astar_on_a_hard_task_stops_at_its_node_budget_and_says_so():
    task = generate.independent_task(0, 12).task  # A* needs about 180 expansions
    result = astar(task, node_budget=20)
    assert result.status == "node_budget" and not result.solved and result.plan is None
    assert result.nodes == 20
    assert "gave up after 20 nodes (node budget)" in result.message
    solved = astar(task)
    assert solved.solved and solved.nodes > 20
    assert result.lower_bound <= len(solved.actions)


def test_astar_stops_at_its_time_budget():
    task = generate.independent_task(0, 24).task  # A* gives up on this one after 3000 nodes
    result = astar(task, time_budget=0.2)
    assert result.status == "time_budget" and result.time_s < 2.0
    assert "time budget" in result.message


def test_greedy_reports_failure_honestly_at_its_move_budget():
    entry = generate.scrambled_task(1, 10, 10)
    result = planners.plan(entry.task, "greedy", move_budget=2)
    assert result.status == "move_budget" and result.plan is None
    assert len(result.actions) <= 2 and not rules.check_plan(entry.task, result.actions).solved


def test_solved_start_gives_the_empty_plan():
    task = generate.random_goal_task(0, 6)
    for name in ("astar", "wastar", "greedy"):
        result = planners.plan(task, name)
        assert result.solved and result.actions == () and result.nodes == 0


def test_registry_rejects_unknown_planners_and_options():
    task = generate.scrambled_task(0, 5, 3).task
    with pytest.raises(ValueError, match="unknown planner"):
        planners.plan(task, "dijkstra")
    with pytest.raises(ValueError, match="does not take weight"):
        planners.plan(task, "astar", weight=3)
    with pytest.raises(ValueError, match="weight must be >= 1"):
        planners.plan(task, "wastar", weight=0.5)
    with pytest.raises(FormatError, match="no shipped policy for 5 modules.*--checkpoint DIR"):
        planners.plan(task, "policy")  # no --checkpoint and no shipped policy for this N
    assert set(planners.PLANNERS) == {"astar", "wastar", "greedy", "policy"}
