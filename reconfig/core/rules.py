"""NumPy reference of the move rules R1..R8 (DESIGN "Moves") and of the goal.

Plain and obviously right rather than fast: this is the oracle that the JAX environment, the
planners and the plan checker are tested against. A state is a pair ``(positions (N, 3),
rotations (N,))``; the task supplies bounds, the roll setting, types and the goal.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from reconfig.core import lattice
from reconfig.core.task import Task

RULES = ("R1", "R2", "R3", "R4", "R5", "R6", "R7", "R8")
RULE_TEXT = {
    "R1": "the base (module 0) never moves",
    "R2": "a module cannot dock onto itself (j == i)",
    "R3": "target cell is outside the bounds",
    "R4": "target cell is occupied",
    "R5": "the structure without the moved module is not connected",
    "R6": "the module cannot be grasped: all six neighbouring cells are occupied",
    "R7": "the target cell would be enclosed: all six neighbouring cells occupied",
    "R8": "roll must be 0..3 with roll actions and 0 without",
}


@dataclasses.dataclass(frozen=True)
class State:
    """A configuration: module positions (N, 3) and rotation indices (N,)."""

    positions: np.ndarray
    rotations: np.ndarray

    @classmethod
    def of(cls, task: Task) -> State:
        return cls(task.positions.copy(), task.rotations.copy())


def action_shape(task: Task) -> tuple[int, int, int, int]:
    """Shape (N, N, 6, R) of the action array; R = 4 with roll actions, else 1."""
    n = task.n_modules
    return (n, n, 6, task.n_rolls)


def flat_index(task: Task, action) -> int:
    """Flat action index of DESIGN "Moves"."""
    i, j, k, r = (int(x) for x in action)
    n = task.n_modules
    return ((i * n + j) * 6 + k) * task.n_rolls + (r if task.roll_actions else 0)


def unflatten(task: Task, index: int) -> tuple[int, int, int, int]:
    """Inverse of ``flat_index``."""
    return tuple(int(x) for x in np.unravel_index(int(index), action_shape(task)))


def _occupied(positions: np.ndarray, skip: int | None = None) -> set[tuple[int, int, int]]:
    return {tuple(int(x) for x in p) for m, p in enumerate(positions) if m != skip}


def target_cell(state: State, j: int, k: int) -> np.ndarray:
    """Cell across face ``k`` of module ``j``: ``pos[j] + R_j @ n[k]``."""
    return state.positions[j] + lattice.ROTATIONS[state.rotations[j]] @ lattice.FACE_NORMALS[k]


def docking_direction(state: State, j: int, k: int) -> int:
    """World direction index of the docking axis ``R_j @ n[k]``."""
    return int(lattice.FACE_DIRECTION[state.rotations[j], k])


def connected_without(state: State, i: int) -> bool:
    """R5: the structure minus module ``i`` is face-connected."""
    cells = _occupied(state.positions, skip=i)
    if not cells:
        return True
    start = next(iter(cells))
    seen, stack = {start}, [start]
    while stack:
        for nb in lattice.neighbours(stack.pop()):
            c = tuple(int(x) for x in nb)
            if c in cells and c not in seen:
                seen.add(c)
                stack.append(c)
    return len(seen) == len(cells)


def has_free_neighbour(cell, occupied: set) -> bool:
    """At least one of the six cells next to ``cell`` holds no module."""
    return any(tuple(int(x) for x in nb) not in occupied for nb in lattice.neighbours(cell))


def broken_rule(task: Task, state: State, action, connected: bool | None = None) -> str | None:
    """The first of R1..R8 that ``action = (i, j, k, r)`` breaks in ``state``, or None if legal.

    Indices outside ``[0, N)`` for ``i``/``j`` or ``[0, 6)`` for ``k`` are not actions at all
    and raise ValueError. ``connected``: R5's answer where the caller knows it
    (``connected_without(state, i)``: e.g. of a state that differs only in module i's cell),
    else None (found here).
    """
    i, j, k, r = (int(x) for x in action)
    n = task.n_modules
    if not (0 <= i < n and 0 <= j < n and 0 <= k < 6):
        raise ValueError(f"action {[i, j, k, r]} has an index out of range for N={n}")
    if i == 0:
        return "R1"
    if j == i:
        return "R2"
    t = target_cell(state, j, k)
    if np.any(np.abs(t) > task.bounds):
        return "R3"
    everyone = _occupied(state.positions)
    if tuple(int(x) for x in t) in everyone:
        return "R4"
    if not (connected_without(state, i) if connected is None else connected):
        return "R5"
    if not has_free_neighbour(state.positions[i], everyone):
        return "R6"
    if not has_free_neighbour(t, _occupied(state.positions, skip=i)):
        return "R7"
    if not (0 <= r < task.n_rolls):
        return "R8"
    return None


def legal_mask(task: Task, state: State) -> np.ndarray:
    """Boolean mask of legal actions, shape (N, N, 6, R): ``broken_rule(...) is None``."""
    n, _, _, n_rolls = action_shape(task)
    mask = np.zeros((n, n, 6, n_rolls), dtype=bool)
    everyone = _occupied(state.positions)
    for i in range(1, n):
        # R5 and R6 depend on i alone: check them once per module, the rest per target.
        if not connected_without(state, i) or not has_free_neighbour(state.positions[i], everyone):
            continue
        others = _occupied(state.positions, skip=i)
        for j in range(n):
            for k in range(6):
                if j == i:
                    continue
                t = target_cell(state, j, k)
                ok = (
                    not np.any(np.abs(t) > task.bounds)
                    and tuple(int(x) for x in t) not in everyone
                    and has_free_neighbour(t, others)
                )
                mask[i, j, k, :] = ok
    return mask


def apply(task: Task, state: State, action) -> State:
    """The state after a legal action; ValueError naming the rule if it is illegal."""
    rule = broken_rule(task, state, action)
    if rule is not None:
        raise ValueError(f"action {[int(x) for x in action]} breaks {rule}: {RULE_TEXT[rule]}")
    i, j, k, r = (int(x) for x in action)
    positions = state.positions.copy()
    rotations = state.rotations.copy()
    positions[i] = target_cell(state, j, k)
    rotations[i] = lattice.ROLL[docking_direction(state, j, k), r, state.rotations[i]]
    return State(positions, rotations)


def replay(task: Task, actions) -> list[State]:
    """Every state of a plan from the task's start: ``len(actions) + 1`` states; ValueError
    naming the step, the action and its rule at the first illegal move."""
    states = [State.of(task)]
    for s, action in enumerate(actions):
        try:
            states.append(apply(task, states[-1], action))
        except ValueError as err:
            raise ValueError(f"step {s}: {err}") from None
    return states


def inverse_action(task: Task, before: State, action) -> tuple[int, int, int, int] | None:
    """A legal action that undoes ``action`` exactly (position and pose), or None.

    Without rolls any face of a neighbour of the old cell will do; with rolls the new docking
    axis must be parallel to the old one so that a roll about it restores the pose.
    """
    i, j, k, r = (int(x) for x in action)
    after = apply(task, before, action)
    old = before.positions[i]
    for j2 in range(task.n_modules):
        if j2 == i:
            continue
        for k2 in range(6):
            if not np.array_equal(target_cell(after, j2, k2), old):
                continue
            axis2 = docking_direction(after, j2, k2)
            if not task.roll_actions:
                return (i, j2, k2, 0)
            for r2 in range(4):
                if lattice.ROLL[axis2, r2, after.rotations[i]] == before.rotations[i]:
                    return (i, j2, k2, r2)
    return None


def facing(task: Task, state: State, m: int) -> int | None:
    """World direction of module ``m``'s functional face, None for orientation-free types."""
    face = task.types[task.module_types[m]]
    return None if face is None else int(lattice.FACE_DIRECTION[state.rotations[m], face])


def entry_satisfied(task: Task, state: State, g: int) -> bool:
    """Goal entry ``g`` holds: a module of its type at its cell with the required facing."""
    e = task.goal[g]
    for m in range(task.n_modules):
        if task.module_types[m] == e.type and tuple(int(x) for x in state.positions[m]) == e.pos:
            return e.facing is None or facing(task, state, m) == e.facing
    return False


def distance(task: Task, state: State) -> int:
    """Number of unsatisfied goal entries (admissible: one move changes it by at most one)."""
    return sum(not entry_satisfied(task, state, g) for g in range(len(task.goal)))


def solved(task: Task, state: State) -> bool:
    return distance(task, state) == 0


@dataclasses.dataclass(frozen=True)
class PlanCheck:
    """Outcome of ``check_plan``: ``ok`` when every step is legal and the end is solved."""

    ok: bool
    steps: int
    solved: bool
    bad_step: int | None = None
    rule: str | None = None
    message: str = ""
    distances: tuple[int, ...] = ()


def check_plan(task: Task, actions) -> PlanCheck:
    """Replay ``actions`` from the task's start; name the first illegal step and its rule."""
    state = State.of(task)
    dists = [distance(task, state)]
    for s, action in enumerate(actions):
        a = [int(x) for x in action]
        try:
            rule = broken_rule(task, state, a)
        except ValueError as err:
            return PlanCheck(False, s, False, s, None, f"step {s}: {err}", tuple(dists))
        if rule is not None:
            return PlanCheck(
                False, s, False, s, rule, f"step {s}: action {a} breaks {rule}: {RULE_TEXT[rule]}", tuple(dists)
            )
        state = apply(task, state, a)
        dists.append(distance(task, state))
    done = dists[-1] == 0
    message = f"legal, {len(actions)} steps, solved" if done else (
        f"legal, {len(actions)} steps, but not solved: {dists[-1]} goal entries unsatisfied"
    )
    return PlanCheck(done, len(actions), done, None, None, message, tuple(dists))
