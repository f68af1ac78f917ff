"""Exact A* and weighted A* over merged states, with admissible heuristics and budgets.

Both are one best-first search with priority ``g + w * h`` (``w = 1``: exact A*). Children are
pushed by partial expansion (PEA*): expanding a node at priority ``F`` pushes only the children
whose priority is ``<= F`` and puts the node back at the smallest larger child priority, so the
open list holds the promising children only. The goal test is made when a node is popped;
duplicates are detected on the merged identity ``MoveModel.key``; the search stops at its node
budget (expansions) or time budget and says so. Heuristics (docs/planners.md):

- ``misplaced``: unsatisfied goal entries, DESIGN "Goal". Admissible and consistent.
- ``assignment``: per type, the cheapest assignment of modules to goal entries, where a module
  costs 0 on an entry it satisfies, 1 if it must move, 2 if it sits on the entry's cell with the
  wrong facing and rolls are allowed (it must leave and come back), and is excluded when rolls
  are off and its facing differs (facings never change then). Every move moves one module, so
  the sum bounds the moves left; one move changes one module's costs by at most one, so it is
  consistent. It is never below ``misplaced`` and equals it for types whose entries ask for
  no facing (computed as a count there).

``astar`` also takes a heuristic object factory instead of a name, e.g. the learned cost-to-go
of ``train.cost_heuristic`` (``planners`` builds it for ``heuristic="learned"``); a heuristic
whose ``admissible`` is False gives no optimality bound (``bound`` None), and its ``prepare``
hook sees each expanded state's successors at once (to evaluate them in one batch).
"""

from __future__ import annotations

import bisect
import dataclasses
import heapq
import math
import time
from collections.abc import Callable

import numpy as np
from scipy.optimize import linear_sum_assignment

from reconfig.core.successors import MoveModel
from reconfig.core.task import Plan, Task

HEURISTICS = ("misplaced", "assignment")
_EXCLUDED = 10**6  # cost of a module-entry pair that can never hold


@dataclasses.dataclass(frozen=True)
class PlanResult:
    """Outcome of a planner run.

    ``status`` is ``solved`` or why it stopped: ``node_budget``, ``time_budget``,
    ``move_budget``, ``stuck``, ``exhausted`` (no plan exists), ``failed`` (a policy's moves
    that do not solve the task) or ``unexecutable`` (arm-aware planning: the arm could not
    execute a move and replanning found no way on); an unsolved result may carry the partial plan it stopped on. When solved, ``len(actions)
    <= bound * optimal`` (``bound`` 1.0 for exact A*, ``w`` for weighted A*, None when the
    planner gives no guarantee). ``lower_bound`` is a proven lower bound on the optimal length.
    ``nodes`` counts expansions (successor generations).
    """

    planner: str
    task_name: str
    status: str
    actions: tuple[tuple[int, int, int, int], ...]
    nodes: int
    time_s: float
    bound: float | None
    lower_bound: int
    generated: int = 0
    extra: dict = dataclasses.field(default_factory=dict, compare=False)  # more keys for the plan file

    @property
    def solved(self) -> bool:
        return self.status == "solved"

    @property
    def plan(self) -> Plan | None:
        """The ``reconfig-plan/1`` plan, with nodes, time and bound as extra keys; None if unsolved."""
        if not self.solved:
            return None
        extra = {"status": self.status, "nodes": self.nodes, "time_s": round(self.time_s, 6),
                 "bound": self.bound, "lower_bound": self.lower_bound, **self.extra}
        return Plan(self.task_name, self.planner, self.actions, extra)

    @property
    def message(self) -> str:
        if self.solved:
            if self.bound is None:
                quality = "no optimality bound"
            else:
                quality = "optimal" if self.bound == 1.0 else f"within {self.bound:g}x optimal"
            head = f"solved in {len(self.actions)} moves ({quality})"
        elif self.status == "exhausted":
            head = "no plan exists (search space exhausted)"
        elif self.status == "failed":
            head = f"failed: its {len(self.actions)} moves do not solve the task"
        else:
            head = f"gave up after {self.nodes} nodes ({self.status.replace('_', ' ')})"
        nodes = "" if head.startswith("gave up") else f", {self.nodes} nodes"
        tail = f", optimal length >= {self.lower_bound}" if not self.solved or self.bound != 1.0 else ""
        return f"{head}{nodes}, {self.time_s:.3f} s{tail}"


