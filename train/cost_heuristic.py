"""The learned cost-to-go as an A* heuristic: ``max(assignment bound, rounded estimate)``.

The estimate (``train.cost_to_go``) is not admissible in general, so A* with it gives no
optimality bound (``PlanResult.bound`` None); ``lower_bound`` stays the assignment bound of the
start, which is proven. Rounding to whole moves keeps sub-move noise of the network from
reordering states the assignment bound ranks alike. The network sees each expanded state's
successors at once (``prepare``), one jitted batch per expansion, padded to a power of two so
that few shapes are compiled; a state's value is the assignment bound itself at the start.
"""

from __future__ import annotations

import numpy as np

from reconfig.core.successors import MoveModel
from reconfig.plan.search import Assignment
from train.cost_to_go import CostModel, load_cost_model

LEARNED = "learned"
_MIN_BATCH = 16


class LearnedHeuristic(Assignment):
    """``max(assignment, round(learned estimate))`` of each successor (module docstring)."""

    name = LEARNED
    admissible = False

    def __init__(self, model: MoveModel, cost: CostModel):
        super().__init__(model)
        self.cost = cost
        self.arrays = cost.task_arrays(model.task)
        self.calls = 0  # network batches evaluated
        self._tables: dict[tuple[int, ...], tuple[float, dict]] = {}
        self._current: tuple[float, dict] = (0.0, {})

    def prepare(self, key, cells, rotations, successors):
        successors = list(successors)
        table = self._tables.get(key)
        if table is None:
            table = self._tables[key] = (super().value(key), self._learned(cells, rotations, successors))
        self._current = table
        return successors

    def _learned(self, cells, rotations, successors) -> dict[tuple[int, int], float]:
        if not successors:
            return {}
        model = self.model
        parent_p = model.positions(cells)
        size = max(_MIN_BATCH, 1 << (len(successors) - 1).bit_length())
        positions = np.broadcast_to(parent_p, (size,) + parent_p.shape).copy()
        rots = np.broadcast_to(np.asarray(rotations), (size, len(rotations))).copy()
        pairs = []
        for b, (action, cell, rot) in enumerate(successors):
            i = action[0]
            positions[b, i] = model.decode(cell)
            rots[b, i] = rot
            pairs.append((model.element(i, cells[i], rotations[i]), model.element(i, cell, rot)))
        self.calls += 1
        estimate = np.round(self.cost.estimate_configs(self.arrays, positions, rots)[:len(successors)])
        return dict(zip(pairs, estimate.tolist()))

    def child_value(self, key, value: float, old: int, new: int) -> float:
        parent_assignment, learned = self._current
        return max(super().child_value(key, parent_assignment, old, new), learned[(old, new)])


def learned_heuristic(checkpoint: str):
    """A factory ``(MoveModel) -> LearnedHeuristic`` for ``search.astar`` from a cost-to-go run
    folder; FormatError naming the folder when it holds none."""
    cost = load_cost_model(str(checkpoint))
    return lambda model: LearnedHeuristic(model, cost)
