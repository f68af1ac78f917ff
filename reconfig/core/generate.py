"""Task generators with explicit seeds: random typed polycube goals, paper-style scrambles
(f random legal moves from the goal, whose reversal is the paper's expert plan), independent
random starts, the paper's 16-function case, and suites of many tasks."""

from __future__ import annotations

import numpy as np

from reconfig.core import lattice, rules
from reconfig.core.successors import MoveModel
from reconfig.core.task import GoalEntry, SuiteEntry, Task, parse_task

#: Module types and their functional body face (None: orientation-free).
CATALOGUE: dict[str, int | None] = {
    "core": None,
    "camera": 0,
    "thruster": 5,
    "antenna": 4,
    "battery": None,
    "solar": 1,
    "structure": None,
}
#: Sixteen different functions for the paper's case ("16 different functional modules").
PAPER_TYPES: dict[str, int | None] = {
    "core": None, "camera": 0, "thruster": 5, "antenna": 4, "battery": None, "solar": 1,
    "structure": None, "radiator": 3, "star_tracker": 0, "reaction_wheel": None,
    "fuel_tank": None, "computer": None, "transponder": 4, "docking_port": 2,
    "lidar": 0, "payload": None,
}


def random_polycube(rng: np.random.Generator, n: int, bounds: int) -> np.ndarray:
    """``n`` distinct face-connected cells grown from the origin, all within ``bounds``."""
    if n > (2 * bounds + 1) ** 3:
        raise ValueError(f"{n} modules do not fit in bounds {bounds}")
    cells = [(0, 0, 0)]
    taken = {cells[0]}
    while len(cells) < n:
        base = cells[rng.integers(len(cells))]
        cand = tuple(int(x) for x in np.asarray(base) + lattice.FACE_NORMALS[rng.integers(6)])
        if cand not in taken and max(abs(c) for c in cand) <= bounds:
            cells.append(cand)
            taken.add(cand)
    return np.array(cells, dtype=np.int64)


def _random_types(rng, n: int, types: dict) -> list[str]:
    names = [t for t in types if t != "core"]
    return ["core"] + [names[rng.integers(len(names))] for _ in range(n - 1)]


def _goal_of(types: dict, module_types, positions, rotations, rng, facing_prob: float) -> tuple[GoalEntry, ...]:
    goal = []
    for m, t in enumerate(module_types):
        face = types[t]
        facing = None
        if face is not None and (m == 0 or rng.random() < facing_prob):
            facing = int(lattice.FACE_DIRECTION[rotations[m], face])
        goal.append(GoalEntry(t, tuple(int(x) for x in positions[m]), facing))
    return tuple(goal)


def random_goal_task(
    seed: int,
    n_modules: int,
    *,
    bounds: int = 8,
    roll_actions: bool = False,
    types: dict | None = None,
    module_types: list[str] | None = None,
    facing_prob: float = 0.5,
    name: str | None = None,
) -> Task:
    """A task that is already solved: a random typed polycube that is its own goal."""
    rng = np.random.default_rng(seed)
    types = dict(CATALOGUE if types is None else types)
    mtypes = list(module_types) if module_types is not None else _random_types(rng, n_modules, types)
    positions = random_polycube(rng, n_modules, bounds)
    rotations = np.concatenate([[0], rng.integers(0, 24, size=n_modules - 1)]).astype(np.int64)
    goal = _goal_of(types, mtypes, positions, rotations, rng, facing_prob)
    return Task(
        name or f"goal-n{n_modules}-s{seed}", bounds, roll_actions, types, tuple(mtypes), positions, rotations, goal
    )


