"""Does the arm-feasibility mask change the plans? Measured on held-out suites.

    .venv/bin/python experiments/feasibility_effect.py [--suites heldout-n8 heldout-n16] [--limit 10]
        [--out out/bench/feasibility.json]

For the expert plans of each suite (the reversed random walks) and the greedy planner's plans,
along every plan: the fraction of legal moves the mask removes, the fraction of plan moves it
removes, and the fraction of plans with at least one removed move (a masked planner or policy
could not produce those plans, so masking changes them; a plan with none stays valid, and
for exact A* stays optimal). The mask is only a necessary condition of a single transfer.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax
import numpy as np

from reconfig.arm import feasibility
from reconfig.core import rules
from reconfig.core.io import write_json_atomic
from reconfig.core.task import load_suite
from reconfig.plan.greedy import greedy

SUITES = Path(__file__).parent / "suites"
MASK = jax.jit(feasibility.feasibility_mask, static_argnums=2)


def along(task, actions) -> dict:
    """Masked fractions along one plan."""
    state = rules.State(task.positions, task.rotations)
    legal_n = masked_n = plan_masked = 0
    for action in actions:
        legal = rules.legal_mask(task, state).reshape(-1)
        mask = np.asarray(MASK(state.positions, state.rotations, task.n_rolls))
        legal_n += int(legal.sum())
        masked_n += int((legal & ~mask).sum())
        plan_masked += int(not mask[rules.flat_index(task, action)])
        state = rules.apply(task, state, action)
    return {"legal": legal_n, "masked": masked_n, "moves": len(actions), "plan_masked": plan_masked}


def summarise(rows: list[dict]) -> dict:
    return {
        "plans": len(rows),
        "legal_moves_masked": sum(r["masked"] for r in rows) / max(1, sum(r["legal"] for r in rows)),
        "plan_moves_masked": sum(r["plan_masked"] for r in rows) / max(1, sum(r["moves"] for r in rows)),
        "plans_changed": sum(r["plan_masked"] > 0 for r in rows) / max(1, len(rows)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suites", nargs="+", default=["heldout-n8", "heldout-n16"])
    parser.add_argument("--limit", type=int, default=10)
    parser.add_argument("--out", default="out/bench/feasibility.json")
    args = parser.parse_args()
    results = []
    for name in args.suites:
        _, entries = load_suite(SUITES / f"{name}.json")
        entries = [e for e in entries if e.reference_plan][: args.limit]
        expert, planned, start = [], [], time.perf_counter()
        for n, e in enumerate(entries):
            expert.append(along(e.task, e.reference_plan))
            result = greedy(e.task, time_budget=20.0)
            if result.solved:
                planned.append(along(e.task, result.actions))
            print(f"  {name} {n + 1}/{len(entries)}: {time.perf_counter() - start:.0f} s", flush=True)
        for planner, rows in (("expert", expert), ("greedy", planned)):
            results.append({"suite": name, "planner": planner, **summarise(rows)})
    print(f"\n{'suite':14} {'planner':8} {'plans':>5} {'legal masked':>13} {'plan moves masked':>18} {'plans changed':>14}")
    for r in results:
        print(f"{r['suite']:14} {r['planner']:8} {r['plans']:5d} {r['legal_moves_masked']:13.3f} "
              f"{r['plan_moves_masked']:18.3f} {r['plans_changed']:14.3f}")
    write_json_atomic(args.out, {"benchmark": "feasibility_effect", "rows": results})
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
