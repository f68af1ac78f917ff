"""``reconfig experts SUITE --source {astar,wastar,greedy,reversed_walk} --out FILE``, and
``build_experts``: the expert data of a suite from a planner of the registry or its reversed walks."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from reconfig.commands import planners
from reconfig.commands.errors import InputError
from reconfig.core.experts import SOURCES, ExpertData, experts_from_plans, save_experts
from reconfig.core.io import FormatError
from reconfig.core.task import SuiteEntry, load_suite
from reconfig.plan.search import HEURISTICS


def _plan_for(entry: SuiteEntry, source: str, options: dict):
    if source == "reversed_walk":
        if entry.reference_plan is None:
            raise FormatError(f"{entry.task.name}: no reference_plan (reversed random walk) in the suite")
        return entry.reference_plan
    result = planners.plan(entry.task, source, **options)
    return result.actions if result.solved else None


def build_experts(
    suite_name: str,
    entries: Sequence[SuiteEntry],
    source: str,
    options: dict | None = None,
    progress: Callable[[int, SuiteEntry, tuple | None], None] | None = None,
) -> ExpertData:
    """Trajectories of every suite entry from ``source`` (one of ``SOURCES``); ``options`` go to
    the planner; ``progress(t, entry, actions or None)`` is called after each task."""
    if source not in SOURCES:
        raise ValueError(f"unknown expert source {source!r} (choose from {', '.join(SOURCES)})")
    plans = []
    for t, entry in enumerate(entries):
        plans.append(_plan_for(entry, source, options or {}))
        if progress is not None:
            progress(t, entry, plans[-1])
    return experts_from_plans(suite_name, entries, source, plans)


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
