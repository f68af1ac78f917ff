"""Benchmark of arm motion over the held-out suites: execute every task's reference plan.

    .venv/bin/python experiments/bench_motion.py [--suites heldout-n8 heldout-n16 ...] [--limit K]
        [--dt 0.05] [--out out/bench/motion.json]

Per suite: fraction of moves executable (of all, and of those attempted: execution stops at a
plan's first move the arm cannot do), plans executed whole, and per executed move the mean
footholds, walking steps, relays, tool path length, motion duration and planning time (wall
clock of ``reconfig.handling.handle_move``), plus the reasons of the moves that were not.
Suites without reference plans (the independent ones) have nothing to execute and are skipped.
"""

from __future__ import annotations

import argparse
import collections
import platform
import time
from pathlib import Path

import numpy as np

from reconfig import handling
from reconfig.task import load_suite, write_json_atomic

DEFAULT_SUITES = ("heldout-n8", "heldout-n16", "heldout-n16-paper")


def bench_suite(path: Path, limit: int | None, dt: float) -> dict:
    name, entries = load_suite(path)
    entries = [e for e in entries if e.reference_plan][:limit]
    moves, plans_ok, reasons = [], 0, collections.Counter()
    start = time.perf_counter()
    for t, entry in enumerate(entries):
        motion = handling.execute_plan(entry.task, entry.reference_plan, dt=dt)
        moves += motion.report
        plans_ok += all(r["executable"] for r in motion.report)
        for r in motion.report:
            if not r["executable"]:
                reasons[r["reason"].split(" (")[0].split(":")[0]] += 1
        done = sum(r["executable"] for r in motion.report)
        print(f"  {name} {t + 1}/{len(entries)} {entry.task.name}: {done}/{len(motion.report)} moves, "
              f"{motion.duration:.0f} s of motion, {time.perf_counter() - start:.0f} s elapsed", flush=True)
    ok = [r for r in moves if r["executable"]]

    def mean(key):
        return float(np.mean([r[key] for r in ok])) if ok else float("nan")

    return {
        "suite": name,
        "tasks": len(entries),
        "moves": len(moves),
        "executable_fraction": len(ok) / len(moves) if moves else float("nan"),
        "executable_of_attempted": len(ok) / max(1, len(moves) - reasons["not attempted"]),
        "plans_executed_fraction": plans_ok / len(entries) if entries else float("nan"),
        "footholds_per_move": float(np.mean([len(r["footholds"]) for r in ok])) if ok else float("nan"),
        "walking_steps_per_move": mean("walking_steps"),
        "relays_per_move": mean("relays"),
        "path_length_per_move": mean("path_length"),
        "duration_per_move_s": mean("duration"),
        "planning_time_per_move_s": mean("planning_time"),
        "planning_time_max_s": float(max(r["planning_time"] for r in ok)) if ok else float("nan"),
        "reasons": dict(reasons),
    }


COLUMNS = (
    ("suite", "suite", "{}"), ("tasks", "tasks", "{}"), ("moves", "moves", "{}"),
    ("executable_fraction", "exec", "{:.3f}"), ("executable_of_attempted", "of att", "{:.3f}"),
    ("plans_executed_fraction", "plans", "{:.3f}"),
    ("footholds_per_move", "feet", "{:.2f}"), ("walking_steps_per_move", "walk", "{:.2f}"),
    ("relays_per_move", "relay", "{:.3f}"), ("path_length_per_move", "path", "{:.1f}"),
    ("duration_per_move_s", "dur s", "{:.1f}"), ("planning_time_per_move_s", "plan s", "{:.2f}"),
    ("planning_time_max_s", "max s", "{:.2f}"),
)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suites", nargs="+", default=list(DEFAULT_SUITES))
    parser.add_argument("--suite-dir", default="experiments/suites")
    parser.add_argument("--limit", type=int, default=None, help="first K tasks of each suite")
    parser.add_argument("--dt", type=float, default=0.05)
    parser.add_argument("--out", default="out/bench/motion.json")
    args = parser.parse_args(argv)
    rows = []
    for name in args.suites:
        print(f"{name}:", flush=True)
        rows.append(bench_suite(Path(args.suite_dir) / f"{name}.json", args.limit, args.dt))
        write_json_atomic(args.out, {
            "benchmark": "motion", "machine": platform.processor() or platform.machine(), "dt": args.dt,
            "limit": args.limit, "results": rows,
        })
    widths = [max(len(h), *(len(f.format(r[k])) for r in rows)) for k, h, f in COLUMNS]
    print("  ".join(h.rjust(w) for (_k, h, _f), w in zip(COLUMNS, widths)))
    for r in rows:
        print("  ".join(f.format(r[k]).rjust(w) for (k, _h, f), w in zip(COLUMNS, widths)))
    for r in rows:
        if r["reasons"]:
            print(f"{r['suite']} not executable: {r['reasons']}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
