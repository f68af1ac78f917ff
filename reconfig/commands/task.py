"""``reconfig task random`` and ``reconfig task show``."""

from __future__ import annotations

from reconfig.commands.errors import InputError
from reconfig.core import generate, rules
from reconfig.core.describe import describe
from reconfig.core.task import MAX_BOUNDS, load_task, max_modules, save_task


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
    if not 1 <= args.modules <= max_modules():
        raise InputError(f"--modules: must be 1..{max_modules()} (RECONFIG_MAX_MODULES), got {args.modules}")
    if args.depth < 0 or not 0 <= args.bounds <= MAX_BOUNDS:
        raise InputError(f"--depth must be non-negative and --bounds 0..{MAX_BOUNDS}")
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


def run_show(args) -> int:
    print(describe(load_task(args.task)))
    return 0
