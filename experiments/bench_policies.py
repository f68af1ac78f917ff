"""Several policy checkpoints side by side on the same held-out suites, in one run: the rows of
experiments/bench_beam.py (greedy rollout, beam widths, best-of-K sampling) for each checkpoint,
plus beams ranked by a learned cost-to-go, beams at other temperatures (``--temperatures``) and
(``--no-refill``) the beams without refilling, as they were before the refill fix, next to exact
A* and the greedy planner (computed once per suite).

    python experiments/bench_policies.py --checkpoints experiments/checkpoints/n16 runs/X
        [--suites experiments/suites/heldout-n16.json ...] [--widths 1 4 16 64] [--samples 16]
        [--cost experiments/cost_to_go/n16 --cost-widths 16] [--temperatures 1 2] [--no-refill]
        [--astar 20000]
        [--out out/bench/policies.json]
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_beam import baselines, policy_row, print_suite, with_gaps  # noqa: E402
from benchlib import write_record  # noqa: E402

from reconfig.core.task import load_suite  # noqa: E402
from reconfig.plan.search import astar  # noqa: E402


def policy_rows(tasks, checkpoint: str, optimal, widths, samples: int, cost: str | None, cost_widths,
                no_refill: bool = False, temperatures=(1.0,)) -> list[dict]:
    """bench_beam's policy rows of one checkpoint (each beam at each of ``temperatures``, and
    without refill when ``no_refill``), then its cost-ranked beams."""
    rows = []
    for w in widths:
        for t in temperatures if w > 1 else (1.0,):
            rows.append(policy_row(tasks, checkpoint, optimal, width=w, temperature=t))
            if no_refill and w > 1:
                rows.append(policy_row(tasks, checkpoint, optimal, width=w, temperature=t, refill=False))
    if samples:
        rows.append(policy_row(tasks, checkpoint, optimal, samples=samples))
    if cost:
        rows += [policy_row(tasks, checkpoint, optimal, cost_checkpoint=cost, width=w, rank="cost") for w in cost_widths]
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoints", nargs="+", required=True, help="policy run directories")
    parser.add_argument("--suites", nargs="+", default=["experiments/suites/heldout-n16.json",
                                                        "experiments/suites/heldout-n16-paper.json"])
    parser.add_argument("--widths", type=int, nargs="+", default=[1, 4, 16, 64])
    parser.add_argument("--samples", type=int, default=16, help="best-of-K sampling row (0: none)")
    parser.add_argument("--cost", default=None, help="cost-to-go run directory for the cost-ranked beams")
    parser.add_argument("--cost-widths", type=int, nargs="+", default=[16])
    parser.add_argument("--temperatures", type=float, nargs="+", default=[1.0],
                        help="temperatures of the beams' log-probabilities (a row each)")
    parser.add_argument("--no-refill", action="store_true",
                        help="also each beam without refill (the first preselection only), side by side")
    parser.add_argument("--astar", type=int, default=20000, help="A* node budget per task (0: no A*)")
    parser.add_argument("--out", default="out/bench/policies.json")
    args = parser.parse_args(argv)
    for path in args.checkpoints:
        if not Path(path, "spec.json").is_file():
            parser.error(f"--checkpoints: {path}: not a policy run directory (no spec.json)")
    if args.cost and not Path(args.cost, "cost.json").is_file():
        parser.error(f"--cost: {args.cost}: not a cost-to-go run directory (no cost.json)")

    results = []
    for path in args.suites:
        name, entries = load_suite(path)
        tasks = [e.task for e in entries]
        base, optimal = baselines(tasks, args.astar)
        lower = [astar(t, node_budget=0).lower_bound for t in tasks]
        for checkpoint in args.checkpoints:
            rows = base + policy_rows(tasks, checkpoint, optimal, args.widths, args.samples, args.cost, args.cost_widths,
                                      args.no_refill, args.temperatures)
            results.append({"suite": name, "path": path, "n_modules": tasks[0].n_modules, "checkpoint": checkpoint,
                            "lower_bound": statistics.fmean(lower), "rows": with_gaps(rows, lower)})
            print_suite(results[-1])
    write_record(args.out, cost_checkpoint=args.cost, suites=results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