class Misplaced:
    """Unsatisfied goal entries (DESIGN "Goal")."""

    name = "misplaced"
    admissible = True

    def __init__(self, model: MoveModel):
        self.model = model
        self._satisfied: dict[int, int] = {}

    def prepare(self, key, cells, rotations, successors):
        """The successors of an expanded state, before ``child_value`` is asked about them (a hook
        for heuristics that evaluate them in one batch; here they pass unchanged)."""
        return successors

    def satisfies(self, element: int) -> int:
        """1 if the module with this identity code satisfies the goal entry of its cell, else 0."""
        hit = self._satisfied.get(element)
        if hit is None:
            t, f, cell = self.model.split_element(element)
            need = self.model.goal.get(cell)
            hit = int(need is not None and need[0] == t and (need[1] < 0 or need[1] == f))
            self._satisfied[element] = hit
        return hit

    def value(self, key: tuple[int, ...]) -> float:
        return len(key) - sum(self.satisfies(e) for e in key)

    def child_value(self, key, value: float, old: int, new: int) -> float:
        """The value after one module's identity code changed from ``old`` to ``new``."""
        return value + self.satisfies(old) - self.satisfies(new)


class Assignment(Misplaced):
    """Per-type assignment lower bound (module docstring); Hungarian method for typed facings."""

    name = "assignment"

    def __init__(self, model: MoveModel):
        super().__init__(model)
        task = model.task
        names = task.type_names
        origin = model.encode((0, 0, 0))
        self._entries: dict[int, list[tuple[int, int]]] = {}
        for cell, (t, f) in model.goal.items():
            if cell != origin:
                self._entries.setdefault(t, []).append((cell, f))
        # Types whose goal entries never ask for a facing cost what ``misplaced`` counts.
        self._oriented = {
            t for t, entries in self._entries.items()
            if task.types[names[t]] is not None and any(f >= 0 for _cell, f in entries)
        }
        # A module off every goal cell of its type costs the same wherever it is: 1 on every entry
        # with rolls, 1 or excluded by its facing (which never changes) without. So a type's cost
        # depends only on the modules on its goal cells and the facings of the others (the cache
        # key), and a move between two such cells leaves it unchanged (``child_value``).
        self._goal_cells = {t: {cell for cell, _f in entries} for t, entries in self._entries.items()}
        self._entry_arrays = {t: (np.array([c for c, _f in entries]), np.array([f for _c, f in entries]))
                              for t, entries in self._entries.items()}
        self._cost: dict[tuple, float] = {}
        self._canon: dict[tuple[int, ...], tuple[tuple[int, int], ...]] = {}
        self._parent_key: tuple[int, ...] | None = None
        self._parent: dict[int, tuple] = {}

    def _canonical(self, elements: tuple[int, ...]) -> tuple[tuple[int, int], ...]:
        """Sorted ``(facing, cell)`` of a type's modules, the cells off its goal cells as -1."""
        canon = self._canon.get(elements)
        if canon is None:
            goal = self._goal_cells[self.model.split_element(elements[0])[0]]
            canon = tuple(sorted((f, cell if cell in goal else -1)
                                 for _t, f, cell in map(self.model.split_element, elements)))
            self._canon[elements] = canon
        return canon

    def _cost_of(self, type_id: int, canon: tuple[tuple[int, int], ...]) -> float:
        cost = self._cost.get((type_id, canon))
        if cost is not None:
            return cost
        cells, needs = self._entry_arrays[type_id]
        facing = np.array([f for f, _cell in canon])[:, None]
        here = np.array([cell for _f, cell in canon])[:, None] == cells[None, :]
        fits = (needs[None, :] < 0) | (needs[None, :] == facing)
        wrong = np.where(here, 2, 1) if self.model.n_rolls > 1 else _EXCLUDED
        matrix = np.where(fits, np.where(here, 0, 1), wrong)
        rows, cols = linear_sum_assignment(matrix)
        total = int(matrix[rows, cols].sum())
        cost = math.inf if total >= _EXCLUDED else float(total)
        self._cost[(type_id, canon)] = cost
        return cost

    def _type_cost(self, elements: tuple[int, ...]) -> float:
        return self._cost_of(self.model.split_element(elements[0])[0], self._canonical(elements))

    def _slice(self, key, type_id: int) -> tuple[int, ...]:
        low, high = self.model.type_range(type_id)
        return key[bisect.bisect_left(key, low):bisect.bisect_left(key, high)]

    def value(self, key: tuple[int, ...]) -> float:
        free = sum(1 - self.satisfies(e) for e in key if self.model.split_element(e)[0] not in self._oriented)
        return free + sum(self._type_cost(self._slice(key, t)) for t in self._oriented if self._slice(key, t))

    def child_value(self, key, value: float, old: int, new: int) -> float:
        t, old_facing, old_cell = self.model.split_element(old)
        if t not in self._oriented:
            return super().child_value(key, value, old, new)
        _t, new_facing, new_cell = self.model.split_element(new)
        goal = self._goal_cells[t]
        if old_cell not in goal and new_cell not in goal and (old_facing == new_facing or self.model.n_rolls > 1):
            return value
        if key is not self._parent_key:  # the children of one state share its type costs
            self._parent_key, self._parent = key, {}
        parent = self._parent.get(t)
        if parent is None:
            canon = self._canonical(self._slice(key, t))
            parent = self._parent[t] = (canon, self._cost_of(t, canon), {})
        canon, cost, after = parent
        change = (old_facing, old_cell if old_cell in goal else -1, new_facing, new_cell if new_cell in goal else -1)
        child = after.get(change)
        if child is None:
            items = list(canon)
            del items[bisect.bisect_left(items, change[:2])]
            bisect.insort(items, change[2:])
            child = after[change] = self._cost_of(t, tuple(items))
        return value - cost + child


