"""``reconfig eval --checkpoint DIR --suite FILE``: a trained policy on a whole suite, in one
vmapped batch; optionally against A* and the greedy planner (``--astar``, ``--greedy``)."""

from __future__ import annotations

import math


def register(sub) -> None:
    parser = sub.add_parser("eval", help="evaluate a trained policy on a task suite")
    parser.add_argument("--checkpoint", required=True, help="training run directory")
    parser.add_argument("--suite", required=True, help="task suite (reconfig-suite/1)")
    parser.add_argument("--max-steps", type=int, default=None, help="episode limit (default: the training one)")
    parser.add_argument("--astar", type=int, default=0, metavar="NODES",
                        help="also run exact A* with this node budget per task and report the gap")
    parser.add_argument("--greedy", action="store_true", help="also run the greedy planner")
    parser.add_argument("--allow-revisits", action="store_true",
                        help="plain greedy policy: do not mask moves back to configurations already visited")
    parser.add_argument("--out", default=None, help="write the results as JSON here")
    parser.set_defaults(run=run)


def _baseline(entries, solve) -> list[int | None]:
    moves = []
    for e in entries:
        result = solve(e.task)
        moves.append(len(result.actions) if result.solved else None)
    return moves


def run(args) -> int:
    from reconfig.cli import InputError
    from reconfig.task import load_suite, write_json_atomic
    from train.evaluate import evaluate, reward_curve, summary
    from train.policy_planner import policy_env

    if args.max_steps is not None and args.max_steps < 1:
        raise InputError(f"--max-steps: must be >= 1, got {args.max_steps}")
    name, entries = load_suite(args.suite)
    env, logits, params = policy_env([e.task for e in entries], args.checkpoint, args.max_steps)
    result = evaluate(env, logits, params, entries, no_revisit=not args.allow_revisits)
    report = {"suite": name, "checkpoint": args.checkpoint, "no_revisit": not args.allow_revisits,
              **summary(result, [len(e.reference_plan) if e.reference_plan else None for e in entries])}
    rows = [("policy", report["success_rate"], report["mean_moves"])]
    if args.astar:
        from reconfig.search import astar

        ref = _baseline(entries, lambda t: astar(t, node_budget=args.astar))
        s = summary(result, ref)
        report["astar"] = {k: s[k] for k in s if k not in ("tasks", "success_rate", "mean_moves")}
        report["astar"]["solved"] = sum(m is not None for m in ref)
        rows.append(("A*", report["astar"]["solved"] / len(entries), _mean([m for m in ref if m is not None])))
    if args.greedy:
        from reconfig.greedy import greedy

        ref = _baseline(entries, greedy)
        s = summary(result, ref)
        report["greedy"] = {k: s[k] for k in s if k not in ("tasks", "success_rate", "mean_moves")}
        report["greedy"]["solved"] = sum(m is not None for m in ref)
        rows.append(("greedy", report["greedy"]["solved"] / len(entries), _mean([m for m in ref if m is not None])))
    curve = reward_curve(result)
    report["reward_curve"] = [None if math.isnan(x) else round(float(x), 5) for x in curve]
    report["moves"] = [int(m) if s else None for m, s in zip(result["moves"], result["solved"])]
    print(f"{name}: {len(entries)} tasks, checkpoint {args.checkpoint}")
    print(f"{'planner':<8} {'solved':>8} {'mean moves':>11}")
    for planner, rate, moves in rows:
        print(f"{planner:<8} {100 * rate:>7.1f}% {moves:>11.2f}")
    for key in ("astar", "greedy"):
        if key in report and "gap" in report[key]:
            print(f"policy vs {key} on {report[key]['reference_tasks']} tasks both solved: "
                  f"{report[key]['mean_policy_moves_on_those']:.2f} vs {report[key]['mean_reference_moves']:.2f} "
                  f"moves ({100 * report[key]['gap']:+.1f}%)")
    finite = [f"{x:.3f}" for x in curve[: 25] if not math.isnan(x)]
    print("per-step reward:", " ".join(finite))
    if args.out:
        write_json_atomic(args.out, report)
    return 0


def _mean(values) -> float:
    return sum(values) / len(values) if values else float("nan")
