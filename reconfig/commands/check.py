"""``reconfig check TASK PLAN``: replay a plan under the rules."""

from __future__ import annotations

from reconfig.core import rules
from reconfig.core.task import load_plan, load_task


def register(sub) -> None:
    parser = sub.add_parser("check", help="check that a plan is legal and solves its task")
    parser.add_argument("task", help="task file (reconfig-task/1)")
    parser.add_argument("plan", help="plan file (reconfig-plan/1)")
    parser.set_defaults(run=run)


def run(args) -> int:
    task = load_task(args.task)
    plan = load_plan(args.plan)
    result = rules.check_plan(task, plan.actions)
    print(f"{args.plan}: {result.message}")
    return 0 if result.ok else 1
