"""``reconfig eval [--checkpoint DIR] --suite FILE [--beam W | --samples K]``: a trained policy on a
whole suite, in one vmapped batch (greedy rollout, beam search or best-of-K sampling; the shipped
policy for the suite's N by default); optionally against A* and the greedy planner (``--astar``,
``--greedy``). Moves are those of the solved plans shortened as ``reconfig plan`` gives them
(``Policy.shorten``); ``found_moves`` are the policy's own."""

from __future__ import annotations

import math
import time

from reconfig.commands.errors import InputError


def register(sub) -> None:
    parser = sub.add_parser("eval", help="evaluate a trained policy on a task suite")
    from reconfig.commands.plan import add_search_arguments

    parser.add_argument("--checkpoint", default=None,
                        help="training run directory (default: the shipped policy for the suite's module count)")
    parser.add_argument("--suite", required=True, help="task suite (reconfig-suite/1)")
    parser.add_argument("--max-steps", type=int, default=None, help="episode limit (default: the training one)")
    parser.add_argument("--astar", type=int, default=0, metavar="NODES",
                        help="also run exact A* with this node budget per task and report the gap")
    parser.add_argument("--greedy", action="store_true", help="also run the greedy planner")
    parser.add_argument("--allow-revisits", action="store_true",
                        help="plain greedy policy: do not mask moves back to configurations already visited")
    parser.add_argument("--out", default=None, help="write the results as JSON here")
    add_search_arguments(parser)
    parser.set_defaults(run=run)


def _baseline(entries, solve) -> list[int | None]:
    moves = []
    for e in entries:
        result = solve(e.task)
        moves.append(len(result.actions) if result.solved else None)
    return moves


def run(args) -> int:
    from reconfig.commands.plan import search_options
    from reconfig.core.io import write_json_atomic
    from reconfig.core.task import load_suite
    from train.beam import describe
    from train.evaluate import reward_curve, summary
    from train.policy import loaded
    from train.policy_planner import shipped_checkpoint

    if args.max_steps is not None and args.max_steps < 1:
        raise InputError(f"--max-steps: must be >= 1, got {args.max_steps}")
    name, entries = load_suite(args.suite)
    tasks = [e.task for e in entries]
    checkpoint = args.checkpoint or str(shipped_checkpoint(tasks[0].n_modules))
    policy = loaded(checkpoint)
    options = search_options(args)
    searching = options.get("beam", 1) > 1 or "samples" in options
    start = time.perf_counter()
    if searching:
        result, opt = _search(tasks, policy, args.max_steps, options)
        planner = describe(opt)
    else:
        result = policy.evaluate(entries, args.max_steps, no_revisit=not args.allow_revisits)
        planner = "greedy"
    found = result["moves"].copy()
    for m, task in enumerate(tasks):  # the plans as ``reconfig plan`` gives them
        if result["solved"][m]:
            result["moves"][m] = len(policy.shorten(task, policy.found_actions(task, result, m)))
    seconds = time.perf_counter() - start
    report = {"suite": name, "checkpoint": checkpoint, "search": planner, "no_revisit": not args.allow_revisits,
              "seconds": seconds, "mean_nodes": float(result["nodes"].mean()) if "nodes" in result else None,
              **summary(result, [len(e.reference_plan) if e.reference_plan else None for e in entries]),
              "mean_found_moves": float(found[result["solved"]].mean()) if result["solved"].any() else None}
    rows = [(f"policy ({planner})", report["success_rate"], report["mean_moves"])]
    if args.astar:
        from reconfig.plan.search import astar

        ref = _baseline(entries, lambda t: astar(t, node_budget=args.astar))
        s = summary(result, ref)
        report["astar"] = {k: s[k] for k in s if k not in ("tasks", "success_rate", "mean_moves")}
        report["astar"]["solved"] = sum(m is not None for m in ref)
        rows.append(("A*", report["astar"]["solved"] / len(entries), _mean([m for m in ref if m is not None])))
    if args.greedy:
        from reconfig.plan.greedy import greedy

        ref = _baseline(entries, greedy)
        s = summary(result, ref)
        report["greedy"] = {k: s[k] for k in s if k not in ("tasks", "success_rate", "mean_moves")}
        report["greedy"]["solved"] = sum(m is not None for m in ref)
        rows.append(("greedy", report["greedy"]["solved"] / len(entries), _mean([m for m in ref if m is not None])))
    curve = reward_curve(result) if "rewards" in result else None
    if curve is not None:
        report["reward_curve"] = [None if math.isnan(x) else round(float(x), 5) for x in curve]
    report["moves"] = [int(m) if s else None for m, s in zip(result["moves"], result["solved"])]
    report["found_moves"] = [int(m) if s else None for m, s in zip(found, result["solved"])]
    print(f"{name}: {len(entries)} tasks, checkpoint {checkpoint}, {planner} in {seconds:.2f} s"
          + (f", {report['mean_nodes']:.1f} states expanded per task" if searching else "")
          + ("" if report["mean_found_moves"] is None else
             f"; solved plans shortened from {report['mean_found_moves']:.2f} moves on average"))
    width = max(len(r[0]) for r in rows)
    print(f"{'planner':<{width}} {'solved':>8} {'mean moves':>11}")
    for label, rate, moves in rows:
        print(f"{label:<{width}} {100 * rate:>7.1f}% {moves:>11.2f}")
    for key in ("astar", "greedy"):
        if key in report and "gap" in report[key]:
            print(f"policy vs {key} on {report[key]['reference_tasks']} tasks both solved: "
                  f"{report[key]['mean_policy_moves_on_those']:.2f} vs {report[key]['mean_reference_moves']:.2f} "
                  f"moves ({100 * report[key]['gap']:+.1f}%)")
    if curve is not None:
        print("per-step reward:", " ".join(f"{x:.3f}" for x in curve[: 25] if not math.isnan(x)))
    if args.out:
        write_json_atomic(args.out, report)
    return 0


def _search(tasks, policy, max_steps, options: dict):
    """Beam search or sampling of the policy (a ``train.policy.Policy``) on every task (one
    vmapped program); each plan is checked with the rules and counts as solved only when the
    check says so."""
    from reconfig.core import rules

    cost = options.get("cost_checkpoint")
    options = {("width" if k == "beam" else k): v for k, v in options.items() if k not in ("max_steps", "cost_checkpoint")}
    opt = policy.search_options(max_steps, **options)
    result = policy.search(tasks, opt, cost_checkpoint=cost)
    for m, task in enumerate(tasks):
        if result["solved"][m]:
            result["solved"][m] = rules.check_plan(task, policy.found_actions(task, result, m)).ok
    return result, opt


def _mean(values) -> float:
    return sum(values) / len(values) if values else float("nan")
