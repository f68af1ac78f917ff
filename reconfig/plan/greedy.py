"""Greedy planner for large N: per-type assignment bound, greedy moves with a short lookahead.

The score of a state is ``h``, the per-type assignment of modules to goal entries
(``search.Assignment``: scipy's ``linear_sum_assignment`` for types whose entries ask for a
facing, a count for the others, where the assignment is trivial). From each state the planner
tries, in order: the moves that lower ``h`` (most first; ties go to the move that leaves the
fewest misplaced modules pinned, i.e. unable to move because they hold the structure together
or are enclosed, then the fewest goal cells blocked by a wrong module, out of reach or sealed
(empty with every neighbour occupied, so R7 keeps it empty)); if
there are none, the nearest path of at most ``lookahead`` moves to a lower ``h``
(``search.best_first``, ``local_budget`` expansions, moving only misplaced modules and those
that may have to make way); then the ``sideways`` best other moves by the same order (none by
default, one in the last restart). It commits to the first option and backtracks to the next option of the previous
state when a state has none left. With a model that has a dearer check of the moves committed
to, ``confirmed`` (``feasibility.ArmAwareModel``: the handling's transfer planning), the options
whose moves it confirms come first among the first ``CONFIRMED_OPTIONS``, the rejected ones last; with
a model that ``keeps_cells_open`` (arm-aware, large structures), a checked move that would leave an
empty goal cell with at most one free side (one fewer than before) is preceded by a confirmed move into that cell (or an
exchange: a placed module of its type moves in, the mover takes its place), else deferred like a
rejected one (``_Greedy.closing``, ``_Greedy.openings``). Visited states are never entered again (cycle avoidance; with
``keeps_cells_open`` a path may pass through one, its end may not),
plans never exceed ``move_budget``, and the planner stops with ``move_budget``,
``node_budget``, ``time_budget`` or ``stuck`` (every option tried) rather than looping; an
unsolved result carries the partial plan it stopped on (empty when it backtracked to the start).
A solved plan is shortened by ``shorten.shorten`` (pairs of moves merged while legal).
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from reconfig.core.successors import MoveModel
from reconfig.core.task import Task
from reconfig.plan.search import Assignment, PlanResult, best_first
from reconfig.plan.shorten import shorten


class _Tiebreak:
    """Secondary scores of a state (pinned misplaced modules, blocked or unreachable goal cells)
    and the modules a lookahead may move."""

    def __init__(self, model: MoveModel, h: Assignment):
        self.model = model
        self.h = h
        self.origin = model.encode((0, 0, 0))
        self.goal_cells = [c for c in model.goal if c != self.origin]
        self.goal_set = set(self.goal_cells)

    def movers(self, cells, key) -> set[int]:
        """Modules worth moving in a lookahead: the misplaced ones, and the placed ones next to a
        pinned misplaced module or to an unsatisfied goal cell (they may have to make way)."""
        model, h = self.model, self.h
        at = {model.split_element(e)[2]: e for e in key}
        index = {c: m for m, c in enumerate(cells)}
        misplaced = {m for m in range(1, model.n) if not h.satisfies(at[cells[m]])}
        spots = [cells[m] for m in misplaced & model.immovable(cells)]
        spots += [c for c in model.goal if c != self.origin and not (c in at and h.satisfies(at[c]))]
        near = {index[n] for c in spots for n in model.neighbours[c] if n in index}
        return misplaced | (near - {0})

    def targets(self, cells, key) -> set[int]:
        """Cells a lookahead on a large structure may move modules to: the unsatisfied goal cells
        and the cells next to them or to a pinned misplaced module (to make way, bridge a gap
        or free a module)."""
        model, h = self.model, self.h
        at = self.at(key)
        spots = [c for c in self.goal_cells if not (c in at and self.h.satisfies(at[c]))]
        out = set(spots)
        spots += [cells[m] for m in model.immovable(cells) if m and not h.satisfies(at[cells[m]])]
        out.update(n for c in spots for n in model.neighbours[c] if n >= 0)
        return out

    def at(self, key) -> dict[int, int]:
        """Cell -> identity code of the module on it (module 0 left out, as in keys)."""
        return {self.model.split_element(e)[2]: e for e in key}

    def _poor(self, cell, at) -> int:
        """1 if goal cell ``cell`` holds a wrong module, or is empty with no module next to it or
        with modules on every side (sealed: no move can fill it, R7)."""
        if cell in at:
            return 1 - self.h.satisfies(at[cell])
        around = [n in at or n == self.origin for n in self.model.neighbours[cell]]
        return int(not any(around) or all(around))

    def _pinned(self, cells, at) -> int:
        return sum(1 for m in self.model.immovable(cells) if m and not self.h.satisfies(at[cells[m]]))

    def __call__(self, cells, key) -> tuple[int, int]:
        at = self.at(key)
        return self._pinned(cells, at), self.poor(at)

    def poor(self, at) -> int:
        return sum(self._poor(c, at) for c in self.goal_cells)

    def after_move(self, cells, at, poor: int, i: int, cell: int, element: int) -> tuple[int, int]:
        """The scores after module ``i`` moves to ``cell`` (identity code ``element``), from the
        state's ``at`` and ``poor``: only goal cells next to the two cells change their share."""
        old = cells[i]
        child_at = dict(at)
        del child_at[old]
        child_at[cell] = element
        nb = self.model.neighbours
        near = self.goal_set.intersection((old, cell, *nb[old], *nb[cell]))
        poor += sum(self._poor(c, child_at) - self._poor(c, at) for c in near)
        return self._pinned(cells[:i] + (cell,) + cells[i + 1:], child_at), poor


