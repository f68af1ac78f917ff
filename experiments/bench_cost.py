"""The learned cost-to-go (train.cost_to_go) on held-out suites: how often its estimate is
admissible, what it does to A* as a heuristic, and what it does to the policy's beam as a ranking.

    python experiments/bench_cost.py --cost DIR [--suites experiments/suites/heldout-n8.json ...]
        [--policy DIR] [--widths 4 16] [--astar 20000] [--out out/bench/cost.json]

Per suite:

- ``states``: every state of the suite's optimal A* plans and one random off-plan neighbour of
  each, labelled with their exact remaining moves (``train.cost_data``), against the estimate
  (``train.cost_to_go.admissibility``; the ``combined`` figures are the A* heuristic
  ``max(assignment, rounded estimate)``).
- ``astar``: exact A* (assignment heuristic) and A* with ``--heuristic learned``, per task:
  solved, moves (and their ratio to the optimum), expansions and time. The learned heuristic is
  timed on a second pass over the suite, after the first compiled its batch shapes
  (``first_pass_s``). ``nodes_ratio`` is total learned expansions over total plain ones.
- ``beam``: the policy's beam (``--policy``, default the shipped one for the suite's N) of each
  width ranked by log-probability, by the cost-to-go (``cost``) and by both (``logp+cost``),
  rows as in experiments/bench_beam.py (every plan checked with the rules).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_beam import _row, policy_row  # noqa: E402
from benchlib import write_record  # noqa: E402

from reconfig.commands import planners  # noqa: E402
from reconfig.core import rules
from reconfig.core.task import load_suite  # noqa: E402

RANKS = ("logp", "cost", "logp+cost")


def state_stats(entries, cost_dir: str, node_budget: int) -> dict:
    """Admissibility figures of the estimate on the suite's labelled states (all, on-plan only)."""
    from train.cost_data import label_states
    from train.cost_to_go import admissibility, load_cost_model

    data = label_states(entries, neighbours=1, seed=1, node_budget=node_budget)
    estimate = load_cost_model(cost_dir).estimate_states(data)
    on = data.on_plan
    return {"all": admissibility(estimate, data.cost, data.lower),
            "on_plan": admissibility(estimate[on], data.cost[on], data.lower[on]),
            "off_plan": admissibility(estimate[~on], data.cost[~on], data.lower[~on]) if (~on).any() else None}


def _runs(tasks, node_budget: int, **options):
    runs = [planners.plan(t, "astar", node_budget=node_budget, **options) for t in tasks]
    for task, r in zip(tasks, runs):
        if r.solved and not rules.check_plan(task, r.actions).ok:
            raise AssertionError(f"{task.name}: A* returned a plan that fails check_plan")
    return runs


def astar_rows(tasks, cost_dir: str, node_budget: int) -> dict:
    plain = _runs(tasks, node_budget)
    optimal = [len(r.actions) if r.solved and r.bound == 1.0 else None for r in plain]
    t0 = time.perf_counter()
    _runs(tasks, node_budget, heuristic="learned", checkpoint=cost_dir)
    first_pass = time.perf_counter() - t0
    learned = _runs(tasks, node_budget, heuristic="learned", checkpoint=cost_dir)
    rows = []
    for label, runs in (("A* (assignment)", plain), ("A* (learned)", learned)):
        lengths = [len(r.actions) if r.solved else None for r in runs]
        rows.append(_row(label, lengths, [r.time_s for r in runs], optimal,
                         mean_nodes=statistics.fmean(r.nodes for r in runs), total_nodes=sum(r.nodes for r in runs),
                         nodes=[r.nodes for r in runs]))
    suboptimal = sum(1 for r, o in zip(learned, optimal) if r.solved and o is not None and len(r.actions) > o)
    both = [(a, b) for a, b in zip(plain, learned) if a.solved and b.solved]
    return {"rows": rows, "first_pass_s": first_pass, "suboptimal_tasks": suboptimal,
            "nodes_ratio": rows[1]["total_nodes"] / max(rows[0]["total_nodes"], 1),
            "time_ratio": rows[1]["time_per_task_s"] / rows[0]["time_per_task_s"],
            "fewer_nodes_tasks": sum(b.nodes < a.nodes for a, b in both),
            "more_nodes_tasks": sum(b.nodes > a.nodes for a, b in both)}