def random_walk(task: Task, steps: int, rng: np.random.Generator):
    """``steps`` random legal moves from the task's start, each with an exact inverse.

    Returns the end state and the list of ``(action, inverse)`` pairs. Moves that would undo
    the previous one are avoided when another move exists.
    """
    state = rules.State.of(task)
    model = MoveModel(task)
    walk = []
    for _ in range(steps):
        # rules.legal_mask's actions in its (C) order, made by the move generator tested equal to it
        cells = tuple(model.encode(p) for p in state.positions)
        legal = sorted(model.legal_actions(cells, tuple(int(q) for q in state.rotations)))
        if len(legal) == 0:
            break
        order = rng.permutation(len(legal))
        chosen = None
        for idx in order:
            action = legal[idx]
            if walk and action[0] == walk[-1][0][0] and len(legal) > 1:
                continue  # moving the same module twice in a row wastes a step
            inverse = rules.inverse_action(task, state, action)
            if inverse is not None:
                chosen = (action, inverse)
                break
        if chosen is None:
            break
        state = rules.apply(task, state, chosen[0])
        walk.append(chosen)
    return state, walk


def scrambled_task(seed: int, n_modules: int, depth: int, **kwargs) -> SuiteEntry:
    """The paper's method: a random goal, then ``depth`` random legal moves away from it.

    The start is the scrambled configuration; ``reference_plan`` is the reversed walk, which
    solves the task in at most ``depth`` moves.
    """
    rng = np.random.default_rng([seed, 1])
    goal_task = random_goal_task(seed, n_modules, **kwargs)
    for _attempt in range(100):
        end, walk = random_walk(goal_task, depth, rng)
        task = goal_task.with_state(end.positions, end.rotations)
        if rules.distance(task, end) > 0:
            break
    plan = tuple(inv for _a, inv in reversed(walk))
    task = Task(
        f"scramble-n{n_modules}-f{depth}-s{seed}", task.bounds, task.roll_actions, task.types,
        task.module_types, task.positions, task.rotations, task.goal,
    )
    return SuiteEntry(parse_task(task.to_dict()), depth, plan)


def independent_task(seed: int, n_modules: int, **kwargs) -> SuiteEntry:
    """A random start and an independent random goal structure with the same module types.

    Module poses are random; goal facings are drawn from the facings the modules of that type
    already have, so the task is well formed without roll actions too.
    """
    rng = np.random.default_rng([seed, 2])
    start = random_goal_task(seed, n_modules, **kwargs)
    cells = random_polycube(rng, n_modules, start.bounds)
    order = np.concatenate([[0], 1 + rng.permutation(n_modules - 1)])
    facing_prob = kwargs.get("facing_prob", 0.5)
    goal = []
    for slot, m in enumerate(order):
        t = start.module_types[m]
        face = start.types[t]
        facing = None
        if face is not None and (m == 0 or rng.random() < facing_prob):
            facing = int(lattice.FACE_DIRECTION[start.rotations[m], face])
        goal.append(GoalEntry(t, tuple(int(x) for x in cells[slot]), facing))
    task = Task(
        f"independent-n{n_modules}-s{seed}", start.bounds, start.roll_actions, start.types,
        start.module_types, start.positions, start.rotations, tuple(goal),
    )
    return SuiteEntry(parse_task(task.to_dict()))


def paper_task(seed: int = 0, depth: int = 20, *, roll_actions: bool = False) -> SuiteEntry:
    """The paper's case: 16 modules, each of a different function, scrambled ``depth`` moves."""
    entry = scrambled_task(
        seed, 16, depth, types=PAPER_TYPES, module_types=list(PAPER_TYPES),
        roll_actions=roll_actions, facing_prob=1.0,
    )
    task = entry.task
    renamed = Task(f"paper-16-f{depth}-s{seed}", task.bounds, task.roll_actions, task.types,
                   task.module_types, task.positions, task.rotations, task.goal)
    return SuiteEntry(renamed, entry.scramble_depth, entry.reference_plan)


def make_suite(kind: str, n_modules: int, count: int, seed: int, depth: int = 10, **kwargs) -> list[SuiteEntry]:
    """``count`` tasks of one kind (``scramble``, ``independent`` or ``paper``), seeds from ``seed``."""
    out = []
    for s in range(seed, seed + count):
        if kind == "scramble":
            out.append(scrambled_task(s, n_modules, depth, **kwargs))
        elif kind == "independent":
            out.append(independent_task(s, n_modules, **kwargs))
        elif kind == "paper":
            out.append(paper_task(s, depth, roll_actions=kwargs.get("roll_actions", False)))
        else:
            raise ValueError(f"unknown suite kind {kind!r} (scramble, independent, paper)")
    return out