class _Greedy:
    """One greedy run: the options of each state and the backtracking loop."""

    def __init__(self, task: Task, lookahead: int, local_budget: int, sideways: int, escapes: int, deadline, rng,
                 rank_limit: int, focus_above: int, model: MoveModel | None = None):
        self.model = MoveModel(task) if model is None else model
        self.h = Assignment(self.model)
        self.tiebreak = _Tiebreak(self.model, self.h)
        self.lookahead, self.local_budget, self.deadline = lookahead, local_budget, deadline
        self.sideways, self.escapes, self.rng, self.rank_limit = sideways, escapes, rng, rank_limit
        self.focus_above = focus_above
        #: Fill a goal cell before a move closes it (``openings``): the model's
        #: ``keeps_cells_open`` (``feasibility.ArmAwareModel`` on large structures), else off.
        self.keeps_cells_open = self.model.keeps_cells_open
        #: Goal cells whose ``openings`` all failed once (not offered again: a rule of thumb,
        #: the cell is only getting more enclosed).
        self.unopened: set[int] = set()
        self.visited: set[tuple[int, ...]] = set()
        self.goal_cells: dict[int, list[int]] = {}
        for cell, (type_id, _facing) in self.model.goal.items():
            self.goal_cells.setdefault(type_id, []).append(cell)
        self.expansions = self.generated = 0

    def options(self, cells, rots, key, value, skip=frozenset()):
        """Paths to try from a state, best first, made as they are asked for (module docstring).
        The lookahead enters neither visited states nor those in ``skip`` as it is when asked
        (``_confirmed_first`` adds the states its rejected moves lead to: heldout-n64 task 10,
        where the lookahead offered module 11's rejected move again, not module 60's move
        first, after which 11's freeing passes)."""
        model, h = self.model, self.h
        self.expansions += 1
        scored = []
        # A child's h depends on the mover's type and facing, whether it leaves a goal cell of its
        # type (and which), and its new identity: many movers share one value (exact).
        values: dict[tuple[int, int, int], float] = {}
        goal, types = model.goal, model.type_ids
        # Without sideways moves only the moves that may lower h are needed (_may_lower).
        for action, cell, rot in model.successors(cells, rots, None if self.sideways else self._may_lower(cells)):
            i = action[0]
            here = cells[i]
            old, new = model.element(i, here, rots[i]), model.element(i, cell, rot)
            entry = goal.get(here)
            tag = (old - here, here if entry is not None and entry[0] == types[i] else -1, new)
            hc = values.get(tag)
            if hc is None:
                hc = values[tag] = h.child_value(key, value, old, new)
            scored.append((hc, action, old, new))
        self.generated += len(scored)
        children = [(hc, action) for hc, action, old, new in scored
                    if (hc < value or self.sideways) and MoveModel.replace_element(key, old, new) not in self.visited]
        better = [c for c in children if c[0] < value]
        yield from ((a,) for a in self._ranked(cells, rots, key, better))
        for _escape in range(self.escapes if self.lookahead > 1 else 0):
            out = best_first(model, h, (cells, rots, key), target=value - 1, node_budget=self.local_budget,
                             deadline=self.deadline, max_depth=self.lookahead,
                             avoid=self.visited | skip if skip else self.visited,
                             movers=self.tiebreak.movers,
                             targets=self.tiebreak.targets if model.n > self.focus_above else None)
            self.expansions += out.expansions
            self.generated += out.generated
            if out.status != "solved":
                break
            yield out.actions
        level = [c for c in children if c[0] >= value]
        if level:
            best_h = min(c[0] for c in level)
            yield from ((a,) for a in self._ranked(cells, rots, key, [c for c in level if c[0] == best_h])[: self.sideways])

    def _may_lower(self, cells):
        """``wanted(i)`` for ``MoveModel.moves``: the targets where moving module ``i`` may lower
        ``h`` (``search.Assignment``): the goal cells of its type, or, with rolls, every target
        when it sits on one of them (it may leave a cell it faces wrongly on). Without rolls a
        module that leaves for a cell off its type's goal cells raises its costs or keeps them."""
        goal, types, by_type = self.model.goal, self.model.type_ids, self.goal_cells
        roll = self.model.n_rolls > 1

        def wanted(i):
            here = goal.get(cells[i]) if roll else None
            return None if here is not None and here[0] == types[i] else by_type.get(types[i], ())

        return wanted

    def closing(self, cells, rots, action) -> list[int]:
        """The empty goal cells next to ``action``'s target cell that it leaves at most one free
        side, fewer than before (two to one, or one to none: heldout-n64 task 3's (-2, 0, -1) had
        one from the start), those in ``unopened`` left out."""
        model = self.model
        after = model.apply(cells, rots, action)[0]
        before_set, after_set, nb = set(cells), set(after), model.neighbours
        closed = []
        for y in nb[after[action[0]]]:
            if y < 0 or y not in model.goal or y in after_set or y in self.unopened:
                continue
            free_after = sum(n not in after_set for n in nb[y])
            if free_after <= 1 and free_after < sum(n not in before_set for n in nb[y]):
                closed.append(y)
        return closed

    def openings(self, cells, rots, value, goal_cells):
        """Paths that fill one of ``goal_cells`` first (cells a move would close): a move into
        it of a module of its type that lowers ``h`` (below ``value``, the state's), each
        followed by its ``exchanges``; at most ``OPENINGS`` in all."""
        return itertools.islice(self._openings(cells, rots, value, goal_cells), self.OPENINGS)

    #: Paths ``openings`` offers per move that closes goal cells.
    OPENINGS = 3

    def _openings(self, cells, rots, value, goal_cells):
        model, h = self.model, self.h
        for y in goal_cells:
            type_id = model.goal[y][0]
            for m in range(1, model.n):
                if model.type_ids[m] != type_id:
                    continue
                move = _move_into(model, cells, rots, m, y)
                if move is None or h.value(model.key(*model.apply(cells, rots, move))) >= value:
                    continue
                yield (move,)
                yield from self.exchanges(cells, rots, move)

    def exchanges(self, cells, rots, action):
        """Two-move paths in place of ``action`` (a move into a cell): another module ``p`` of
        the mover's type, on a goal cell it satisfies, moves into the target cell, then the
        mover onto ``p``'s cell, where both moves are the model's and the pair leaves ``h`` as
        low as ``action``; nearest ``p`` first, at most ``EXCHANGES`` (heldout-n64 task 1: the
        antenna the assignment sends into (0, 2, 0) is one the arm cannot carry there)."""
        model, h = self.model, self.h
        i = action[0]
        moved = model.apply(cells, rots, action)
        target, bound = moved[0][i], h.value(model.key(*moved))
        at = self.tiebreak.at(model.key(cells, rots))
        where = np.array(model.decode(target))
        placed = sorted((float(np.abs(np.array(model.decode(cells[p])) - where).sum()), p) for p in range(1, model.n)
                        if p != i and model.type_ids[p] == model.type_ids[i] and h.satisfies(at[cells[p]]))
        found = 0
        for _d, p in placed:
            if found >= self.EXCHANGES:
                return
            first = _move_into(model, cells, rots, p, target)
            if first is None:
                continue
            mid = model.apply(cells, rots, first)
            second = _move_into(model, *mid, i, cells[p])
            if second is None or h.value(model.key(*model.apply(*mid, second))) > bound:
                continue
            found += 1
            yield first, second

    #: Exchanges (``exchanges``) tried per move.
    EXCHANGES = 3

    def sealed(self, cells) -> list[int]:
        """The empty goal cells with every side taken (R7 keeps them empty; heldout-n64 task 8's
        (1, 0, 0), next to the core, from the start), those in ``unopened`` left out."""
        occupied, nb = set(cells), self.model.neighbours
        return [y for y in self.tiebreak.goal_cells
                if y not in occupied and y not in self.unopened and all(n in occupied for n in nb[y])]

    def unsealings(self, cells, rots, value, goal_cells):
        """Paths that fill one of the sealed ``goal_cells``: open, fill, close (``_around``, the
        middle move a module of the cell's type moving in); at most ``UNSEALINGS`` in all."""
        model = self.model

        def fill(y):
            return lambda mid, b: (_move_into(model, *mid, m, y) for m in range(1, model.n)
                                   if model.type_ids[m] == model.goal[y][0] and m != b)

        return self._turns(cells, rots, value, [(y, fill(y)) for y in goal_cells])

    def freeings(self, cells, rots, value, movers):
        """Paths that move one of ``movers`` (modules with at most one free side, whose moves
        ``confirmed`` rejected; heldout-n64 task 10: module 11 on a goal cell next to the core)
        to one of its type's goal cells it does not stand on: open, move, close (``_around``,
        the middle move the mover's, which a ``handling.target_cell`` entry of the model's
        ``forbidden`` does not exclude: the path opens the mover's side and each of its moves is
        confirmed; heldout-n64 task 10: module 11 failed twice into (-1, 3, -1), which forbade
        the cell, the freeing's middle move included);
        at most ``UNSEALINGS`` in all. They are asked of every state where the mover's moves
        are rejected, not only the first (heldout-n64 task 10: module 11's failed before module
        60's move and passed after it)."""
        model, occupied = self.model, set(cells)

        def free(p):
            goals = [y for y in self.goal_cells.get(model.type_ids[p], ()) if y != cells[p]]
            return lambda mid, _b: (_move_into(model, *mid, p, y, cell_rule=False) for y in goals if y not in occupied)

        return self._turns(cells, rots, value, [(cells[p], free(p)) for p in movers
                                                 if sum(n not in occupied for n in model.neighbours[cells[p]]) <= 1])

    def reliefs(self, cells, rots, value, movers, targets):
        """``freeings`` of ``movers``, then ``unsealings`` of those of ``targets`` (the cells
        rejected moves went into) that are empty goal cells with at most one free side, those in
        ``unopened`` left out (heldout-n64 task 10: once module 11 was freed, module 60's move
        into the cell it had left next to the core, one side free, was rejected)."""
        occupied, nb = set(cells), self.model.neighbours
        enclosed = [y for y in dict.fromkeys(targets) if y in self.model.goal and y not in occupied
                    and y not in self.unopened and sum(n not in occupied for n in nb[y]) <= 1]
        return itertools.chain(self.freeings(cells, rots, value, movers), self.unsealings(cells, rots, value, enclosed))

    def _turns(self, cells, rots, value, sites):
        """``_around`` of every ``(cell, middle)`` of ``sites`` and neighbour of the cell, the
        neighbours taking turns (the side opened matters most to the arm), at most
        ``UNSEALINGS``."""
        paths = (self._around(cells, rots, value, y, n, middle) for y, middle in sites for n in self.model.neighbours[y])
        turns = itertools.chain.from_iterable(itertools.zip_longest(*paths))
        return itertools.islice((p for p in turns if p is not None), self.UNSEALINGS)

    #: Paths ``unsealings`` (and ``freeings``) offer per state.
    UNSEALINGS = 6

    def _around(self, cells, rots, value, y, n, middle):
        """Open, move, close around cell ``y``: the movable module ``b`` on its neighbour ``n``
        moves out (to one of its targets, nearest ``n`` first, not the cell beyond ``n``, which
        the tool passes through), then the first of ``middle(state, b)`` (moves, None where
        there is none), then ``b`` back onto ``n`` if it satisfied it there; a path is kept when
        it leaves ``h`` below ``value``, one per out-move."""
        model, h = self.model, self.h
        occupied = {c: m for m, c in enumerate(cells)}
        b = occupied.get(n, 0)
        if not b or b in model.immovable(cells):
            return
        at = self.tiebreak.at(model.key(cells, rots))
        back_needed = bool(h.satisfies(at[n]))
        where, beyond = np.array(model.decode(n)), model.neighbours[n][model.neighbours[y].index(n)]
        outs = sorted((float(np.abs(np.array(model.decode(t)) - where).sum()), k, a)
                      for k, (a, t, _q) in enumerate(model.successors(cells, rots, lambda i: None if i == b else ()))
                      if t != beyond)
        for _d, _k, out in outs:
            mid = model.apply(cells, rots, out)
            for step in middle(mid, b):
                if step is None:
                    continue
                path, here = (out, step), model.apply(*mid, step)
                if back_needed:
                    back = _move_into(model, *here, b, n)
                    if back is None:
                        continue
                    path, here = path + (back,), model.apply(*here, back)
                if h.value(model.key(*here)) < value:
                    yield path
                    break

    def _ranked(self, cells, rots, key, scored_actions):
        """Actions by their ``h``, then by the tiebreak scores of their results, then at random
        (restarts) or in generation order (first attempt). Tiebreak scores cost O(N) each, so
        past ``rank_limit`` actions only the first ``rank_limit`` by ``h`` (then generation
        order) get them, and the rest follow in that order."""
        model, tiebreak = self.model, self.tiebreak
        at = tiebreak.at(key)
        poor = tiebreak.poor(at)

        def order(item):
            child_cells, child_rots = model.apply(cells, rots, item[1])
            i = item[1][0]
            noise = 0.0 if self.rng is None else self.rng.random()
            element = model.element(i, child_cells[i], child_rots[i])
            return item[0], tiebreak.after_move(cells, at, poor, i, child_cells[i], element), noise

        if len(scored_actions) <= self.rank_limit:
            return [a for _h, a in sorted(scored_actions, key=order)]
        items = sorted(scored_actions, key=lambda item: item[0])
        head, tail = items[: self.rank_limit], items[self.rank_limit:]
        return [a for _h, a in sorted(head, key=order)] + [a for _h, a in tail]


