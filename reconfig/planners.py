"""Planner registry: name -> ``function(task, **options) -> PlanResult``.

``astar`` (exact), ``wastar`` (weighted A*, ``weight`` default 2), ``greedy`` and ``policy``
(a trained policy from ``train``, imported only when it is asked for; option ``checkpoint``).
Unknown options raise ``ValueError`` naming them.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable
from pathlib import Path

from reconfig import rules
from reconfig.greedy import greedy
from reconfig.search import PlanResult, astar
from reconfig.task import Task

__all__ = ["PLANNERS", "PlanResult", "plan", "planner_options"]


def _astar(task: Task, *, heuristic: str = "assignment", node_budget: int | None = 100_000,
           time_budget: float | None = None) -> PlanResult:
    return astar(task, heuristic=heuristic, node_budget=node_budget, time_budget=time_budget)


def _wastar(task: Task, *, weight: float = 2.0, heuristic: str = "assignment", node_budget: int | None = 100_000,
            time_budget: float | None = None) -> PlanResult:
    return astar(task, weight=weight, heuristic=heuristic, node_budget=node_budget, time_budget=time_budget,
                 planner="wastar")


def _policy(task: Task, *, checkpoint: str | Path | None = None, max_steps: int | None = None) -> PlanResult:
    """Greedy rollout of a trained policy; status ``solved`` or ``failed`` (checked with the rules)."""
    if checkpoint is None:
        raise ValueError("the policy planner needs a checkpoint directory (--checkpoint DIR)")
    if not Path(checkpoint).is_dir():
        raise ValueError(f"checkpoint {checkpoint}: no such directory")
    from train.policy_planner import plan_with_policy  # train is imported only for this planner

    start = time.perf_counter()
    plan = plan_with_policy(task, checkpoint, max_steps=max_steps)
    elapsed = time.perf_counter() - start
    check = rules.check_plan(task, plan.actions)
    status = "solved" if check.ok else "failed"
    lower = rules.distance(task, rules.State.of(task))
    return PlanResult("policy", task.name, status, tuple(plan.actions), 0, elapsed, None, lower)


#: Planner name -> function ``(task, **options) -> PlanResult``.
PLANNERS: dict[str, Callable[..., PlanResult]] = {
    "astar": _astar,
    "wastar": _wastar,
    "greedy": greedy,
    "policy": _policy,
}


def planner_options(name: str) -> tuple[str, ...]:
    """The keyword options a planner accepts."""
    params = inspect.signature(PLANNERS[name]).parameters.values()
    return tuple(p.name for p in params if p.kind is inspect.Parameter.KEYWORD_ONLY)


def plan(task: Task, planner: str, **options) -> PlanResult:
    """Run planner ``planner`` on ``task``; options a planner does not take raise ValueError."""
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r} (choose from {', '.join(PLANNERS)})")
    unknown = sorted(set(options) - set(planner_options(planner)))
    if unknown:
        raise ValueError(f"planner {planner} does not take {', '.join(unknown)} "
                         f"(it takes {', '.join(planner_options(planner))})")
    return PLANNERS[planner](task, **options)
