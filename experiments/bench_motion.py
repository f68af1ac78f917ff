"""Benchmark of arm motion over the held-out suites.

    .venv/bin/python experiments/bench_motion.py [--suites heldout-n8 heldout-n16 ...] [--limit K]
        [--dt 0.05] [--mode reference|arm-aware] [--replan] [--motions DIR] [--start S] [--out out/bench/motion.json]

``--mode reference`` (default): execute every task's reference plan (``--replan``: replanning
with arm-aware A* where a move fails, instead of stopping). Per suite: fraction of moves
executable (of all, and of those attempted: without replanning execution stops at a plan's
first move the arm cannot do), plans executed whole, goal reached, replans, and per executed
move the mean footholds, walking steps, relays, tool path length, motion duration and planning
time (wall clock of ``reconfig.arm.handling.handle_move``), plus the reasons of the moves that were
not.

``--mode arm-aware``: per task, exact A* over all legal moves (the pure-sequence optimum), the
same A* over the moves the arm-feasibility mask keeps (``feasibility.ArmAwareModel``), and each
plan executed by the handling with replanning (arm-aware A* from where a move fails, that move
forbidden; ``planners.plan_arm_aware`` for the masked plan). Per suite: moves of each plan
executable as planned, goal reached, replans, plan lengths and their ratio to the optimum
(mean over tasks), planning times (search only, and with the handling). ``--motions DIR`` saves
every executed motion as ``DIR/<suite>/<task>.<pure|arm>.npz`` for ``reconfig validate --suite
SUITE --motions DIR/<suite> --tag pure|arm``.
Suites without reference plans (the independent ones) are skipped in reference mode.
"""

from __future__ import annotations

import argparse
import collections
import platform
import time
from pathlib import Path

import numpy as np

from reconfig.arm import handling
from reconfig.arm.motion import executed_actions, replans, save_motion
from reconfig.commands import planners
from reconfig.core import rules
from reconfig.core.io import write_json_atomic
from reconfig.core.task import load_suite

DEFAULT_SUITES = ("heldout-n8", "heldout-n16", "heldout-n16-paper")


def _goal_reached(task, motion) -> bool:
    done = executed_actions(motion)
    return len(done) == len(motion.report) and rules.check_plan(task, done).solved


def _replanner():
    return planners.arm_replanner(planners.search_of("astar"))


def bench_suite(path: Path, limit: int | None, dt: float, replan: bool) -> dict:
    name, entries = load_suite(path)
    entries = [e for e in entries if e.reference_plan][:limit]
    moves, plans_ok, goals, n_replans, reasons = [], 0, 0, 0, collections.Counter()
    start = time.perf_counter()
    for t, entry in enumerate(entries):
        motion = handling.execute_plan(entry.task, entry.reference_plan, dt=dt, replan=_replanner() if replan else None)
        events = replans(motion)
        moves += motion.report
        plans_ok += all(r["executable"] for r in motion.report) and not events
        goals += _goal_reached(entry.task, motion)
        n_replans += len(events)
        for r in motion.report:
            if not r["executable"]:
                reasons[r["reason"].split(" (")[0].split(":")[0]] += 1
        for ev in events:
            reasons["replanned: " + ev["reason"].split(" (")[0].split(":")[0]] += 1
        done = sum(r["executable"] for r in motion.report)
        print(f"  {name} {t + 1}/{len(entries)} {entry.task.name}: {done}/{len(motion.report)} moves, "
              f"{len(events)} replans, {motion.duration:.0f} s of motion, {time.perf_counter() - start:.0f} s elapsed",
              flush=True)
    ok = [r for r in moves if r["executable"]]

    def mean(key):
        return float(np.mean([r[key] for r in ok])) if ok else float("nan")

    return {
        "suite": name,
        "tasks": len(entries),
        "replan": replan,
        "moves": len(moves),
        "executable_fraction": len(ok) / len(moves) if moves else float("nan"),
        "executable_of_attempted": len(ok) / max(1, len(moves) - reasons["not attempted"]),
        "plans_executed_fraction": plans_ok / len(entries) if entries else float("nan"),
        "goal_reached_fraction": goals / len(entries) if entries else float("nan"),
        "replans": n_replans,
        "footholds_per_move": float(np.mean([len(r["footholds"]) for r in ok])) if ok else float("nan"),
        "walking_steps_per_move": mean("walking_steps"),
        "relays_per_move": mean("relays"),
        "path_length_per_move": mean("path_length"),
        "duration_per_move_s": mean("duration"),
        "planning_time_per_move_s": mean("planning_time"),
        "planning_time_max_s": float(max(r["planning_time"] for r in ok)) if ok else float("nan"),
        "reasons": dict(reasons),
    }


