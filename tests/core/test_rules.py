"""The NumPy reference of R1..R8: one hand-made case per rule, and properties on random states."""

import numpy as np
import pytest

from reconfig.core import generate, lattice, rules
from reconfig.core.task import GoalEntry, Task


def make_task(cells, bounds=3, roll_actions=False):
    cells = [tuple(c) for c in cells]
    n = len(cells)
    types = {"core": None, "structure": None}
    mtypes = ("core",) + ("structure",) * (n - 1)
    goal = tuple(GoalEntry(t, c) for t, c in zip(mtypes, cells))
    return Task("hand", bounds, roll_actions, types, mtypes, np.array(cells), np.zeros(n, dtype=np.int64), goal)


L_SHAPE = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]
SQUARE = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (1, 1, 0)]
LINE = [(0, 0, 0), (1, 0, 0), (2, 0, 0)]
# A cell X = (0, 0, 2) with all six neighbours occupied, held together by a ring so that X is not a
# cut cell; module 14 is a free leaf.
CAGE = [(0, 0, 0), (0, 0, 1), (0, 0, 2), (1, 0, 2), (-1, 0, 2), (0, 1, 2), (0, -1, 2), (1, 1, 2),
        (-1, 1, 2), (1, -1, 2), (-1, -1, 2), (0, 0, 3), (1, 0, 3), (1, 0, 1), (0, -1, 0)]
HOLLOW_CAGE = CAGE[:2] + CAGE[3:]  # X is empty, module 13 (was 14) is the leaf


# (cells, bounds, roll_actions, action that breaks exactly the rule, a legal action next to it)
RULE_CASES = {
    "R1": (L_SHAPE, 3, False, (0, 1, 0, 0), (2, 1, 0, 0)),
    "R2": (L_SHAPE, 3, False, (2, 2, 0, 0), (2, 1, 1, 0)),
    "R3": (L_SHAPE, 1, False, (2, 1, 0, 0), (2, 1, 1, 0)),
    "R4": (SQUARE, 3, False, (3, 0, 0, 0), (3, 1, 0, 0)),
    "R5": (LINE, 3, False, (1, 0, 1, 0), (2, 0, 1, 0)),
    "R6": (CAGE, 3, False, (2, 0, 1, 0), (14, 0, 1, 0)),
    "R7": (HOLLOW_CAGE, 3, False, (13, 1, 4, 0), (13, 0, 1, 0)),
    "R8": (L_SHAPE, 3, False, (2, 1, 1, 1), (2, 1, 1, 0)),
}


@pytest.mark.parametrize("rule", sorted(RULE_CASES))
def test_hand_made_case_breaks_exactly_its_rule(rule):
    cells, bounds, roll, bad, good = RULE_CASES[rule]
    task = make_task(cells, bounds, roll)
    state = rules.State.of(task)
    assert rules.broken_rule(task, state, bad) == rule
    assert rules.broken_rule(task, state, good) is None
    mask = rules.legal_mask(task, state)
    assert not mask[bad[:3]].any() if rule != "R8" else mask[bad[:3]].all()
    assert mask[good]
    # Exactly this rule: relaxing the condition it tests makes the action legal.
    if rule == "R3":
        assert rules.broken_rule(make_task(cells, bounds + 1, roll), state, bad) is None
    if rule == "R8":
        assert rules.broken_rule(make_task(cells, bounds, True), state, bad) is None


def test_r8_with_rolls_range():
    task = make_task(L_SHAPE, roll_actions=True)
    state = rules.State.of(task)
    assert rules.broken_rule(task, state, (2, 1, 1, 3)) is None
    assert rules.broken_rule(task, state, (2, 1, 1, 4)) == "R8"
    assert rules.broken_rule(task, state, (2, 1, 1, -1)) == "R8"


def test_target_cell_uses_the_rotation_of_j():
    task = make_task(L_SHAPE)
    rot = lattice.rotation_index(lattice.roll_matrix(4, 1))  # +x of module 1 now points to +y
    state = rules.State(task.positions, np.array([0, rot, 0]))
    assert rules.target_cell(state, 1, 0).tolist() == [1, 1, 0]


