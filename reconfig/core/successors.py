"""Fast move generation for the search planners, equal to ``rules.legal_mask`` (tested).

A search state is a pair of tuples ``(cells, rotations)``: per module an integer cell code
(``MoveModel.encode``) and a rotation index into ``lattice.ROTATIONS``. Its identity for
duplicate detection is ``MoveModel.key``: the sorted codes of ``(type, facing, cell)`` of the
movable modules, so interchangeable modules (same type and, for types with a functional face,
same facing) are merged. The merge is exact: which cells a module can reach does not depend on
the rotation of the module it docks onto, and the facing after a roll depends on the facing
before it, not on the rest of the rotation.
"""

from __future__ import annotations

import bisect

import numpy as np

from reconfig.core import lattice
from reconfig.core.task import Task

_FACE_DIRECTION = lattice.FACE_DIRECTION.tolist()
_ROLL = lattice.ROLL.tolist()
#: ``_FACE_TOWARD[q][d]``: the body face that points along world direction ``d`` under rotation ``q``.
_FACE_TOWARD = lattice.BODY_FACE.tolist()
#: Facings are coded 0..6: 0 for orientation-free modules, 1 + world direction otherwise.
_FACING_CODES = 7
_NORMALS = lattice.FACE_NORMALS.tolist()
#: ``_OPPOSITE[d]``: the direction opposite to ``d``.
_OPPOSITE = [_NORMALS.index([-v for v in n]) for n in _NORMALS]
#: States whose immovable modules ``MoveModel`` remembers (a greedy state, its lookahead and the
#: tiebreaks of its children ask for the same states several times).
_STUCK_CACHE = 4096


class NeighbourCodes(dict):
    """Cell code -> the codes of its six neighbours in face order (-1 outside the bounds),
    computed on first use. Memory grows with the cells a planner touches (the structure and the
    cells next to it), not with the ``(2 * bounds + 1) ** 3`` cells of the box."""

    def __init__(self, bounds: int):
        super().__init__()
        self.bounds = bounds
        self.side = 2 * bounds + 1

    def __missing__(self, code: int) -> tuple[int, ...]:
        b, s = self.bounds, self.side
        x, y, z = code // (s * s) - b, (code // s) % s - b, code % s - b
        out = []
        for dx, dy, dz in _NORMALS:
            nx, ny, nz = x + dx, y + dy, z + dz
            inside = max(abs(nx), abs(ny), abs(nz)) <= b
            out.append(((nx + b) * s + (ny + b)) * s + (nz + b) if inside else -1)
        row = self[code] = tuple(out)
        return row


def articulation_points(adjacency: list[list[int]]) -> set[int]:
    """Cut vertices of a connected undirected graph given as adjacency lists (Tarjan)."""
    n = len(adjacency)
    order = [-1] * n
    low = [0] * n
    cut: set[int] = set()
    counter = 0
    order[0] = low[0] = 0
    stack = [(0, -1, iter(adjacency[0]))]
    root_children = 0
    while stack:
        v, parent, it = stack[-1]
        advanced = False
        for w in it:
            if order[w] == -1:
                counter += 1
                order[w] = low[w] = counter
                stack.append((w, v, iter(adjacency[w])))
                if v == 0:
                    root_children += 1
                advanced = True
                break
            if w != parent:
                low[v] = min(low[v], order[w])
        if advanced:
            continue
        stack.pop()
        if parent >= 0:
            low[parent] = min(low[parent], low[v])
            if parent != 0 and low[v] >= order[parent]:
                cut.add(parent)
    if root_children > 1:
        cut.add(0)
    return cut