def make_heuristic(name: str | Callable[[MoveModel], Misplaced], model: MoveModel) -> Misplaced:
    """The heuristic called ``name`` (one of ``HEURISTICS``, or a factory ``name(model)``) for a
    task's move model."""
    if callable(name):
        return name(model)
    if name == "misplaced":
        return Misplaced(model)
    if name == "assignment":
        return Assignment(model)
    raise ValueError(f"unknown heuristic {name!r} (choose from {', '.join(HEURISTICS)})")


@dataclasses.dataclass(frozen=True)
class SearchOutcome:
    """What ``best_first`` found: ``status`` (``solved`` when a state with ``h <= target`` was
    popped), the path to it, work done, and the smallest priority left open (a lower bound on
    the cost of reaching the target at ``w = 1``)."""

    status: str
    actions: tuple[tuple[int, int, int, int], ...]
    expansions: int
    generated: int
    lower: float


def best_first(
    model: MoveModel,
    h: Misplaced,
    start_state: tuple,
    *,
    weight: float = 1.0,
    target: float = 0,
    node_budget: int | None = None,
    deadline: float | None = None,
    max_depth: int | None = None,
    avoid: set | frozenset = frozenset(),
    movers: Callable[[tuple, tuple[int, ...]], set[int]] | None = None,
    targets: Callable[[tuple, tuple[int, ...]], set[int]] | None = None,
) -> SearchOutcome:
    """Partial-expansion best-first search from ``start_state = (cells, rotations, key)`` for the
    nearest state with ``h <= target``, with priority ``g + weight * max(0, h - target)``.

    Identities in ``avoid`` are never entered; paths longer than ``max_depth`` are cut;
    ``movers(cells, key)``, if given, names the modules allowed to move from a state (a
    restriction for local searches: the result is then no longer optimal), ``targets(cells,
    key)`` likewise the cells they may move to; ``deadline`` is a
    ``time.perf_counter()`` value.

    A model with ``candidates`` and ``resolve`` (``feasibility.ArmAwareModel``) has its
    successors checked lazily: ``resolve`` is asked only about the children that are pushed and,
    in order of priority, about those above the node's priority until one passes (the priority
    the node is put back at); the search is the same as over its ``successors``.
    """
    cells0, rots0, key0 = start_state
    resolve = model.resolve
    h0 = h.value(key0)
    expansions = generated = 0
    if math.isinf(h0):
        return SearchOutcome("exhausted", (), 0, 0, math.inf)
    if h0 <= target:
        return SearchOutcome("solved", (), 0, 0, 0)
    excess = max(0.0, h0 - target)
    # Popped nodes: state, identity, g, h, parent, action, priority of the last expansion.
    cells, rots, keys, gs, hs, parents, actions, done = [cells0], [rots0], [key0], [0], [h0], [-1], [None], [-math.inf]
    best_g = {key0: 0}
    closed = {key0}
    heap = [(weight * excess, h0, 0, 0, None)]
    tie = 0
    while heap:
        f, hp, _tie, ref, move = heapq.heappop(heap)
        if move is None:
            nid = ref
        else:
            action, cell, rot, ckey, g = move
            if ckey in closed or best_g[ckey] < g:
                continue
            if hp <= target:
                path = [action]
                while ref > 0:
                    path.append(actions[ref])
                    ref = parents[ref]
                return SearchOutcome("solved", tuple(reversed(path)), expansions, generated, g)
            i = action[0]
            pc, pr = cells[ref], rots[ref]
            cells.append(pc[:i] + (cell,) + pc[i + 1:])
            rots.append(pr[:i] + (rot,) + pr[i + 1:])
            keys.append(ckey)
            gs.append(g)
            hs.append(hp)
            parents.append(ref)
            actions.append(action)
            done.append(-math.inf)
            closed.add(ckey)
            nid = len(keys) - 1
        if node_budget is not None and expansions >= node_budget:
            return SearchOutcome("node_budget", (), expansions, generated, f)
        if deadline is not None and time.perf_counter() > deadline:
            return SearchOutcome("time_budget", (), expansions, generated, f)
        g1 = gs[nid] + 1
        if max_depth is not None and g1 > max_depth:
            continue
        expansions += 1
        key, hv, state_cells, state_rots = keys[nid], hs[nid], cells[nid], rots[nid]
        low, done[nid] = done[nid], f
        next_f = math.inf
        allowed = None if movers is None else movers(state_cells, key)
        cells_to = None if targets is None else targets(state_cells, key)
        wanted = None if allowed is None and cells_to is None else (
            lambda i, allowed=allowed, cells_to=cells_to: cells_to if allowed is None or i in allowed else ())
        expand = model.successors if resolve is None else model.candidates
        successors = h.prepare(key, state_cells, state_rots, expand(state_cells, state_rots, wanted))
        later: dict[float, list] = {}  # lazy checks: children above f, by priority
        for item in successors:
            action, cell, rot = item
            i = action[0]
            old = model.element(i, state_cells[i], state_rots[i])
            new = model.element(i, cell, rot)
            hc = h.child_value(key, hv, old, new)
            fc = g1 + weight * max(0.0, hc - target)
            if fc <= low:
                continue
            if fc > f:
                if resolve is None:
                    next_f = min(next_f, fc)
                else:
                    later.setdefault(fc, []).append(item)
                continue
            if resolve is not None:
                item = resolve(state_cells, state_rots, item)
                if item is None:
                    continue
                action, cell, rot = item
            ckey = MoveModel.replace_element(key, old, new)
            if ckey in closed or ckey in avoid or best_g.get(ckey, math.inf) <= g1:
                continue
            best_g[ckey] = g1
            generated += 1
            tie += 1
            heapq.heappush(heap, (fc, hc, -tie, nid, (action, cell, rot, ckey, g1)))
        for fc in sorted(later):  # the smallest priority of a child that resolves
            if any(resolve(state_cells, state_rots, item) is not None for item in later[fc]):
                next_f = fc
                break
        if next_f < math.inf:
            tie += 1
            heapq.heappush(heap, (next_f, hv, -tie, nid, None))
    return SearchOutcome("exhausted", (), expansions, generated, math.inf)


