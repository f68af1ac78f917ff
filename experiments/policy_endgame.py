"""Where a policy's plans fail: how close its rollout gets to the goal, and what greedy makes of
the rest (the policy's moves up to a state of its rollout, then the greedy planner from there).

    python experiments/policy_endgame.py [--suite experiments/suites/heldout-n64.json]
        [--checkpoint DIR] [--width 1] [--slack 3] [--time-budget 20] [--out out/bench/policy_endgame.json]

Per task: the goal distance (unmet goal entries, ``rules.distance``) at the start and the least
one along the policy's rollout (greedy rollout, or beam search of ``--width`` states) with the
move that first reaches it; then, from the first state of the rollout at each distance up to
``--slack`` above that least one, ``reconfig.plan.greedy`` within ``--time-budget`` seconds;
the shortest solved total (policy prefix + greedy finish) is the hybrid's plan, checked with
``rules.check_plan``. The greedy planner from the start is the row it is compared with. Prints
a table and writes JSON.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from benchlib import write_record  # noqa: E402

from reconfig.core import rules  # noqa: E402
from reconfig.core.task import load_suite  # noqa: E402
from reconfig.plan.greedy import greedy  # noqa: E402
from train.policy_planner import plan_with_policy  # noqa: E402


def cut_points(distances: list[int], slack: int) -> list[int]:
    """The first step of the rollout at each distance up to ``slack`` above its least one."""
    least = min(distances)
    first: dict[int, int] = {}
    for step, d in enumerate(distances):
        if d <= least + slack:
            first.setdefault(d, step)
    return sorted(first.values())


def endgame(task, checkpoint, width: int, slack: int, time_budget: float) -> dict:
    """One task's row: the policy's rollout, its closest state, and the best greedy finish."""
    start = time.perf_counter()
    plan = plan_with_policy(task, checkpoint, width=width)
    policy_s = time.perf_counter() - start
    states = rules.replay(task, plan.actions)
    distances = [rules.distance(task, s) for s in states]
    best = None
    finish_s = 0.0
    for cut in cut_points(distances, slack):
        state = states[cut]
        result = greedy(task.with_state(state.positions, state.rotations), time_budget=time_budget)
        finish_s += result.time_s
        if result.solved and (best is None or cut + len(result.actions) < best[0] + len(best[1])):
            best = (cut, result.actions)
    hybrid = None
    if best is not None:
        actions = list(plan.actions[:best[0]]) + list(best[1])
        if not rules.check_plan(task, actions).solved:
            raise AssertionError(f"{task.name}: the policy prefix and greedy finish do not solve the task")
        hybrid = len(actions)
    least = min(distances)
    return {"task": task.name, "start_distance": distances[0], "least_distance": least,
            "moves_to_least": distances.index(least), "policy_moves": len(plan.actions) if plan.extra["solved"] else None,
            "hybrid_cut": None if best is None else best[0], "hybrid_moves": hybrid,
            "policy_s": policy_s, "finish_s": finish_s}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", default="experiments/suites/heldout-n64.json")
    parser.add_argument("--checkpoint", default=None, help="policy run directory (default: the shipped one)")
    parser.add_argument("--width", type=int, default=1, help="beam width (1: the greedy rollout)")
    parser.add_argument("--slack", type=int, default=3, help="cut points up to this far above the least distance")
    parser.add_argument("--time-budget", type=float, default=20.0, help="seconds per greedy finish")
    parser.add_argument("--out", default="out/bench/policy_endgame.json")
    args = parser.parse_args(argv)

    name, entries = load_suite(args.suite)
    rows = []
    print(f"{'task':28} {'start d':>7} {'least d':>7} {'at move':>7} {'policy':>6} {'greedy':>6} {'hybrid':>6}")
    for entry in entries:
        row = endgame(entry.task, args.checkpoint, args.width, args.slack, args.time_budget)
        base = greedy(entry.task, time_budget=60.0)
        row["greedy_moves"] = len(base.actions) if base.solved else None
        rows.append(row)
        print(f"{row['task']:28} {row['start_distance']:7d} {row['least_distance']:7d} {row['moves_to_least']:7d} "
              f"{row['policy_moves'] or '-':>6} {row['greedy_moves'] or '-':>6} {row['hybrid_moves'] or '-':>6}", flush=True)
    both = [r for r in rows if r["hybrid_moves"] and r["greedy_moves"]]
    summary = {"tasks": len(rows), "policy_solved": sum(r["policy_moves"] is not None for r in rows),
               "hybrid_solved": sum(r["hybrid_moves"] is not None for r in rows),
               "least_distance_mean": statistics.fmean(r["least_distance"] for r in rows),
               "hybrid_over_greedy": statistics.fmean(r["hybrid_moves"] / r["greedy_moves"] for r in both) if both else None}
    print(f"{name}: policy solved {summary['policy_solved']}/{len(rows)}, hybrid {summary['hybrid_solved']}/{len(rows)}, "
          f"least distance mean {summary['least_distance_mean']:.2f}, hybrid / greedy moves "
          f"{summary['hybrid_over_greedy'] if summary['hybrid_over_greedy'] is None else round(summary['hybrid_over_greedy'], 3)}")
    write_record(args.out, benchmark="policy_endgame", suite=name, args=vars(args), rows=rows, summary=summary)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
