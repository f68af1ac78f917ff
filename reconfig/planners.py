"""Planner registry: name -> ``function(task, **options) -> PlanResult``.

``astar`` (exact), ``wastar`` (weighted A*, ``weight`` default 2), ``greedy`` and ``policy``
(a trained policy from ``train``, imported only when it is asked for: greedy, beam search
of ``beam`` states or best of ``samples``; option ``checkpoint``, default the shipped one for the task's N).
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

__all__ = ["PLANNERS", "SHIPPED_POLICIES", "PlanResult", "plan", "planner_options", "shipped_policy"]

#: Released policy checkpoints, one folder ``n<N>`` per module count (experiments/checkpoints/README.md).
SHIPPED_POLICIES = Path(__file__).resolve().parents[1] / "experiments" / "checkpoints"


def shipped_policy(n_modules: int) -> Path | None:
    """The shipped policy checkpoint for ``n_modules`` modules, or None."""
    folder = SHIPPED_POLICIES / f"n{n_modules}"
    return folder if (folder / "config.json").is_file() else None


def _astar(task: Task, *, heuristic: str = "assignment", node_budget: int | None = 100_000,
           time_budget: float | None = None) -> PlanResult:
    return astar(task, heuristic=heuristic, node_budget=node_budget, time_budget=time_budget)


def _wastar(task: Task, *, weight: float = 2.0, heuristic: str = "assignment", node_budget: int | None = 100_000,
            time_budget: float | None = None) -> PlanResult:
    return astar(task, weight=weight, heuristic=heuristic, node_budget=node_budget, time_budget=time_budget,
                 planner="wastar")


def _policy(task: Task, *, checkpoint: str | Path | None = None, max_steps: int | None = None, beam: int = 1,
            samples: int = 0, rank: str = "logp", value_weight: float = 1.0, temperature: float = 1.0) -> PlanResult:
    """A trained policy (``train.policy_planner``): its greedy rollout, a beam search of ``beam``
    states or the best of ``samples`` sampled rollouts (``train.beam``); the shipped checkpoint for
    the task's module count when ``checkpoint`` is None. Status ``solved`` or ``failed`` (checked
    with the rules); nodes are the states expanded; the lower bound is the assignment heuristic."""
    if checkpoint is not None and not Path(checkpoint).is_dir():
        raise ValueError(f"checkpoint {checkpoint}: no such directory")
    from train.policy_planner import plan_with_policy  # train is imported only for this planner

    start = time.perf_counter()
    plan = plan_with_policy(task, checkpoint, max_steps=max_steps, width=beam, samples=samples, rank=rank,
                            value_weight=value_weight, temperature=temperature)
    elapsed = time.perf_counter() - start
    check = rules.check_plan(task, plan.actions)
    status = "solved" if check.ok else "failed"
    lower = astar(task, node_budget=0).lower_bound
    return PlanResult("policy", task.name, status, tuple(plan.actions), plan.extra["nodes"], elapsed, None, lower)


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