def astar(
    task: Task,
    *,
    weight: float = 1.0,
    heuristic: str | Callable[[MoveModel], Misplaced] = "assignment",
    node_budget: int | None = 100_000,
    time_budget: float | None = None,
    planner: str | None = None,
    model: MoveModel | None = None,
) -> PlanResult:
    """Best-first search with priority ``g + weight * h``: exact A* at ``weight = 1``, else
    weighted A* whose plan is at most ``weight`` times the optimal length (with an inadmissible
    heuristic: no bound, and ``lower_bound`` from the heuristic of the start). ``model``: the
    task's move model (default ``MoveModel(task)``; ``feasibility.ArmAwareModel`` for arm-aware
    planning, where the bounds hold among the moves it keeps)."""
    if weight < 1:
        raise ValueError(f"weight must be >= 1, got {weight}")
    start = time.perf_counter()
    model = MoveModel(task) if model is None else model
    h = make_heuristic(heuristic, model)
    cells, rots = model.start()
    key = model.key(cells, rots)
    h0 = h.value(key)
    deadline = None if time_budget is None else start + time_budget
    out = best_first(model, h, (cells, rots, key), weight=weight, node_budget=node_budget, deadline=deadline)
    exact = weight == 1 and h.admissible
    if out.status == "solved":
        lower = len(out.actions) if exact else h0
    elif out.status == "exhausted" or not exact:
        lower = h0
    else:
        lower = max(h0, out.lower)
    lower = 0 if math.isinf(lower) else math.ceil(lower - 1e-9)
    bound = (1.0 if exact else float(weight)) if out.status == "solved" and h.admissible else None
    return PlanResult(planner or ("astar" if weight == 1 else "wastar"), task.name, out.status, out.actions,
                      out.expansions, time.perf_counter() - start, bound, int(lower), out.generated)
