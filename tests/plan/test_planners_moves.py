"""The fast move generator and the heuristics against the NumPy rules (reconfig.core.rules)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from reconfig.core import generate, lattice, rules
from reconfig.core.successors import MoveModel, articulation_points
from reconfig.plan.search import Assignment, Misplaced


def _states(task, steps, seed):
    """The start and ``steps`` states of a random legal walk from it."""
    rng = np.random.default_rng(seed)
    state = rules.State.of(task)
    out = [state]
    for _ in range(steps):
        legal = np.argwhere(rules.legal_mask(task, state))
        state = rules.apply(task, state, legal[rng.integers(len(legal))])
        out.append(state)
    return out


def _coded(model, state):
    return tuple(model.encode(p) for p in state.positions), tuple(int(q) for q in state.rotations)


def _identity(task, state):
    """Merged identity written independently of MoveModel.key: (type, cell, facing) per module."""
    return frozenset(
        (task.module_types[m], tuple(int(x) for x in state.positions[m]), rules.facing(task, state, m))
        for m in range(1, task.n_modules)
    )


CASES = [(seed, n, roll, bounds) for seed, (n, roll, bounds) in enumerate(
    itertools.product((3, 5, 8), (False, True), (1, 8)))]


@pytest.mark.parametrize("seed,n,roll,bounds", CASES)
def test_legal_actions_equal_rules_legal_mask(seed, n, roll, bounds):
    entry = generate.scrambled_task(seed, n, 4, roll_actions=roll, bounds=bounds)
    model = MoveModel(entry.task)
    for state in _states(entry.task, 6, seed):
        mask = rules.legal_mask(entry.task, state)
        mine = np.zeros_like(mask)
        for action in model.legal_actions(*_coded(model, state)):
            assert not mine[action], f"{action} generated twice"
            mine[action] = True
        np.testing.assert_array_equal(mine, mask)


@pytest.mark.parametrize("seed,n,roll,bounds", CASES[::2])
def test_successors_reach_every_merged_successor_once(seed, n, roll, bounds):
    task = generate.scrambled_task(seed, n, 4, roll_actions=roll, bounds=bounds).task
    model = MoveModel(task)
    for state in _states(task, 3, seed):
        cells, rots = _coded(model, state)
        expected = {_identity(task, rules.apply(task, state, a)) for a in np.argwhere(rules.legal_mask(task, state))}
        got = []
        for action, cell, rot in model.successors(cells, rots):
            after = rules.apply(task, state, action)  # raises if the action is illegal
            assert model.encode(after.positions[action[0]]) == cell and after.rotations[action[0]] == rot
            assert model.apply(cells, rots, action) == _coded(model, after)
            got.append(_identity(task, after))
        assert len(got) == len(set(got)) and set(got) == expected


def test_key_merges_exactly_the_interchangeable_modules():
    task = generate.random_goal_task(0, 6, module_types=["core", "battery", "battery", "camera", "camera", "solar"])
    model = MoveModel(task)
    cells, rots = model.start()
    swapped = list(cells)
    swapped[1], swapped[2] = cells[2], cells[1]  # two batteries: the same identity
    assert model.key(tuple(swapped), rots) == model.key(cells, rots)
    turned = list(rots)
    turned[3] = int(lattice.ROLL[lattice.FACE_DIRECTION[rots[3], 0], 1, rots[3]])  # roll about the lens axis
    assert model.facing(3, turned[3]) == model.facing(3, rots[3])
    assert model.key(cells, tuple(turned)) == model.key(cells, rots)
    turned[3] = int(lattice.ROLL[lattice.FACE_DIRECTION[rots[3], 4], 1, rots[3]])  # the lens turns away
    assert model.key(cells, tuple(turned)) != model.key(cells, rots)
    moved = list(cells)
    moved[1], moved[3] = cells[3], cells[1]  # battery and camera trade cells: different
    assert model.key(tuple(moved), rots) != model.key(cells, rots)


def test_articulation_points_of_a_path_and_a_cycle():
    assert articulation_points([[1], [0, 2], [1, 3], [2]]) == {1, 2}
    assert articulation_points([[1, 3], [0, 2], [1, 3], [2, 0]]) == set()
    assert articulation_points([[1, 2, 3], [0], [0], [0]]) == {0}


@pytest.mark.parametrize("roll", [False, True])
def test_heuristics_are_admissible_consistent_and_zero_only_when_solved(roll):
    for seed in range(4):
        entry = generate.scrambled_task(seed, 7, 8, roll_actions=roll, facing_prob=1.0)
        task = entry.task
        model = MoveModel(task)
        misplaced, assignment = Misplaced(model), Assignment(model)
        # Along the reversed walk the remaining length bounds both heuristics from above.
        state = rules.State.of(task)
        plan = entry.reference_plan
        for s in range(len(plan) + 1):
            cells, rots = _coded(model, state)
            key = model.key(cells, rots)
            h1, h2 = misplaced.value(key), assignment.value(key)
            assert h1 == rules.distance(task, state)
            assert h1 <= h2 <= len(plan) - s
            assert (h2 == 0) == rules.solved(task, state)
            for action, cell, rot in model.successors(cells, rots):
                i = action[0]
                old, new = model.element(i, cells[i], rots[i]), model.element(i, cell, rot)
                child = MoveModel.replace_element(key, old, new)
                assert assignment.child_value(key, h2, old, new) == assignment.value(child)
                assert abs(assignment.value(child) - h2) <= 1  # consistent: one move, one unit
            if s < len(plan):
                state = rules.apply(task, state, plan[s])


def test_assignment_beats_misplaced_when_facings_are_wrong():
    """A camera on its own goal cell with the wrong facing: one entry unmet, but it must leave and
    come back (or trade places with the other camera), two moves either way."""
    task = generate.random_goal_task(3, 4, roll_actions=True, module_types=["core", "camera", "camera", "battery"],
                                     facing_prob=1.0)
    model = MoveModel(task)
    cells, rots = model.start()
    lens = task.types["camera"]
    # Turn camera 1 so its lens points elsewhere, keeping its cell: it sits on its own entry, wrongly.
    wrong = next(q for q in range(24) if lattice.FACE_DIRECTION[q, lens] != task.goal[1].facing
                 and lattice.FACE_DIRECTION[q, lens] != task.goal[2].facing)
    rots = rots[:1] + (wrong,) + rots[2:]
    key = model.key(cells, rots)
    assert Misplaced(model).value(key) == 1
    assert Assignment(model).value(key) == 2


@pytest.mark.parametrize("seed,n,roll,bounds", CASES[::3])
def test_action_to_finds_a_legal_action_exactly_when_one_reaches_the_cell_and_rotation(seed, n, roll, bounds):
    task = generate.scrambled_task(seed, n, 4, roll_actions=roll, bounds=bounds).task
    model = MoveModel(task)
    for state in _states(task, 4, seed):
        cells, rots = _coded(model, state)
        legal = rules.legal_mask(task, state)
        reach = {}
        for action in np.argwhere(legal):
            after = rules.apply(task, state, action)
            i = int(action[0])
            reach.setdefault((i, model.encode(after.positions[i]), int(after.rotations[i])), True)
        tried = set(reach) | {(i, t, q) for i in range(n) for t in model.neighbours[cells[-1]] for q in (rots[i], 0)}
        for i, t, q in tried:
            action = model.action_to(cells, rots, i, t, q)
            assert (action is not None) == ((i, t, q) in reach), (i, t, q)
            if action is not None:
                assert legal[action]
                assert model.apply(cells, rots, action)[0][i] == t and model.apply(cells, rots, action)[1][i] == q


def test_immovable_modules_match_networkx_on_random_states_cached_or_not():
    """R1, R5 (cut vertices, oracle: networkx) and R6 (enclosed), asked twice per state (memo)."""
    import networkx as nx

    for seed in range(3):
        task = generate.independent_task(seed, 24, bounds=4).task
        model = MoveModel(task)
        for state in _states(task, 4, seed):
            cells = _coded(model, state)[0]
            at = {c: m for m, c in enumerate(cells)}
            graph = nx.Graph([(m, at[n]) for m, c in enumerate(cells) for n in model.neighbours[c] if n in at])
            enclosed = {m for m, c in enumerate(cells) if all(n in at for n in model.neighbours[c])}
            expected = set(nx.articulation_points(graph)) | enclosed | {0}
            assert model.immovable(cells) == expected
            assert model.immovable(list(cells)) == expected  # the memo, asked with another sequence type