class MoveModel:
    """Integer-coded states, their merged identity, and the legal moves of one task."""

    # Hooks a restricting model (``feasibility.ArmAwareModel``) defines; the searches ask them.
    #: ``resolve(cells, rotations, item)``: A*'s lazy check of a pushed child (``search``), or None.
    resolve = None
    #: ``confirmed(cells, rotations, action)``: a dearer check of the moves greedy commits to, or None.
    confirmed = None
    #: Whether greedy fills an empty goal cell before a move leaves it one free side or none.
    keeps_cells_open = False

    def __init__(self, task: Task):
        self.task = task
        self.n = task.n_modules
        self.bounds = task.bounds
        self.side = 2 * task.bounds + 1
        self.n_cells = self.side**3
        self.n_rolls = task.n_rolls
        self.neighbours = NeighbourCodes(task.bounds)
        self._stuck: dict[tuple[int, ...], frozenset[int]] = {}  # cells -> immovable modules (memo)
        self.type_ids = task.type_ids().tolist()
        faces = task.functional_faces()
        #: Functional body face of each module, -1 for orientation-free modules.
        self.faces = [int(faces[t]) for t in self.type_ids]
        names = task.type_names
        #: Goal entries by cell code: (type id, required world facing or -1 for any).
        self.goal = {
            self.encode(e.pos): (names.index(e.type), -1 if e.facing is None else e.facing) for e in task.goal
        }

    # -- coding --------------------------------------------------------------------------------

    def encode(self, pos) -> int:
        b, s = self.bounds, self.side
        x, y, z = (int(v) for v in pos)
        return ((x + b) * s + (y + b)) * s + (z + b)

    def decode(self, code: int) -> tuple[int, int, int]:
        s, b = self.side, self.bounds
        return (code // (s * s) - b, (code // s) % s - b, code % s - b)

    def start(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """The task's start state."""
        return (tuple(self.encode(p) for p in self.task.positions), tuple(int(q) for q in self.task.rotations))

    def facing(self, m: int, rotation: int) -> int:
        """World direction of module ``m``'s functional face, -1 for orientation-free modules."""
        face = self.faces[m]
        return -1 if face < 0 else _FACE_DIRECTION[rotation][face]

    def element(self, m: int, cell: int, rotation: int) -> int:
        """Identity code of module ``m`` at ``cell`` with ``rotation``: type, facing, then cell."""
        return (self.type_ids[m] * _FACING_CODES + self.facing(m, rotation) + 1) * self.n_cells + cell

    def split_element(self, element: int) -> tuple[int, int, int]:
        """``(type id, facing or -1, cell)`` of an identity code."""
        tf, cell = divmod(element, self.n_cells)
        t, f = divmod(tf, _FACING_CODES)
        return t, f - 1, cell

    def type_range(self, type_id: int) -> tuple[int, int]:
        """Identity codes of a type lie in ``[low, high)``, so a key's slice of a type is contiguous."""
        return type_id * _FACING_CODES * self.n_cells, (type_id + 1) * _FACING_CODES * self.n_cells

    def key(self, cells, rotations) -> tuple[int, ...]:
        """Merged identity of a state: sorted identity codes of modules 1..N-1 (module 0 is fixed)."""
        return tuple(sorted(self.element(m, cells[m], rotations[m]) for m in range(1, self.n)))

    @staticmethod
    def replace_element(key: tuple[int, ...], old: int, new: int) -> tuple[int, ...]:
        """The key after one module's identity code changed from ``old`` to ``new``."""
        items = list(key)
        del items[bisect.bisect_left(items, old)]
        bisect.insort(items, new)
        return tuple(items)

    def positions(self, cells) -> np.ndarray:
        return np.array([self.decode(c) for c in cells], dtype=np.int64).reshape(-1, 3)

    # -- moves ---------------------------------------------------------------------------------

    def _immovable(self, cells, occupied) -> frozenset[int]:
        cells = tuple(cells)
        stuck = self._stuck.get(cells)
        if stuck is None:
            nb = self.neighbours
            adjacency = [[occupied[c] for c in nb[cell] if c in occupied] for cell in cells]
            found = articulation_points(adjacency)  # R5
            found.update(m for m, a in enumerate(adjacency) if len(a) == 6)  # R6
            found.add(0)  # R1
            if len(self._stuck) >= _STUCK_CACHE:
                self._stuck.clear()
            stuck = self._stuck[cells] = frozenset(found)
        return stuck

    def immovable(self, cells) -> frozenset[int]:
        """Modules that no action can move now (R1, R5 or R6)."""
        return self._immovable(cells, {c: m for m, c in enumerate(cells)})

    def moves(self, cells, wanted=None):
        """Legal (module, target cell) pairs with their anchors: yields ``(i, t, [(j, d), ...])``
        where module ``j`` touches ``t`` along world direction ``d`` (so ``k`` is the face of
        ``j`` pointing along ``d``). Rules R1..R7 hold for every anchor; R8 is the roll range.
        ``wanted(i)``, if given, returns None (every target of module ``i``) or the only cells
        worth trying for it; the pairs come in the same order either way."""
        nb = self.neighbours
        occupied = {c: m for m, c in enumerate(cells)}
        stuck = self._immovable(cells, occupied)
        targets: dict[int, list[tuple[int, int]]] = {}
        for j, cell in enumerate(cells):
            for d, t in enumerate(nb[cell]):
                if t >= 0 and t not in occupied:
                    targets.setdefault(t, []).append((j, d))
        # R7: out-of-bounds neighbours count as empty, as in rules.has_free_neighbour.
        open_targets = {t: any(c not in occupied for c in nb[t]) for t in targets}
        rank = None if wanted is None else {t: r for r, t in enumerate(targets)}
        for i in range(1, self.n):  # R1
            if i in stuck:
                continue
            own = cells[i]
            only = None if wanted is None else wanted(i)
            chosen = targets if only is None else sorted((t for t in only if t in rank), key=rank.__getitem__)
            for t in chosen:  # R3, R4 by construction
                if not open_targets[t] and own not in nb[t]:  # R7
                    continue
                usable = [a for a in targets[t] if a[0] != i]  # R2
                if usable:
                    yield i, t, usable

    def legal_actions(self, cells, rotations):
        """Every legal action ``(i, j, k, r)`` of the state (same set as ``rules.legal_mask``)."""
        for i, _t, anchors in self.moves(cells):
            for j, d in anchors:
                k = _FACE_TOWARD[rotations[j]][d]
                for r in range(self.n_rolls):
                    yield (i, j, k, r)

    def apply(self, cells, rotations, action) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """The state after action ``(i, j, k, r)``, assumed legal (check with ``rules``)."""
        i, j, k, r = action
        d = _FACE_DIRECTION[rotations[j]][k]
        cell = self.neighbours[cells[j]][d]
        rot = _ROLL[d][r][rotations[i]]
        return cells[:i] + (cell,) + cells[i + 1:], rotations[:i] + (rot,) + rotations[i + 1:]

    def action_to(self, cells, rotations, i: int, t: int, rotation: int):
        """A legal action that carries module ``i`` to cell ``t`` with ``rotation`` (its anchor:
        the first neighbour of ``t`` in module order, then face order), or None if none is legal."""
        occupied = {c: m for m, c in enumerate(cells)}
        if i == 0 or t < 0 or t in occupied or i in self._immovable(cells, occupied):  # R1, R3..R6
            return None
        around = self.neighbours[t]
        if all(c in occupied and c != cells[i] for c in around):  # R7
            return None
        anchors = sorted((occupied[c], _OPPOSITE[d]) for d, c in enumerate(around) if c in occupied)
        for j, d in anchors:
            if j == i:  # R2
                continue
            for r in range(self.n_rolls):  # R8
                if _ROLL[d][r][rotations[i]] == rotation:
                    return i, j, _FACE_TOWARD[rotations[j]][d], r
        return None

    def successors(self, cells, rotations, wanted=None):
        """One legal action per distinct successor identity: yields ``(action, cell, rotation)``,
        the moved module's new cell and rotation (``wanted`` as in ``moves``)."""
        roll = self.n_rolls > 1
        for i, t, anchors in self.moves(cells, wanted):
            face = self.faces[i]
            if not roll or face < 0:
                j, d = anchors[0]
                yield (i, j, _FACE_TOWARD[rotations[j]][d], 0), t, rotations[i]
                continue
            seen = set()
            for j, d in anchors:
                for r in range(4):
                    q = _ROLL[d][r][rotations[i]]
                    f = _FACE_DIRECTION[q][face]
                    if f not in seen:
                        seen.add(f)
                        yield (i, j, _FACE_TOWARD[rotations[j]][d], r), t, q
