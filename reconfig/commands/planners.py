"""Planner registry: name -> ``function(task, **options) -> PlanResult``.

``astar`` (exact), ``wastar`` (weighted A*, ``weight`` default 2), ``greedy`` and ``policy``
(a trained policy from ``train``, imported only when it is asked for: greedy, beam search
of ``beam`` states or best of ``samples``; option ``checkpoint``, default the shipped one for the task's N).
The search planners take ``arm_aware=True`` (``plan_arm_aware``: only moves the walking arm can
execute, checked by the handling). Unknown options raise ``ValueError`` naming them.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import time
from collections.abc import Callable
from pathlib import Path

from reconfig.core import rules
from reconfig.core.task import Task
from reconfig.plan.greedy import greedy
from reconfig.plan.search import PlanResult, astar

__all__ = ["PLANNERS", "PlanResult", "arm_replanner", "plan", "plan_arm_aware", "planner_options", "search_of"]

_SEARCHES: dict[str, Callable[..., PlanResult]] = {
    "astar": astar,
    "wastar": functools.partial(astar, weight=2.0, planner="wastar"),
    "greedy": greedy,
}


def search_of(name: str, **options) -> Callable[..., PlanResult]:
    """Search planner ``name`` (astar, wastar, greedy) with ``options``, as
    ``search(task, model=None) -> PlanResult``."""
    if name not in _SEARCHES:
        raise ValueError(f"unknown search planner {name!r} (choose from {', '.join(_SEARCHES)})")
    return functools.partial(_SEARCHES[name], **options)


def arm_replanner(search: Callable[..., PlanResult], relays: bool = True,
                  confirm: bool = True, verdicts=None) -> Callable[[Task, set], PlanResult]:
    """``handling.execute_plan``'s ``replan``: ``search`` over the moves of
    ``feasibility.ArmAwareModel`` (arm-feasible, not forbidden; ``relays``: also the moves one
    relay gets through, for a handling that relays; without ``confirm``, no move committed to
    is checked by the handling's transfer planning: the mask and relay checks only, several
    times cheaper at N = 64 and less often executable). Every call's model shares one
    ``feasibility.ArmVerdicts`` (``verdicts``, made if None): the tries of a replan, the
    replans of a task and, where the caller passes the same one, its first plan ask many of the
    same moves. One replanner serves one task (its goal and bounds)."""
    from reconfig.arm.feasibility import ArmAwareModel, ArmVerdicts

    verdicts = ArmVerdicts() if verdicts is None else verdicts
    return lambda here, forbidden=frozenset(): search(here, model=ArmAwareModel(here, forbidden, relays, confirm,
                                                                             verdicts))


def plan_arm_aware(task: Task, search: Callable[..., PlanResult]) -> PlanResult:
    """Plan with only the moves the walking arm can execute: ``search`` over the moves the
    arm-feasibility mask keeps (``arm_replanner``), then the plan is executed by the handling
    (``handling.execute_plan``, default dt and relays), which replans the same way from where a
    move fails, that move forbidden. The result is the executed move list (status
    ``unexecutable`` if replanning found no way on); its time includes the handling's. It has
    no optimality bound with respect to all legal moves (``lower_bound`` is the misplaced
    count); ``extra`` records ``arm_aware``, ``replans``, the moves replanning replaced and
    ``optimal_among_kept`` (exact A*, no replan: optimal among the moves the mask keeps)."""
    from reconfig.arm import handling
    from reconfig.arm.motion import executed_actions, replans

    start = time.perf_counter()
    replanner = arm_replanner(search)
    work = {"nodes": 0, "generated": 0}

    def run(here: Task, forbidden=frozenset()) -> PlanResult:
        result = replanner(here, forbidden)
        work["nodes"] += result.nodes
        work["generated"] += result.generated
        return result

    first = run(task)
    lower = rules.distance(task, rules.State.of(task))
    if not first.solved:
        return dataclasses.replace(first, bound=None, lower_bound=lower, extra={"arm_aware": True})
    motion = handling.execute_plan(task, first.actions, replan=run)
    done = executed_actions(motion)
    events = replans(motion)
    solved = len(done) == len(motion.report) and rules.check_plan(task, done).ok
    extra = {
        "arm_aware": True, "replans": len(events), "optimal_among_kept": first.bound == 1.0 and not events,
        "replaced": [{"move": ev["move"], "action": ev["action"], "reason": ev["reason"]} for ev in events],
    }
    return dataclasses.replace(
        first, status="solved" if solved else "unexecutable", actions=tuple(done), time_s=time.perf_counter() - start,
        bound=None, lower_bound=lower, extra=extra, **work,
    )


def _run(name: str, task: Task, arm_aware: bool, **options) -> PlanResult:
    search = search_of(name, **options)
    return plan_arm_aware(task, search) if arm_aware else search(task)


def _heuristic(heuristic: str, checkpoint: str | Path | None):
    """A heuristic name of ``search``, or for ``learned`` the cost-to-go factory of ``checkpoint``
    (``train.cost_heuristic``, imported only then)."""
    if heuristic != "learned":
        if checkpoint is not None:
            raise ValueError(f"checkpoint {checkpoint}: A* takes a checkpoint only with heuristic learned")
        return heuristic
    if checkpoint is None:
        raise ValueError("heuristic learned: needs checkpoint (a cost-to-go run folder, --checkpoint DIR)")
    if not Path(checkpoint).is_dir():
        raise ValueError(f"checkpoint {checkpoint}: no such directory")
    from train.cost_heuristic import learned_heuristic

    return learned_heuristic(str(checkpoint))


def _searched(task: Task, name: str, arm_aware: bool, heuristic: str, checkpoint, **options) -> PlanResult:
    result = _run(name, task, arm_aware, heuristic=_heuristic(heuristic, checkpoint), **options)
    if heuristic != "learned":
        return result
    return dataclasses.replace(result, extra={**result.extra, "heuristic": heuristic, "checkpoint": str(checkpoint)})


def _astar(task: Task, *, heuristic: str = "assignment", node_budget: int | None = 100_000,
           time_budget: float | None = None, arm_aware: bool = False, checkpoint: str | Path | None = None) -> PlanResult:
    """Exact A*; with ``heuristic="learned"`` and a cost-to-go ``checkpoint``, A* with the learned
    heuristic ``max(assignment, estimate)``: not admissible, so ``bound`` None."""
    return _searched(task, "astar", arm_aware, heuristic, checkpoint, node_budget=node_budget, time_budget=time_budget)


def _wastar(task: Task, *, weight: float = 2.0, heuristic: str = "assignment", node_budget: int | None = 100_000,
            time_budget: float | None = None, arm_aware: bool = False,
            checkpoint: str | Path | None = None) -> PlanResult:
    return _searched(task, "wastar", arm_aware, heuristic, checkpoint, weight=weight, node_budget=node_budget,
                     time_budget=time_budget)


def _greedy(task: Task, *, arm_aware: bool = False, **options) -> PlanResult:
    return _run("greedy", task, arm_aware, **options)


_greedy.__doc__ = greedy.__doc__
_greedy.__signature__ = inspect.signature(greedy).replace(parameters=[
    *(p for p in inspect.signature(greedy).parameters.values() if p.name != "model"),
    inspect.Parameter("arm_aware", inspect.Parameter.KEYWORD_ONLY, default=False, annotation=bool),
])


def _policy(task: Task, *, checkpoint: str | Path | None = None, max_steps: int | None = None, beam: int = 1,
            samples: int = 0, rank: str = "logp", value_weight: float = 1.0, temperature: float = 1.0,
            cost_checkpoint: str | Path | None = None) -> PlanResult:
    """A trained policy (``train.policy_planner``): its greedy rollout, a beam search of ``beam``
    states or the best of ``samples`` sampled rollouts (``train.beam``); the shipped checkpoint for
    the task's module count when ``checkpoint`` is None; ``cost_checkpoint``, a learned
    cost-to-go (``train.cost_to_go``) for ``rank`` ``cost`` or ``logp+cost``. Status ``solved`` or ``failed`` (checked
    with the rules); nodes are the states expanded; the lower bound is the assignment heuristic."""
    for name, folder in (("checkpoint", checkpoint), ("cost_checkpoint", cost_checkpoint)):
        if folder is not None and not Path(folder).is_dir():
            raise ValueError(f"{name} {folder}: no such directory")
    from train.policy_planner import plan_with_policy  # train is imported only for this planner

    start = time.perf_counter()
    plan = plan_with_policy(task, checkpoint, max_steps=max_steps, width=beam, samples=samples, rank=rank,
                            value_weight=value_weight, temperature=temperature, cost_checkpoint=cost_checkpoint)
    elapsed = time.perf_counter() - start
    check = rules.check_plan(task, plan.actions)
    status = "solved" if check.ok else "failed"
    lower = astar(task, node_budget=0).lower_bound
    return PlanResult("policy", task.name, status, tuple(plan.actions), plan.extra["nodes"], elapsed, None, lower)


#: Planner name -> function ``(task, **options) -> PlanResult``.
PLANNERS: dict[str, Callable[..., PlanResult]] = {
    "astar": _astar,
    "wastar": _wastar,
    "greedy": _greedy,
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