def test_roll_changes_pose_about_docking_axis():
    task = make_task(L_SHAPE, roll_actions=True)
    state = rules.State.of(task)
    after = rules.apply(task, state, (2, 1, 4, 1))  # dock on +z of module 1, quarter turn about +z
    assert after.positions[2].tolist() == [1, 0, 1]
    assert np.array_equal(lattice.ROTATIONS[after.rotations[2]], lattice.roll_matrix(4, 1))


def test_apply_rejects_illegal_with_rule():
    task = make_task(LINE)
    with pytest.raises(ValueError, match="R5"):
        rules.apply(task, rules.State.of(task), (1, 0, 1, 0))


def test_check_plan_names_first_bad_step():
    task = make_task(LINE)
    result = rules.check_plan(task, [(2, 0, 1, 0), (1, 0, 1, 0)])
    assert not result.ok and result.bad_step == 1 and result.rule == "R4"
    assert result.message.startswith("step 1: action [1, 0, 1, 0] breaks R4")


def random_states(count, seed, roll_actions, sizes=range(3, 13)):
    """Random (task, state) pairs: random typed goals scrambled by random walks."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        n = int(rng.choice(list(sizes)))
        task = generate.random_goal_task(int(rng.integers(1 << 30)), n, bounds=3, roll_actions=roll_actions)
        state, _ = generate.random_walk(task, int(rng.integers(0, 12)), rng)
        out.append((task.with_state(state.positions, state.rotations), state))
    return out


def connected(cells):
    cells = {tuple(c) for c in cells}
    start = next(iter(cells))
    seen, stack = {start}, [start]
    while stack:
        for nb in lattice.neighbours(stack.pop()):
            c = tuple(int(x) for x in nb)
            if c in cells and c not in seen:
                seen.add(c)
                stack.append(c)
    return len(seen) == len(cells)


@pytest.mark.parametrize("roll_actions", [False, True])
def test_mask_equals_per_action_rule_check(roll_actions):
    for task, state in random_states(12, seed=1 + roll_actions, roll_actions=roll_actions, sizes=range(3, 8)):
        mask = rules.legal_mask(task, state)
        n, _, _, r = mask.shape
        assert r == lattice.n_rolls(roll_actions)
        for action in np.ndindex(*mask.shape):
            assert mask[action] == (rules.broken_rule(task, state, action) is None), action


@pytest.mark.parametrize("roll_actions", [False, True])
def test_legal_moves_keep_invariants_and_are_reversible(roll_actions):
    for task, state in random_states(25, seed=11 + roll_actions, roll_actions=roll_actions):
        legal = np.argwhere(rules.legal_mask(task, state))
        rng = np.random.default_rng(len(legal))
        for action in legal[rng.permutation(len(legal))[:15]]:
            after = rules.apply(task, state, action)
            cells = [tuple(p) for p in after.positions]
            assert len(set(cells)) == len(cells), "overlap"
            assert connected(cells), "disconnected"
            assert np.abs(after.positions).max() <= task.bounds
            assert after.positions[0].tolist() == [0, 0, 0] and after.rotations[0] == state.rotations[0]
            i = int(action[0])
            # Moving the same module back is legal (DESIGN "Moves").
            back = [a for a in np.argwhere(rules.legal_mask(task, after))
                    if a[0] == i and np.array_equal(rules.target_cell(after, a[1], a[2]), state.positions[i])]
            assert back, f"no legal move of {i} back to {state.positions[i]}"
            inverse = rules.inverse_action(task, state, action)
            if inverse is not None:
                restored = rules.apply(task, after, inverse)
                assert np.array_equal(restored.positions, state.positions)
                assert np.array_equal(restored.rotations, state.rotations)
            else:
                assert roll_actions  # without rolls an exact inverse always exists


def test_distance_merges_interchangeable_modules():
    task = generate.random_goal_task(4, 8, module_types=["core"] + ["battery"] * 7)
    state = rules.State.of(task)
    assert rules.distance(task, state) == 0
    swapped = state.positions.copy()
    swapped[[1, 2]] = swapped[[2, 1]]
    assert rules.distance(task, rules.State(swapped, state.rotations)) == 0


def test_one_move_changes_distance_by_at_most_one():
    for task, state in random_states(20, seed=5, roll_actions=True):
        d = rules.distance(task, state)
        for action in np.argwhere(rules.legal_mask(task, state))[:40]:
            assert abs(rules.distance(task, rules.apply(task, state, action)) - d) <= 1
