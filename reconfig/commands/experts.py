"""``reconfig experts SUITE --source {astar,wastar,greedy,reversed_walk} --out FILE``."""

from __future__ import annotations

import numpy as np

from reconfig.core.experts import SOURCES, build_experts, save_experts
from reconfig.core.task import load_suite
from reconfig.plan.search import HEURISTICS


def register(sub) -> None:
    parser = sub.add_parser("experts", help="expert (state, action) trajectories of a suite, as NPZ")
    parser.add_argument("suite", help="suite file (reconfig-suite/1)")
    parser.add_argument("--source", choices=SOURCES, default="astar",
                        help="astar: optimal; wastar: within --weight of optimal; greedy; reversed_walk: the "
                             "suite's reversed random walks, the paper's expert (default astar)")
    parser.add_argument("--out", "-o", required=True, help="expert file to write (.npz)")
    parser.add_argument("--weight", type=float, default=None, help="wastar weight w >= 1 (default 2)")
    parser.add_argument("--heuristic", choices=HEURISTICS, default=None, help="A* heuristic (default assignment)")
    parser.add_argument("--node-budget", type=int, default=None, help="per task: stop after this many expansions")
    parser.add_argument("--time-budget", type=float, default=None, help="per task: stop after this many seconds")
    parser.set_defaults(run=run)


def run(args) -> int:
    from reconfig.cli import InputError

    name, entries = load_suite(args.suite)
    given = {"weight": args.weight, "heuristic": args.heuristic, "node_budget": args.node_budget,
             "time_budget": args.time_budget}
    options = {k: v for k, v in given.items() if v is not None}
    if options and args.source == "reversed_walk":
        raise InputError(f"--source reversed_walk takes no planner options (got {', '.join(options)})")

    def progress(t, entry, actions):
        walk = "-" if entry.reference_plan is None else len(entry.reference_plan)
        got = "unsolved" if actions is None else f"{len(actions)} moves"
        print(f"[{t + 1}/{len(entries)}] {entry.task.name}: {args.source} {got} (reversed walk {walk})", flush=True)

    try:
        data = build_experts(name, entries, args.source, options, progress)
    except ValueError as err:
        raise InputError(str(err)) from None
    save_experts(data, args.out)
    a = data.arrays
    solved = a["solved"]
    ref = a["reference_lengths"]
    both = solved & (ref >= 0)
    line = f"wrote {args.out}: {data.n_tasks} tasks, {int(solved.sum())} solved, {data.n_steps} steps"
    if solved.any():
        line += f", mean length {a['lengths'][solved].mean():.2f}"
    if both.any():
        line += (f"; on the {int(both.sum())} tasks with a reversed walk: {args.source} "
                 f"{a['lengths'][both].mean():.2f} vs walk {ref[both].mean():.2f} moves "
                 f"(ratio {np.mean(a['lengths'][both] / np.maximum(ref[both], 1)):.2f})")
    print(line)
    return 0 if solved.all() else 1