def _executed_as_planned(plan, motion) -> int:
    """Moves of ``plan`` executed before the first replan (all of them when there is none)."""
    events = replans(motion)
    return len(plan) if not events else int(events[0]["move"])


def bench_arm_aware(path: Path, limit: int | None, dt: float, motions: Path | None, partial=None, start: int = 0) -> dict:
    name, entries = load_suite(path)
    entries = entries[start:limit]
    replanner = _replanner()
    astar = planners.search_of("astar")
    rows = []
    if entries:  # untimed warm-up: the reach table and the mask's compilation for this N
        replanner(entries[0].task)
    start = time.perf_counter()
    for t, entry in enumerate(entries):
        task = entry.task
        pure = astar(task)
        masked = replanner(task)
        row = {"task": task.name, "pure_status": pure.status, "masked_status": masked.status,
               "pure_moves": len(pure.actions), "masked_moves": len(masked.actions),
               "pure_search_s": pure.time_s, "masked_search_s": masked.time_s}
        executed = {}
        for tag, result in (("arm", masked), ("pure", pure)):
            if not result.solved:
                continue
            if tag == "pure" and result.actions == masked.actions and "arm" in executed:
                executed[tag] = (executed["arm"][0], 0.0)  # the same plan: the same motion
            else:
                t0 = time.perf_counter()
                executed[tag] = (handling.execute_plan(task, result.actions, dt=dt, replan=replanner),
                                 time.perf_counter() - t0)
            motion, seconds = executed[tag]
            row.update({
                f"{tag}_as_planned": _executed_as_planned(result.actions, motion),
                f"{tag}_replans": len(replans(motion)),
                f"{tag}_goal": _goal_reached(task, motion),
                f"{tag}_final_moves": len(executed_actions(motion)),
                f"{tag}_handling_s": seconds,
            })
            if motions is not None:
                save_motion(motion, motions / name / f"{task.name}.{tag}.npz")
        rows.append(row)
        print(f"  {name} {t + 1}/{len(entries)} {task.name}: optimum {row['pure_moves']}, masked "
              f"{row['masked_moves']}, arm final {row.get('arm_final_moves')} ({row.get('arm_replans')} replans), "
              f"pure+replan final {row.get('pure_final_moves')} ({row.get('pure_replans')} replans), "
              f"{time.perf_counter() - start:.0f} s elapsed", flush=True)
        if partial is not None:
            partial(summarise_arm_aware(name, rows))
    return summarise_arm_aware(name, rows)


def summarise_arm_aware(name: str, rows: list[dict]) -> dict:
    both = [r for r in rows if r["pure_status"] == "solved" and r.get("arm_goal")]

    def frac(key_num, key_den):
        den = sum(r[key_den] for r in rows if key_num in r)
        return sum(r[key_num] for r in rows if key_num in r) / den if den else float("nan")

    def mean(values):
        return float(np.mean(values)) if values else float("nan")

    return {
        "suite": name,
        "tasks": len(rows),
        "pure_solved": sum(r["pure_status"] == "solved" for r in rows),
        "masked_solved": sum(r["masked_status"] == "solved" for r in rows),
        "masked_moves_executable": frac("arm_as_planned", "masked_moves"),
        "arm_goal_fraction": mean([float(r.get("arm_goal", False)) for r in rows]),
        "arm_replans": sum(r.get("arm_replans", 0) for r in rows),
        "pure_moves_executable": frac("pure_as_planned", "pure_moves"),
        "pure_goal_fraction": mean([float(r.get("pure_goal", False)) for r in rows if r["pure_status"] == "solved"]),
        "pure_replans": sum(r.get("pure_replans", 0) for r in rows),
        "plans_changed_by_mask": sum(r["pure_status"] == "solved" and r["masked_moves"] != r["pure_moves"]
                                     for r in rows),
        "mean_pure_moves": mean([r["pure_moves"] for r in both]),
        "masked_over_optimum": mean([r["masked_moves"] / r["pure_moves"] for r in both if r["pure_moves"]]),
        "arm_over_optimum": mean([r["arm_final_moves"] / r["pure_moves"] for r in both if r["pure_moves"]]),
        "arm_over_optimum_max": max((r["arm_final_moves"] / r["pure_moves"] for r in both if r["pure_moves"]),
                                    default=float("nan")),
        "pure_replan_over_optimum": mean([r["pure_final_moves"] / r["pure_moves"] for r in both
                                          if r["pure_moves"] and r.get("pure_goal")]),
        "pure_search_s": mean([r["pure_search_s"] for r in rows]),
        "masked_search_s": mean([r["masked_search_s"] for r in rows]),
        "arm_total_s": mean([r["masked_search_s"] + r.get("arm_handling_s", 0.0) for r in rows]),
        "rows": rows,
    }


