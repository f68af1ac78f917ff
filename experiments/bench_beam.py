"""Policy planners against search on held-out suites: the policy's greedy rollout, beam search of
several widths and best-of-K sampling, next to exact A* and the greedy planner, per suite.

    python experiments/bench_beam.py [--checkpoint DIR] [--suites experiments/suites/heldout-n8.json ...]
        [--widths 1 4 16 64] [--samples 16] [--astar 20000] [--ranks logp ...] [--out out/bench/beam.json]

For every policy search the program is compiled once on the first task (``compile_s``), then
every task is planned on its own, as ``reconfig plan`` would, and timed (``time_per_task_s``).
Beams of width > 1 run once per ``--ranks`` entry (``train.beam`` rankings, ``RANK:WEIGHT``
with a value weight; the cost rankings need a cost model and are in bench_cost.py).
A solved policy plan is shortened as ``reconfig plan`` gives it (``Policy.shorten``, timed with
the search); ``found_moves`` are the lengths before. Every plan is checked with
``rules.check_plan``. ``moves_vs_astar`` is the mean of ``moves / optimal`` over the tasks both
solved; ``lower_bound`` the mean assignment bound of the starts;
per row, ``lower`` is that bound's mean over the tasks the row solved and ``gap_vs_lower`` the
mean of ``moves / bound - 1`` over them, which bounds the gap to the optimum where A* gives up.
Prints a table and writes JSON (read by experiments/fig_beam.py). Default checkpoint: the
shipped one for each suite's module count.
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
from reconfig.plan.search import astar  # noqa: E402


def _row(label: str, lengths: list[int | None], seconds: list[float], optimal: list[int | None], **extra) -> dict:
    solved = [m for m in lengths if m is not None]
    ratios = [m / o for m, o in zip(lengths, optimal) if m is not None and o]
    return {"planner": label, "tasks": len(lengths), "success_rate": len(solved) / len(lengths),
            "mean_moves": statistics.fmean(solved) if solved else None,
            "moves_vs_astar": statistics.fmean(ratios) if ratios else None, "both_solved": len(ratios),
            "time_per_task_s": statistics.fmean(seconds), "moves": lengths, **extra}


def baselines(tasks, node_budget: int) -> tuple[list[dict], list[int | None]]:
    """Exact A* (``node_budget`` expansions a task; 0 skips it) and the greedy planner."""
    rows, optimal = [], [None] * len(tasks)
    if node_budget:
        runs = [astar(t, node_budget=node_budget) for t in tasks]
        optimal = [len(r.actions) if r.solved else None for r in runs]
        rows.append(_row("A*", optimal, [r.time_s for r in runs], optimal))
    runs = [greedy(t) for t in tasks]
    rows.append(_row("greedy planner", [len(r.actions) if r.solved else None for r in runs],
                     [r.time_s for r in runs], optimal))
    return rows, optimal


def policy_row(tasks, checkpoint: str, optimal, cost_checkpoint: str | None = None, **options) -> dict:
    """One policy search (``train.beam`` options; ``cost_checkpoint`` for the cost rankings) on
    every task, one task per call, timed after a compiling first call; every plan checked with
    the rules."""
    from train.beam import describe
    from train.policy import loaded

    policy = loaded(checkpoint)
    opt = policy.search_options(**options)
    t0 = time.perf_counter()
    policy.search(tasks[:1], opt, cost_checkpoint=cost_checkpoint)
    compile_s = time.perf_counter() - t0
    lengths, found, seconds, nodes = [], [], [], []
    for task in tasks:
        t0 = time.perf_counter()
        out = policy.search([task], opt, cost_checkpoint=cost_checkpoint)
        actions = policy.found_actions(task, out)
        ok = bool(out["solved"][0]) and rules.check_plan(task, actions).ok
        shortened = policy.shorten(task, actions) if ok else None
        seconds.append(time.perf_counter() - t0)
        ok = ok and rules.check_plan(task, shortened).solved
        lengths.append(len(shortened) if ok else None)
        found.append(len(actions) if ok else None)
        nodes.append(int(out["nodes"][0]))
    solved_found = [m for m in found if m is not None]
    return _row(f"policy {describe(opt)}", lengths, seconds, optimal, compile_s=compile_s,
                mean_nodes=statistics.fmean(nodes), width=opt.width, samples=opt.samples, rank=opt.rank,
                refill=opt.refill, temperature=opt.temperature, found_moves=found,
                mean_found_moves=statistics.fmean(solved_found) if solved_found else None)


def with_gaps(rows: list[dict], lower: list[int]) -> list[dict]:
    """``rows`` with ``lower`` (mean assignment bound of the tasks each solved) and
    ``gap_vs_lower`` (mean ``moves / bound - 1`` over them) added."""
    for r in rows:
        pairs = [(m, b) for m, b in zip(r["moves"], lower) if m is not None and b]
        r["lower"] = statistics.fmean(b for _, b in pairs) if pairs else None
        r["gap_vs_lower"] = statistics.fmean(m / b - 1 for m, b in pairs) if pairs else None
    return rows


def bench_suite(path: str, checkpoint: str | None, widths, samples: int, node_budget: int,
                ranks=(("logp", 1.0),)) -> dict:
    from train.policy_planner import shipped_checkpoint

    name, entries = load_suite(path)
    tasks = [e.task for e in entries]
    checkpoint = checkpoint or str(shipped_checkpoint(tasks[0].n_modules))
    rows, optimal = baselines(tasks, node_budget)
    lower = [astar(t, node_budget=0).lower_bound for t in tasks]
    for w in widths:
        for rank, weight in ranks if w > 1 else ranks[:1]:
            rows.append(policy_row(tasks, checkpoint, optimal, width=w, rank=rank, value_weight=weight))
    if samples:
        rows.append(policy_row(tasks, checkpoint, optimal, samples=samples))
    return {"suite": name, "path": path, "n_modules": tasks[0].n_modules, "checkpoint": checkpoint,
            "lower_bound": statistics.fmean(lower), "rows": with_gaps(rows, lower)}


def print_suite(result: dict, print_fn=print) -> None:
    print_fn(f"\n{result['suite']} ({len(result['rows'][0]['moves'])} tasks, N = {result['n_modules']}, "
             f"mean assignment lower bound {result['lower_bound']:.2f}; checkpoint {result['checkpoint']})")
    print_fn(f"{'planner':<44} {'solved':>7} {'moves':>6} {'vs A*':>6} {'lower':>6} {'<=gap':>6} {'s/task':>7} "
             f"{'nodes':>7} {'compile':>8}")
    for r in result["rows"]:
        ratio = "-" if r["moves_vs_astar"] is None else f"{r['moves_vs_astar']:.3f}"
        moves = "-" if r["mean_moves"] is None else f"{r['mean_moves']:.2f}"
        lower = "-" if r.get("lower") is None else f"{r['lower']:.2f}"
        gap = "-" if r.get("gap_vs_lower") is None else f"{100 * r['gap_vs_lower']:.1f}%"
        nodes = f"{r['mean_nodes']:.0f}" if "mean_nodes" in r else "-"
        comp = f"{r['compile_s']:.1f}s" if "compile_s" in r else "-"
        print_fn(f"{r['planner']:<44} {100 * r['success_rate']:>6.1f}% {moves:>6} {ratio:>6} {lower:>6} {gap:>6} "
                 f"{r['time_per_task_s']:>7.3f} {nodes:>7} {comp:>8}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", default=None, help="policy run directory (default: the shipped one per N)")
    parser.add_argument("--suites", nargs="+", default=["experiments/suites/heldout-n8.json",
                                                        "experiments/suites/heldout-n8-independent.json"])
    parser.add_argument("--widths", type=int, nargs="+", default=[1, 4, 16, 64])
    parser.add_argument("--samples", type=int, default=16, help="best-of-K sampling row (0: none)")
    parser.add_argument("--astar", type=int, default=20000, help="A* node budget per task (0: no A*)")
    parser.add_argument("--ranks", nargs="+", default=["logp"],
                        help="beam rankings (width > 1), RANK or RANK:WEIGHT (value weight), e.g. logp+distance:2")
    parser.add_argument("--out", default="out/bench/beam.json")
    args = parser.parse_args(argv)
    ranks = [(r.split(":")[0], float(r.split(":")[1]) if ":" in r else 1.0) for r in args.ranks]

    results = []
    for path in args.suites:
        results.append(bench_suite(path, args.checkpoint, args.widths, args.samples, args.astar, ranks))
        print_suite(results[-1])
    write_record(args.out, suites=results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
