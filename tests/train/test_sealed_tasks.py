"""experiments/sealed_tasks.py: which goal cells a start seals, checked against the rules' moves."""

import sys
from pathlib import Path

import numpy as np

from reconfig.core import rules
from reconfig.core.task import parse_task

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "experiments"))

RING = [(2, 0, 0), (1, 1, 0), (1, -1, 0), (1, 0, 1), (1, 0, -1)]  # (1, 0, 0)'s sides but the core's
LINKS = [(0, 1, 0), (2, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]  # join the ring to the core
SPARE = (0, 2, 0)  # the module the goal moves


def _task(goal_cell):
    """12 modules around the empty cell (1, 0, 0); the goal moves the one at ``SPARE`` to ``goal_cell``."""
    cells = [(0, 0, 0), *RING, *LINKS, SPARE]
    goal = [c if c != SPARE else goal_cell for c in cells]
    modules = [{"type": "core" if m == 0 else "structure", "pos": list(c), "pose": [0, 1, 2, 3, 4, 5]}
               for m, c in enumerate(cells)]
    return parse_task({
        "format": "reconfig-task/1", "name": "sealed", "bounds": 4, "roll_actions": False,
        "types": {"core": None, "structure": None}, "modules": modules,
        "goal": [{"type": "core" if m == 0 else "structure", "pos": list(c)} for m, c in enumerate(goal)],
    })


def test_an_empty_goal_cell_with_all_six_sides_taken_is_sealed_and_only_its_sides_can_move_in():
    import sealed_tasks

    task = _task((1, 0, 0))
    assert sealed_tasks.sealed_goal_cells(task) == [(1, 0, 0)]
    state = rules.State.of(task)
    legal = np.argwhere(rules.legal_mask(task, state))
    assert len(legal) > 0
    movers = {int(i) for i, j, k, _r in legal if tuple(int(v) for v in rules.target_cell(state, j, k)) == (1, 0, 0)}
    sides = {m for m, c in enumerate(map(tuple, task.positions.tolist())) if c in RING}
    assert movers <= sides  # R7: a module from elsewhere finds no free side to enter by


def test_a_goal_cell_with_a_free_side_or_already_filled_is_not_sealed():
    import sealed_tasks

    assert sealed_tasks.sealed_goal_cells(_task((0, 1, 1))) == []  # (0, 1, 1) has free sides
    assert sealed_tasks.sealed_goal_cells(_task(SPARE)) == []  # every goal cell is occupied


def test_end_games_seal_a_goal_cell_with_placed_sides_and_their_reference_plans_solve_them():
    import sealed_tasks

    made = [e for e in (sealed_tasks.endgame_task(seed, 32, 4 * (seed % 2), 6) for seed in range(1, 13))
            if e is not None]
    assert made
    for entry in made:
        task = entry.task
        cell = sealed_tasks.sealed_goal_cells(task)[0]
        assert rules.check_plan(task, entry.reference_plan).solved
        assert entry.scramble_depth == len(entry.reference_plan) >= 3
        state = rules.State.of(task)
        if entry.scramble_depth == 3:  # right after the construction every side is placed
            placed = {tuple(task.goal[g].pos) for g in range(len(task.goal)) if rules.entry_satisfied(task, state, g)}
            assert all(sealed_tasks._add(cell, d) in placed | {(0, 0, 0)} for d in sealed_tasks.FACES)
