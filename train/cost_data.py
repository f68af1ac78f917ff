"""Cost-to-go labels from exact A*: every state along an optimal plan, and optionally some of its
one-move neighbours off the plan, each labelled with its optimal number of remaining moves.

Along an optimal plan of length L the state after t moves is exactly L - t moves from the goal
(a shorter way from it would shorten the plan). A neighbour off the plan is labelled by its own
exact A* run, so it is exact too; a neighbour whose A* stops at its node budget is left out.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from reconfig.core import rules
from reconfig.core.generate import CATALOGUE, PAPER_TYPES, independent_task, paper_task, scrambled_task
from reconfig.core.successors import MoveModel
from reconfig.core.task import SuiteEntry, Task
from reconfig.plan.search import Assignment, astar

#: Type vocabularies a cost model can be trained on.
VOCABULARIES = {"catalogue": CATALOGUE, "paper": PAPER_TYPES}


@dataclasses.dataclass(frozen=True)
class LabelledStates:
    """States of ``tasks`` with their optimal remaining moves: ``task_index`` (M,), ``positions``
    (M, N, 3), ``rotations`` (M, N), ``cost`` (M,) exact remaining moves, ``lower`` (M,) the
    assignment bound of the state, ``on_plan`` (M,) bool (False: a neighbour off the plan)."""

    tasks: tuple[Task, ...]
    task_index: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray
    cost: np.ndarray
    lower: np.ndarray
    on_plan: np.ndarray

    def __len__(self) -> int:
        return len(self.cost)


def _assignment(task: Task) -> float:
    model = MoveModel(task)
    return Assignment(model).value(model.key(*model.start()))


def label_states(entries: Sequence[SuiteEntry | Task], *, neighbours: int = 0, seed: int = 0,
                 node_budget: int = 20_000) -> LabelledStates:
    """Labelled states of every task A* solves within ``node_budget``: the states of its optimal
    plan (the goal state included) and up to ``neighbours`` random one-move successors per
    plan state that are not the plan's next state (module docstring)."""
    rng = np.random.default_rng(seed)
    tasks, rows = [], []
    for item in entries:
        task = item.task if isinstance(item, SuiteEntry) else item
        result = astar(task, node_budget=node_budget)
        if not result.solved:
            continue
        t = len(tasks)
        tasks.append(task)
        state = rules.State.of(task)
        length = len(result.actions)
        model = MoveModel(task)
        for s in range(length + 1):
            here = task.with_state(state.positions, state.rotations)
            rows.append((t, state.positions, state.rotations, length - s, _assignment(here), True))
            if s == length:
                break
            nxt = rules.apply(task, state, result.actions[s])
            if neighbours:
                rows.extend(_neighbour_rows(task, model, state, nxt, t, neighbours, rng, node_budget))
            state = nxt
    if not rows:
        raise ValueError("no task was solved by A* within the node budget: no labels")
    index, positions, rotations, cost, lower, on_plan = zip(*rows)
    return LabelledStates(tuple(tasks), np.array(index), np.array(positions, dtype=np.int64),
                          np.array(rotations, dtype=np.int64), np.array(cost, dtype=np.int64),
                          np.array(lower, dtype=np.float64), np.array(on_plan, dtype=bool))


def _neighbour_rows(task, model, state, nxt, t, count, rng, node_budget):
    cells = tuple(model.encode(p) for p in state.positions)
    rots = tuple(int(q) for q in state.rotations)
    skip = model.key(tuple(model.encode(p) for p in nxt.positions), tuple(int(q) for q in nxt.rotations))
    options = [a for a, cell, rot in model.successors(cells, rots)
               if model.key(*model.apply(cells, rots, a)) != skip]
    rows = []
    for pick in rng.permutation(len(options))[:count]:
        after = rules.apply(task, state, options[pick])
        here = task.with_state(after.positions, after.rotations)
        result = astar(here, node_budget=node_budget)
        if result.solved:
            rows.append((t, after.positions, after.rotations, len(result.actions), _assignment(here), False))
    return rows


def training_tasks(n_modules: int, *, scrambles: int, independent: int, paper: int = 0, min_depth: int = 2,
                   max_depth: int = 16, seed: int = 200_000) -> list[SuiteEntry]:
    """Fresh tasks to label: ``scrambles`` scrambles of depths drawn in ``[min_depth, max_depth]``,
    ``independent`` independent start/goal pairs and (16 modules only) ``paper`` paper-style
    tasks, on seeds from ``seed`` (the held-out suites use seeds below 100 000); the catalogue's
    types, the paper tasks its 16 functions."""
    if paper and n_modules != 16:
        raise ValueError(f"paper tasks have 16 modules, not {n_modules}")
    rng = np.random.default_rng(seed)
    out = [scrambled_task(seed + s, n_modules, int(rng.integers(min_depth, max_depth + 1)), types=CATALOGUE)
           for s in range(scrambles)]
    out += [independent_task(seed + scrambles + s, n_modules, types=CATALOGUE) for s in range(independent)]
    out += [paper_task(seed + scrambles + independent + s, int(rng.integers(min_depth, max_depth + 1)))
            for s in range(paper)]
    return out
