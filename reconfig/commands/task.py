"""``reconfig task random`` and ``reconfig task show``."""

from __future__ import annotations

import numpy as np

from reconfig import generate, lattice, rules
from reconfig.task import load_task, save_task


def register(sub) -> None:
    parser = sub.add_parser("task", help="make or inspect task files")
    tsub = parser.add_subparsers(dest="task_command", metavar="ACTION", required=True)

    rnd = tsub.add_parser("random", help="generate a random task")
    rnd.add_argument("--modules", "-n", type=int, default=8, help="number of modules N (default 8)")
    rnd.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    rnd.add_argument("--kind", choices=("scramble", "independent", "paper"), default="scramble",
                     help="scramble: f random moves from a random goal (paper); independent: unrelated "
                          "random start and goal; paper: 16 modules of 16 functions")
    rnd.add_argument("--depth", "-f", type=int, default=10, help="scramble depth f (default 10)")
    rnd.add_argument("--bounds", type=int, default=8, help="lattice bounds (default 8)")
    rnd.add_argument("--roll-actions", action="store_true", help="allow quarter-turn rolls")
    rnd.add_argument("--out", "-o", required=True, help="task file to write")
    rnd.set_defaults(run=run_random)

    show = tsub.add_parser("show", help="summarise a task: modules, distance to goal, layered view")
    show.add_argument("task", help="task file")
    show.set_defaults(run=run_show)


def run_random(args) -> int:
    from reconfig.cli import InputError

    if args.modules < 1:
        raise InputError(f"--modules: must be at least 1, got {args.modules}")
    if args.depth < 0 or args.bounds < 0:
        raise InputError("--depth and --bounds must be non-negative")
    if args.kind == "paper":
        entry = generate.paper_task(args.seed, args.depth, roll_actions=args.roll_actions)
    else:
        entry = generate.make_suite(args.kind, args.modules, 1, args.seed, depth=args.depth,
                                    bounds=args.bounds, roll_actions=args.roll_actions)[0]
    save_task(entry.task, args.out)
    state = rules.State.of(entry.task)
    print(f"wrote {args.out}: {entry.task.name}, {entry.task.n_modules} modules, "
          f"distance to goal {rules.distance(entry.task, state)}")
    return 0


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
    labels = {}
    for t in task.types:
        ch = t[0].upper()
        while ch in labels.values():
            ch = chr(ord(ch) + 1) if ch != "Z" else "a"
        labels[t] = ch
    return labels


def run_show(args) -> int:
    task = load_task(args.task)
    state = rules.State.of(task)
    labels = _labels(task)
    print(f"task {task.name}: {task.n_modules} modules, bounds {task.bounds}, "
          f"roll actions {'on' if task.roll_actions else 'off'}")
    print(f"distance to goal: {rules.distance(task, state)} of {len(task.goal)} entries unsatisfied")
    print("types: " + ", ".join(
        f"{labels[t]}={t}" + ("" if f is None else f"(face {f})") for t, f in task.types.items()))
    print(" m  type            pos            facing")
    for m, t in enumerate(task.module_types):
        f = rules.facing(task, state, m)
        print(f"{m:2d}  {t:14s}  {str(task.positions[m].tolist()):13s}  "
              f"{'-' if f is None else lattice.FACE_NAMES[f]:6s}")
    for g, e in enumerate(task.goal):
        mark = "ok" if rules.entry_satisfied(task, state, g) else "--"
        fac = "" if e.facing is None else f" facing {lattice.FACE_NAMES[e.facing]}"
        print(f"goal[{g}] {mark} {e.type} at {list(e.pos)}{fac}")
    legal = int(rules.legal_mask(task, state).sum())
    print(f"legal moves now: {legal}")
    start = {tuple(int(x) for x in p): labels[t] for p, t in zip(task.positions, task.module_types)}
    goal = {e.pos: labels[e.type] for e in task.goal}
    pts = np.array(list(start) + list(goal))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    left, right = layered_view(start, lo, hi), layered_view(goal, lo, hi)
    width = max((len(s) for s in left), default=0) + 4
    print(f"{'current':{width}s}goal")
    for a, b in zip(left + [""] * (len(right) - len(left)), right + [""] * (len(left) - len(right))):
        print(f"{a:{width}s}{b}")
    return 0