COLUMNS = {
    "reference": (
        ("suite", "suite", "{}"), ("tasks", "tasks", "{}"), ("moves", "moves", "{}"),
        ("executable_fraction", "exec", "{:.3f}"), ("executable_of_attempted", "of att", "{:.3f}"),
        ("plans_executed_fraction", "plans", "{:.3f}"), ("goal_reached_fraction", "goal", "{:.3f}"),
        ("replans", "replans", "{}"),
        ("footholds_per_move", "feet", "{:.2f}"), ("walking_steps_per_move", "walk", "{:.2f}"),
        ("relays_per_move", "relay", "{:.3f}"), ("path_length_per_move", "path", "{:.1f}"),
        ("duration_per_move_s", "dur s", "{:.1f}"), ("planning_time_per_move_s", "plan s", "{:.2f}"),
        ("planning_time_max_s", "max s", "{:.2f}"),
    ),
    "arm-aware": (
        ("suite", "suite", "{}"), ("tasks", "tasks", "{}"), ("pure_solved", "A*", "{}"),
        ("masked_solved", "A* arm", "{}"), ("masked_moves_executable", "arm exec", "{:.3f}"),
        ("arm_replans", "arm repl", "{}"), ("arm_goal_fraction", "arm goal", "{:.3f}"),
        ("pure_moves_executable", "pure exec", "{:.3f}"), ("pure_replans", "pure repl", "{}"),
        ("pure_goal_fraction", "pure goal", "{:.3f}"), ("plans_changed_by_mask", "changed", "{}"),
        ("mean_pure_moves", "opt moves", "{:.2f}"), ("masked_over_optimum", "mask/opt", "{:.4f}"),
        ("arm_over_optimum", "arm/opt", "{:.4f}"), ("arm_over_optimum_max", "max", "{:.3f}"),
        ("pure_replan_over_optimum", "pure+re/opt", "{:.4f}"),
        ("pure_search_s", "A* s", "{:.3f}"), ("masked_search_s", "A* arm s", "{:.3f}"),
        ("arm_total_s", "arm+hand s", "{:.1f}"),
    ),
}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suites", nargs="+", default=list(DEFAULT_SUITES))
    parser.add_argument("--suite-dir", default="experiments/suites")
    parser.add_argument("--limit", type=int, default=None, help="first K tasks of each suite")
    parser.add_argument("--start", type=int, default=0, help="arm-aware mode: skip the first S tasks of each suite")
    parser.add_argument("--dt", type=float, default=0.05)
    parser.add_argument("--mode", choices=tuple(COLUMNS), default="reference")
    parser.add_argument("--replan", action="store_true", help="reference mode: replan where a move fails")
    parser.add_argument("--motions", default=None, help="arm-aware mode: save the executed motions under this folder")
    parser.add_argument("--out", default="out/bench/motion.json")
    args = parser.parse_args(argv)
    rows = []

    def write(results):
        write_json_atomic(args.out, {
            "benchmark": "motion", "mode": args.mode, "machine": platform.processor() or platform.machine(),
            "dt": args.dt, "limit": args.limit, "results": results,
        })

    for name in args.suites:
        print(f"{name}:", flush=True)
        path = Path(args.suite_dir) / f"{name}.json"
        if args.mode == "reference":
            rows.append(bench_suite(path, args.limit, args.dt, args.replan))
        else:
            motions = None if args.motions is None else Path(args.motions)
            rows.append(bench_arm_aware(path, args.limit, args.dt, motions, partial=lambda r: write([*rows, r]),
                                        start=args.start))
        write(rows)
    columns = COLUMNS[args.mode]
    widths = [max(len(h), *(len(f.format(r[k])) for r in rows)) for k, h, f in columns]
    print("  ".join(h.rjust(w) for (_k, h, _f), w in zip(columns, widths)))
    for r in rows:
        print("  ".join(f.format(r[k]).rjust(w) for (k, _h, f), w in zip(columns, widths)))
    for r in rows:
        if r.get("reasons"):
            print(f"{r['suite']} not executable: {r['reasons']}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
