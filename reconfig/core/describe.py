"""A readable summary of a task, as ``reconfig task show`` prints it: modules, goal entries,
distance to goal, legal move count and ASCII layers of start and goal."""

from __future__ import annotations

import numpy as np

from reconfig.core import lattice, rules
from reconfig.core.successors import articulation_points
from reconfig.core.task import Task

#: The layered view is printed when the box around start and goal has at most this many cells.
LAYERED_VIEW_CELLS = 20_000
_LABEL_ALPHABET = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789"


def layered_view(cells: dict[tuple[int, int, int], str], lo, hi) -> list[str]:
    """ASCII layers (one per z, top first) of a map from cell to a one-character label,
    over the box ``lo..hi``."""
    lines = []
    for z in range(hi[2], lo[2] - 1, -1):
        lines.append(f"z = {z}")
        for y in range(hi[1], lo[1] - 1, -1):
            row = "".join(cells.get((x, y, z), ".") for x in range(lo[0], hi[0] + 1))
            lines.append(f"  y={y:+d} {row}")
    return lines


def _labels(task) -> dict[str, str]:
    """One distinct printable character per type: its initial upper-cased where free, else the
    next free one of A-Z, a-z, 0-9, then of the Unicode code points after them."""
    labels, used = {}, {"."}
    spare = iter(_LABEL_ALPHABET)
    code = 0xC0
    for t in task.types:
        first = t[0].upper()
        ch = first if len(first) == 1 and first.isprintable() and not first.isspace() and first not in used else None
        while ch is None or ch in used:
            ch = next(spare, None)
            if ch is None:
                ch, code = chr(code), code + 1
                ch = ch if ch.isprintable() and not ch.isspace() else None
        labels[t] = ch
        used.add(ch)
    return labels


def _cells(positions) -> list[tuple[int, int, int]]:
    return [tuple(int(x) for x in p) for p in positions]


def satisfied_entries(task, state) -> list[bool]:
    """``rules.entry_satisfied`` of every goal entry, in time linear in N."""
    at = {c: m for m, c in enumerate(_cells(state.positions))}
    out = []
    for e in task.goal:
        m = at.get(e.pos)
        out.append(m is not None and task.module_types[m] == e.type
                   and (e.facing is None or rules.facing(task, state, m) == e.facing))
    return out


def legal_move_count(task, state) -> int:
    """Number of legal actions, ``rules.legal_mask(task, state).sum()``, in time linear in N.

    A move of ``i`` to an empty in-bounds cell ``t`` next to the structure is legal from every
    neighbour ``j != i`` of ``t`` (one face of ``j`` points at ``t``) when ``i`` may move (R1,
    R5, R6) and ``t`` keeps a free neighbour without ``i`` (R7): an open ``t`` (a free neighbour
    already) always does, an enclosed one (six occupied neighbours) only when ``i`` is one of them.
    """
    cells = _cells(state.positions)
    at = {c: m for m, c in enumerate(cells)}
    steps = [tuple(int(x) for x in n) for n in lattice.FACE_NORMALS]

    def near(c):
        return [(c[0] + a, c[1] + b, c[2] + d) for a, b, d in steps]

    adjacency = [[at[n] for n in near(c) if n in at] for c in cells]
    stuck = articulation_points(adjacency) | {m for m, a in enumerate(adjacency) if len(a) == 6} | {0}
    targets = {n for c in cells for n in near(c) if n not in at and max(map(abs, n)) <= task.bounds}
    open_ = {t: any(n not in at for n in near(t)) for t in targets}
    anchors_of_open = sum(sum(n in at for n in near(t)) for t, o in open_.items() if o)
    total = 0
    for i in range(1, len(cells)):
        if i in stuck:
            continue
        beside = [open_[n] for n in near(cells[i]) if n in open_]
        total += anchors_of_open - sum(beside) + 5 * (len(beside) - sum(beside))
    return total * task.n_rolls


def describe(task: Task) -> str:
    """The summary of ``task`` (its start state against its goal), lines joined by newlines."""
    state = rules.State.of(task)
    labels = _labels(task)
    out = []
    satisfied = satisfied_entries(task, state)
    out.append(f"task {task.name}: {task.n_modules} modules, bounds {task.bounds}, "
               f"roll actions {'on' if task.roll_actions else 'off'}")
    out.append(f"distance to goal: {len(satisfied) - sum(satisfied)} of {len(task.goal)} entries unsatisfied")
    out.append("types: " + ", ".join(
        f"{labels[t]}={t}" + ("" if f is None else f"(face {f})") for t, f in task.types.items()))
    out.append(" m  type            pos            facing")
    for m, t in enumerate(task.module_types):
        f = rules.facing(task, state, m)
        out.append(f"{m:2d}  {t:14s}  {str(task.positions[m].tolist()):13s}  "
                   f"{'-' if f is None else lattice.FACE_NAMES[f]:6s}")
    for g, e in enumerate(task.goal):
        mark = "ok" if satisfied[g] else "--"
        fac = "" if e.facing is None else f" facing {lattice.FACE_NAMES[e.facing]}"
        out.append(f"goal[{g}] {mark} {e.type} at {list(e.pos)}{fac}")
    out.append(f"legal moves now: {legal_move_count(task, state)}")
    start = {c: labels[t] for c, t in zip(_cells(task.positions), task.module_types)}
    goal = {e.pos: labels[e.type] for e in task.goal}
    pts = np.array(list(start) + list(goal))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    box = [int(x) for x in hi - lo + 1]
    if box[0] * box[1] * box[2] > LAYERED_VIEW_CELLS:
        out.append(f"layered view left out: the box around start and goal is {box[0]}x{box[1]}x{box[2]} cells "
                   f"(more than {LAYERED_VIEW_CELLS})")
        return "\n".join(out)
    left, right = layered_view(start, lo, hi), layered_view(goal, lo, hi)
    width = max((len(s) for s in left), default=0) + 4
    out.append(f"{'current':{width}s}goal")
    for a, b in zip(left + [""] * (len(right) - len(left)), right + [""] * (len(left) - len(right))):
        out.append(f"{a:{width}s}{b}")
    return "\n".join(out)
