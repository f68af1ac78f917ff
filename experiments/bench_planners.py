"""Search planners on paper-style scrambles (and independent start/goal pairs): success rate, plan
length, gap to the optimum where exact A* finishes, expansions and time, per N and depth.

    python experiments/bench_planners.py [--n 6 8 10 12 16] [--depths 4 8 16 indep] [--seeds 5]
        [--node-budget 20000] [--time-budget 10] [--out PATH]
    python experiments/bench_planners.py --suites experiments/suites/heldout-*.json [--planners greedy ...]
        [--out PATH]

CPU only (search is host work). Prints a table and writes JSON (default out/bench/planners.json)
with every run and every cell's summary. ``walk`` is the reversed random walk of the scramble
(the paper's expert); ``gap`` is the mean of ``length / optimal - 1`` over the tasks that both
the planner and exact A* solved; ``lower`` is the mean proven lower bound on the optimal length
(the assignment bound, or more from A*) and ``<=gap`` the mean of ``length / lower - 1``, which
bounds the gap to the optimum where A* cannot finish (large N).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from benchlib import git_commit  # noqa: E402

from reconfig.commands import planners
from reconfig.core import generate, rules  # noqa: E402
from reconfig.core.io import write_json_atomic  # noqa: E402
from reconfig.core.task import load_suite  # noqa: E402

#: Planner label -> (registry name, options); the budgets are added from the command line.
PLANNER_RUNS = {
    "astar": ("astar", {}),
    "astar-misplaced": ("astar", {"heuristic": "misplaced"}),
    "wastar-1.5": ("wastar", {"weight": 1.5}),
    "wastar-2": ("wastar", {"weight": 2.0}),
    "greedy": ("greedy", {}),
}


def _entries(n: int, depth: str, seeds: int):
    if depth.endswith(".json"):
        return load_suite(depth)[1]
    if depth == "indep":
        return generate.make_suite("independent", n, seeds, seed=1000)
    return generate.make_suite("scramble", n, seeds, seed=1000, depth=int(depth))


def run_cell(n: int, depth: str, seeds: int, node_budget: int, time_budget: float,
             labels: list[str] | None = None) -> list[dict]:
    """Every planner (or those in ``labels``) on every task of one (N, depth) cell; each plan is
    checked with the rules."""
    runs = []
    for entry in _entries(n, depth, seeds):
        task = entry.task
        for label, (name, options) in PLANNER_RUNS.items():
            if labels is not None and label not in labels:
                continue
            budgets = {"time_budget": time_budget} if name == "greedy" else {"node_budget": node_budget,
                                                                                "time_budget": time_budget}
            result = planners.plan(task, name, **options, **budgets)
            if result.solved and not rules.check_plan(task, result.actions).ok:
                raise AssertionError(f"{label} returned an illegal plan for {task.name}")
            runs.append({
                "n": n, "depth": Path(depth).stem if depth.endswith(".json") else depth, "task": task.name, "planner": label, "status": result.status,
                "moves": len(result.actions) if result.solved else None, "nodes": result.nodes,
                "time_s": result.time_s, "lower_bound": result.lower_bound,
                "walk": None if entry.reference_plan is None else len(entry.reference_plan),
            })
    return runs


def summarise(runs: list[dict]) -> list[dict]:
    """One row per (N, depth, planner): success, moves, gap to optimal, nodes, time."""
    optimal = {r["task"]: r["moves"] for r in runs if r["planner"] == "astar" and r["status"] == "solved"}
    rows = []
    def order(k):
        return k[0], not k[1].isdigit(), int(k[1]) if k[1].isdigit() else k[1], list(PLANNER_RUNS).index(k[2])

    keys = sorted({(r["n"], r["depth"], r["planner"]) for r in runs}, key=order)
    for n, depth, label in keys:
        cell = [r for r in runs if (r["n"], r["depth"], r["planner"]) == (n, depth, label)]
        solved = [r for r in cell if r["status"] == "solved"]
        gaps = [r["moves"] / optimal[r["task"]] - 1 for r in solved if optimal.get(r["task"])]
        walks = [r["walk"] for r in cell if r["walk"] is not None]
        rows.append({
            "n": n, "depth": depth, "planner": label, "tasks": len(cell), "success": len(solved) / len(cell),
            "moves": statistics.mean(r["moves"] for r in solved) if solved else None,
            "gap": statistics.mean(gaps) if gaps else None, "gap_tasks": len(gaps),
            "lower_bound": statistics.mean(r["lower_bound"] for r in solved) if solved else None,
            "gap_bound": statistics.mean(r["moves"] / r["lower_bound"] - 1 for r in solved if r["lower_bound"])
            if any(r["lower_bound"] for r in solved) else None,
            "nodes": statistics.mean(r["nodes"] for r in cell), "time_s": statistics.mean(r["time_s"] for r in cell),
            "max_time_s": max(r["time_s"] for r in cell),
            "walk": statistics.mean(walks) if walks else None,
        })
    return rows


def _fmt(value, spec):
    return "-".rjust(int(spec.split(".")[0])) if value is None else format(value, spec)


def print_table(rows: list[dict]) -> None:
    print(f"{'N':>3} {'depth':>5} {'planner':16} {'success':>7} {'moves':>6} {'walk':>5} {'gap':>6} "
          f"{'lower':>6} {'<=gap':>6} {'nodes':>8} {'time s':>8} {'max s':>7}")
    for r in rows:
        print(f"{r['n']:3d} {r['depth']:>5} {r['planner']:16} {r['success']:7.0%} {_fmt(r['moves'], '6.2f')} "
              f"{_fmt(r['walk'], '5.1f')} {_fmt(r['gap'], '6.1%')} {_fmt(r['lower_bound'], '6.2f')} "
              f"{_fmt(r['gap_bound'], '6.1%')} {r['nodes']:8.0f} {r['time_s']:8.3f} {r['max_time_s']:7.2f}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, nargs="+", default=[6, 8, 10, 12, 16])
    parser.add_argument("--depths", nargs="+", default=["4", "8", "16", "indep"],
                        help="scramble depths; 'indep' = independent random start and goal")
    parser.add_argument("--seeds", type=int, default=5, help="tasks per cell")
    parser.add_argument("--node-budget", type=int, default=20_000, help="A* and wA* expansions per task")
    parser.add_argument("--time-budget", type=float, default=10.0, help="seconds per task and planner")
    parser.add_argument("--suites", nargs="+", default=None,
                        help="suite files to run instead of generated cells (the depth column names the suite)")
    parser.add_argument("--planners", nargs="+", choices=tuple(PLANNER_RUNS), default=None,
                        help="planner labels to run (default all)")
    parser.add_argument("--out", default="out/bench/planners.json")
    args = parser.parse_args(argv)
    if args.suites:
        cells = [(load_suite(path)[1][0].task.n_modules, path) for path in args.suites]
    else:
        cells = [(n, depth) for n in args.n for depth in args.depths]
    runs = []
    for n, depth in cells:
        cell = run_cell(n, depth, args.seeds, args.node_budget, args.time_budget, args.planners)
        runs.extend(cell)
        solved = sum(r["status"] == "solved" for r in cell)
        print(f"N={n} depth={depth}: {solved}/{len(cell)} runs solved, "
              f"{sum(r['time_s'] for r in cell):.1f} s", flush=True)
    rows = summarise(runs)
    print_table(rows)
    write_json_atomic(args.out, {
        "benchmark": "planners", "commit": git_commit(), "machine": f"{platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs", "python": platform.python_version(), "args": vars(args),
        "planners": {k: {"planner": v[0], **v[1]} for k, v in PLANNER_RUNS.items()},
        "summary": rows, "runs": runs,
    })
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