def beam_rows(tasks, policy: str, cost_dir: str, optimal, widths) -> list[dict]:
    rows = []
    for w in widths:
        for rank in RANKS:
            cost = None if rank == "logp" else cost_dir
            rows.append(policy_row(tasks, policy, optimal, cost_checkpoint=cost, width=w, rank=rank))
    return rows


def bench_suite(path: str, cost_dir: str, policy: str | None, widths, node_budget: int) -> dict:
    name, entries = load_suite(path)
    tasks = [e.task for e in entries]
    result = {"suite": name, "path": path, "n_modules": tasks[0].n_modules, "cost": cost_dir,
              "states": state_stats(entries, cost_dir, node_budget), "astar": astar_rows(tasks, cost_dir, node_budget)}
    if widths:
        from train.policy_planner import shipped_checkpoint

        policy = policy or str(shipped_checkpoint(tasks[0].n_modules))
        optimal = result["astar"]["rows"][0]["moves"]
        result["policy"] = policy
        result["beam"] = beam_rows(tasks, policy, cost_dir, optimal, widths)
    return result


def print_suite(result: dict, print_fn=print) -> None:
    print_fn(f"\n{result['suite']} ({len(result['astar']['rows'][0]['moves'])} tasks, N = {result['n_modules']}; "
             f"cost model {result['cost']})")
    print_fn(f"{'states':<10} {'count':>6} {'admissible':>10} {'rounded':>8} {'MAE':>6} {'A* h MAE':>9} "
             f"{'bound MAE':>9} {'tighter':>8}")
    for part in ("all", "on_plan", "off_plan"):
        s = result["states"][part]
        if s is None:
            continue
        print_fn(f"{part:<10} {s['states']:>6} {100 * s['admissible']:>9.1f}% {100 * s['admissible_rounded']:>7.1f}% "
                 f"{s['mae']:>6.3f} {s['combined_mae']:>9.3f} {s['lower_mae']:>9.3f} {100 * s['tighter']:>7.1f}%")
    a = result["astar"]
    print_fn(f"{'planner':<30} {'solved':>7} {'moves':>6} {'vs A*':>6} {'s/task':>7} {'nodes':>7}")
    for r in a["rows"] + result.get("beam", []):
        ratio = "-" if r["moves_vs_astar"] is None else f"{r['moves_vs_astar']:.3f}"
        moves = "-" if r["mean_moves"] is None else f"{r['mean_moves']:.2f}"
        print_fn(f"{r['planner']:<30} {100 * r['success_rate']:>6.1f}% {moves:>6} {ratio:>6} "
                 f"{r['time_per_task_s']:>7.3f} {r['mean_nodes']:>7.1f}")
    print_fn(f"learned A*: nodes x{a['nodes_ratio']:.3f}, time x{a['time_ratio']:.2f} (first pass with compiles "
             f"{a['first_pass_s']:.1f} s); fewer nodes on {a['fewer_nodes_tasks']} tasks, more on "
             f"{a['more_nodes_tasks']}; {a['suboptimal_tasks']} plans longer than optimal")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cost", required=True, help="cost-to-go run folder (python -m train.cost_to_go)")
    parser.add_argument("--suites", nargs="+", default=["experiments/suites/heldout-n8.json",
                                                        "experiments/suites/heldout-n8-independent.json"])
    parser.add_argument("--policy", default=None, help="policy checkpoint of the beam rows (default: shipped per N)")
    parser.add_argument("--widths", type=int, nargs="*", default=[4, 16], help="beam widths (none: no beam rows)")
    parser.add_argument("--astar", type=int, default=20000, help="A* node budget per task and per label")
    parser.add_argument("--out", default="out/bench/cost.json")
    args = parser.parse_args(argv)

    results = []
    for path in args.suites:
        results.append(bench_suite(path, args.cost, args.policy, args.widths, args.astar))
        print_suite(results[-1])
    write_record(args.out, suites=results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