def greedy(
    task: Task,
    *,
    lookahead: int = 6,
    local_budget: int | None = None,
    restarts: int = 4,
    sideways: int = 0,
    escapes: int = 3,
    rank_limit: int | None = None,
    focus_above: int = 16,
    seed: int = 0,
    move_budget: int | None = None,
    node_budget: int | None = None,
    time_budget: float | None = None,
    model: MoveModel | None = None,
) -> PlanResult:
    """Plan greedily (module docstring) with the moves of ``model`` (default ``MoveModel(task)``). Attempt 0 breaks the last ties in move order; when it
    fails, up to ``restarts`` more attempts break them at random (``seed``), each with at most
    ``10 * local_budget`` expansions, the last one also allowed one sideways move per state. ``move_budget`` defaults to ``4 * N + 2 * h(start)``;
    ``node_budget`` (all attempts, lookahead included) to ``10 * local_budget * (restarts + 1)``.
    ``local_budget`` defaults to ``max(300, 4 * N)`` (a lookahead on a larger structure has more
    modules and cells to try). ``rank_limit`` (default ``max(32, 8192 // N)``) caps the improving moves that get tiebreak
    scores; structures of more than ``focus_above`` modules get the focused lookahead
    (docs/planners.md "Greedy at large N"). A solved plan is shortened (``shorten``) unless
    ``model`` is a subclass that restricts moves (arm-aware), whose plan is kept as found."""
    if rank_limit is None:  # about the same tiebreak work per state at every N
        rank_limit = max(32, 8192 // task.n_modules)
    if local_budget is None:
        local_budget = max(300, 4 * task.n_modules)
    if lookahead < 1 or sideways < 0 or restarts < 0 or rank_limit < 1:
        raise ValueError("lookahead must be >= 1, sideways >= 0, restarts >= 0 and rank_limit >= 1")
    start = time.perf_counter()
    deadline = None if time_budget is None else start + time_budget
    nodes = node_budget if node_budget is not None else 10 * local_budget * (restarts + 1)
    rng = np.random.default_rng(seed)
    expansions = generated = 0
    for attempt in range(restarts + 1):
        last = attempt == restarts
        run = _Greedy(task, lookahead, local_budget, max(sideways, 1) if last and attempt else sideways, escapes,
                      deadline, rng if attempt else None, rank_limit, focus_above, model)
        share = nodes - expansions if last else min(nodes - expansions, 10 * local_budget)
        status, plan, h0 = _attempt(run, task, move_budget, share)
        expansions += run.expansions
        generated += run.generated
        if status in ("solved", "time_budget") or expansions >= nodes:
            break
    if status == "solved" and type(run.model) is MoveModel:  # a restricting model keeps its plan
        plan = shorten(run.model, plan)
    return PlanResult("greedy", task.name, status, plan, expansions, time.perf_counter() - start,
                      None, int(h0), generated)


def _attempt(run: _Greedy, task: Task, move_budget: int | None, nodes: int):
    """One backtracking greedy descent: ``(status, plan or partial plan, h(start))``."""
    model, h = run.model, run.h
    cells, rots = model.start()
    key = model.key(cells, rots)
    h0 = h.value(key)
    moves = move_budget if move_budget is not None else 4 * task.n_modules + 2 * int(h0)
    run.visited.add(key)
    confirm = model.confirmed  # a model's dearer check of the moves committed to, or None

    def options_of(cells, rots, key, value):
        if value <= 0:
            return iter(())
        skip = set()  # the ends of the rejected moves (filled by _confirmed_first when the model keeps cells open)
        options = run.options(cells, rots, key, value, skip)
        if confirm is None:
            return options
        keep_open = unseal = free = None
        if run.keeps_cells_open:
            keep_open = (lambda action: run.closing(cells, rots, action),  # noqa: E731
                         lambda goal_cells: run.openings(cells, rots, value, goal_cells),
                         run.unopened.update)
            unseal = (run.sealed(cells), lambda goal_cells: run.unsealings(cells, rots, value, goal_cells))
            free = lambda here_cells, here_rots, movers, targets: run.reliefs(here_cells, here_rots, value, movers, targets)  # noqa: E731
        return _confirmed_first(model, confirm, cells, rots, options, keep_open, unseal, free,
                                skip if run.keeps_cells_open else None)

    # The stack holds, per committed state: (cells, rots, key, h, path that led here, options left).
    stack = [(cells, rots, key, h0, (), options_of(cells, rots, key, h0))]
    capped = False  # an option was skipped because of the move budget

    def plan():
        return tuple(a for frame in stack for a in frame[4])

    while stack[-1][3] > 0:
        if run.expansions >= nodes:
            return "node_budget", plan(), h0
        if run.deadline is not None and time.perf_counter() > run.deadline:
            return "time_budget", plan(), h0
        cells, rots, key, value, _path, options = stack[-1]
        path = next(options, None)
        if path is None:
            if len(stack) == 1:
                return ("move_budget" if capped else "stuck"), (), h0
            stack.pop()
            continue
        if sum(len(frame[4]) for frame in stack) + len(path) > moves:
            capped = True
            continue
        entered = True
        for step, action in enumerate(path):
            cells, rots = model.apply(cells, rots, action)
            key = model.key(cells, rots)
            # above 16 modules only a path's end must be new: a freeing's neighbour moves out
            # through the state the last one left (heldout-n64 task 10: module 2 out and back
            # around module 11, then out and back again for module 60 into the cell 11 left)
            passing = run.keeps_cells_open and step < len(path) - 1
            entered = entered and (passing or key not in run.visited)
            run.visited.add(key)
        if not entered:
            continue
        value = h.value(key)
        stack.append((cells, rots, key, value, path, options_of(cells, rots, key, value)))
    return "solved", plan(), h0


#: Options of a state that ``_confirmed_first`` checks (each check costs seconds at N = 64).
CONFIRMED_OPTIONS = 3


def _move_into(model: MoveModel, cells, rots, module: int, target: int, cell_rule: bool = True):
    """The model's action moving ``module`` into cell ``target``, or None: the first of
    ``successors``, found by ``candidates`` and ``resolve`` where the model checks lazily
    (``feasibility.ArmAwareModel``: its ``StateReach``, not the JAX mask of the whole state,
    0.4 s a state at N = 64; there without ``cell_rule``, ``handling.target_cell`` entries of
    its ``forbidden`` do not exclude the move)."""
    only = lambda m: (target,) if m == module else ()  # noqa: E731
    if model.resolve is None:
        return next((a for a, t, _q in model.successors(cells, rots, only) if t == target), None)
    for item in model.candidates(cells, rots, only, cell_rule=cell_rule):
        found = model.resolve(cells, rots, item) if item[1] == target else None
        if found is not None:
            return found[0]
    return None


def _confirmed_first(model: MoveModel, confirm, cells, rots, options, keep_open=None, unseal=None, free=None,
                     rejected_ends=None):
    """``options`` (paths from the state) in their order, except that the first
    ``CONFIRMED_OPTIONS`` are checked, and those whose moves ``confirm(cells, rots, action)``
    does not all pass come last. With ``keep_open = (closing, openings, give_up)``, a checked
    one-move option that closes goal cells (``closing(action)``, ``_Greedy.closing``) is
    preceded by the first of ``openings(those cells)`` that ``confirm`` passes, or, where
    there are openings and none passes, comes last too (a closed cell is one the arm may no
    longer fill) and ``give_up(those cells)`` is called. With ``unseal = (sealed cells,
    unsealings)`` and sealed cells, the first of ``unsealings(those cells)`` that ``confirm``
    passes comes first of all, or, where none passes, ``give_up(those cells)`` is called. With
    ``free`` (``reliefs(cells, rots, movers, targets)``), the rejected options (and, where every
    checked option is rejected, the unchecked ones) are preceded by the first freeing that
    ``confirm`` passes of a rejected move's mover (or unsealing of its target cell, if enclosed),
    from the state where the move was rejected: the state's
    own for a one-move option, or after the confirmed moves before it in a longer option (that
    prefix leads the path), if any (heldout-n64 task 10: greedy came back to module 11's
    rejected move after a confirmed option led nowhere; in the replan after its failure, the
    move came second in a lookahead path, after module 60's, and only after that move did a
    freeing pass). The state each rejected move leads to is added to the set ``rejected_ends``,
    if given (``options``' ``skip``: the state's later lookahead paths do not offer the move
    again)."""
    later = []
    rejected = []  # (checked option, index of its first move confirm rejects, states before and after it)

    def rejection(path, here=(cells, rots)):
        """``(k, state before it)`` of the first move ``k`` of ``path`` (from ``here``) that
        ``confirm`` rejects, or None."""
        for k, action in enumerate(path):
            if not confirm(*here, action):
                return k, here
            here = model.apply(*here, action)
        return None

    def passes(path):
        return rejection(path) is None

    if unseal is not None and unseal[0]:
        unsealing = next((alt for alt in unseal[1](unseal[0]) if passes(alt)), None)
        if unsealing is None:
            keep_open[2](unseal[0])
        else:
            yield unsealing
    confirmed = False  # a checked option passed

    def freeing():
        """The first relief (``free``) ``confirm`` passes of the rejected moves' movers and target
        cells, each from the state where its move was rejected (after the option's confirmed
        moves before it), that prefix leading."""
        if free is None:
            return
        groups: dict[tuple, tuple] = {}  # prefix -> (state after it, movers, target cells), in order
        for path, k, before, after in rejected:
            _here, movers, targets = groups.setdefault(path[:k], (before, {}, {}))
            movers[path[k][0]] = None
            targets[after[0][path[k][0]]] = None
        for prefix, (here, movers, targets) in groups.items():
            found = next((alt for alt in free(*here, list(movers), list(targets)) if rejection(alt, here) is None), None)
            if found is not None:
                yield prefix + found
                return

    freed = False  # freeing asked
    for checked, path in enumerate(options):
        if checked >= CONFIRMED_OPTIONS:
            if not freed and not confirmed:  # every checked option rejected: free a mover first
                freed = True
                yield from freeing()
            yield path
            continue
        found = rejection(path)
        if found is not None:
            k, before = found
            after = model.apply(*before, path[k])
            later.append(path)
            rejected.append((path, k, before, after))
            if rejected_ends is not None:
                rejected_ends.add(model.key(*after))
            continue
        closed = keep_open[0](path[0]) if keep_open is not None and len(path) == 1 else []
        openings = list(keep_open[1](closed)) if closed else []
        if openings:
            opening = next((alt for alt in openings if passes(alt)), None)
            if opening is None:
                keep_open[2](closed)
                later.append(path)
                continue
            yield opening
        confirmed = True
        yield path
    if not freed:  # before the rejected options (a confirmed one may have led nowhere)
        yield from freeing()
    yield from later

