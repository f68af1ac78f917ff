"""Arm and physics against N: greedy plans of the held-out suites executed by the walking arm
(``reconfig.arm.handling.execute_plan``) and validated in C MuJoCo (``reconfig.physics.validate``).

    python experiments/bench_scaling_arm.py [--suites heldout-n8 heldout-n16 heldout-n32 heldout-n64]
        [--limit 2] [--start 0] [--plan-seconds 60] [--dt 0.05] [--replan greedy] [--arm-aware]
        [--fallback-seconds S] [--fallback unconfirmed|plain] [--replan-fallback-seconds S]
        [--out out/bench/scaling_arm.json]

Per suite (the first ``--limit`` tasks from ``--start``; a task greedy finds no first plan for
counts toward the limit, gets its ``per_task`` row and is listed in ``no_first_plan``; the
other rows count only the planned tasks): moves executable (of all, and of those
attempted: execution stops at a plan's first move the arm cannot do; with ``--replan``, the
moves of the executed plan, while ``tried`` and ``executed_of_tried`` also count each move the
arm failed and replanning replaced), arm time per move (of all,
of those attempted) and planning time per executed move (``handle_move``'s clock), structure slots of the MuJoCo model (``mjmodel.structure_model``) and its size, and
validation steps per second (simulated time steps of all trajectories over the wall time of
``validate.validate``, CPU back end) and the verdict (plan moves whose trajectories all pass,
``validate.move_reports``; the failed ones with their reasons). With ``--replan PLANNER`` a move the arm cannot do is
replanned around (``execute_plan``'s ``replan``: ``PLANNER`` over the arm-feasible moves from
where it failed, ``--plan-seconds`` each); the rows then count replans and goals reached. With
``--arm-aware`` the first plan is greedy over the arm-feasible moves too (``planners.arm_replanner``:
the moves the feasibility mask keeps or one relay gets through), not pure greedy; the rows give
the planning time of the first plans (``plan_s``). ``per_task`` keeps each task's replans
(``replan_events``: where, status, planning time, the forbidden set that gave the plan). A
task's first plan and its replans share what the arm-aware model found about states and moves
(``feasibility.ArmVerdicts``).
With ``--fallback-seconds`` a task with no arm-aware first plan is planned by ``--fallback``
(``unconfirmed``: arm-aware greedy without the handling's check of each move it commits to, the
default; ``plain``: plain greedy) and that plan executed, replanned around as above (listed in
``fallbacks``; its row's ``fallback``). With ``--replan-fallback-seconds`` a replan that no
forbidden set plans is asked of ``unconfirmed`` greedy (every entry forbidden; the try's set
``fallback``).
``--suites`` takes names in experiments/suites or paths ending in .json. Prints a table and
writes JSON.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from benchlib import git_commit  # noqa: E402

from reconfig.arm import handling  # noqa: E402
from reconfig.arm.feasibility import ArmVerdicts  # noqa: E402
from reconfig.arm.motion import executed_actions  # noqa: E402
from reconfig.arm.motion import replans as motion_replans  # noqa: E402
from reconfig.commands import planners
from reconfig.core import rules  # noqa: E402
from reconfig.core.io import write_json_atomic  # noqa: E402
from reconfig.core.task import load_suite  # noqa: E402
from reconfig.physics import batch as physics_batch
from reconfig.physics import mjmodel, validate


def _progress(report) -> None:
    """One line per move as it is handled (a task at N = 64 takes many minutes)."""
    what = "ok" if report.executable else f"NOT EXECUTABLE: {report.reason}"
    print(f"    move {report.move} {list(report.action)}: {what}, {report.relays} relays, "
          f"planned in {report.planning_time:.1f} s", flush=True)


def _attempted(report: dict) -> bool:
    """Whether the handling attempted a move of the plan (execution stops at a failed one)."""
    return not (report.get("reason") or "").startswith("not attempted")


def replan_rows(motion) -> list[dict]:
    """The motion's replans as JSON rows: where (move index, module, the failed action), the
    outcome (``status`` of the last try; ``new_moves``: the new plan's length, None if none),
    ``planning_s`` (all tries together) and ``tries`` (each forbidden set asked, by name,
    ``handling.named_relaxations``; ``set``: the one that gave the plan, None if none did)."""
    rows = []
    for ev in motion_replans(motion):
        tries = ev.get("tries", [])
        rows.append({"move": ev.get("move"), "module": ev.get("module"), "action": ev.get("action"),
                     "status": ev.get("status"), "new_moves": None if ev.get("by") is None else len(ev["by"]),
                     "planning_s": sum(t["planning_time"] for t in tries) if tries else ev.get("planning_time"),
                     "set": tries[-1]["set"] if tries and ev.get("by") is not None else None, "tries": tries})
    return rows


#: First-plan fallbacks (``--fallback``): greedy over the arm-feasible moves without the
#: handling's check of the moves committed to (``planners.arm_replanner`` without ``confirm``),
#: or plain greedy over every legal move.
FALLBACKS = ("unconfirmed", "plain")


def fallback_planner(name: str, seconds: float):
    """The first planner ``task -> PlanResult`` of fallback ``name`` (``FALLBACKS``)."""
    if name == "plain":
        return lambda task: planners.plan(task, "greedy", time_budget=seconds)
    if name == "unconfirmed":
        return planners.arm_replanner(planners.search_of("greedy", time_budget=seconds), confirm=False)
    raise ValueError(f"unknown fallback {name!r} (choose from {', '.join(FALLBACKS)})")


def first_plan_row(task, result, fallback=None, fallback_name=None) -> dict:
    """The first-plan fields of a task's ``per_task`` row: the arm-aware (or plain) first plan's
    status and length, ``plan_s`` of both planners, and the ``fallback`` first plan made where
    that one was not found (None if not asked)."""
    extra = None if fallback is None else {"planner": fallback_name, "status": fallback.status,
                                           "time_s": fallback.time_s, "moves": len(fallback.actions)}
    return {"task": task.name, "first_plan": result.status,
            "plan_s": result.time_s + (0.0 if fallback is None else fallback.time_s),
            "first_plan_moves": len(result.actions), "fallback": extra}


def no_plan_row(task, result, fallback=None, fallback_name=None) -> dict:
    """A task whose first plan was not found (nor its ``fallback``, if asked): its ``per_task``
    row (no moves tried)."""
    return {**first_plan_row(task, result, fallback, fallback_name), "moves": 0, "tried": 0, "executable": 0,
            "replans": 0, "goal_reached": False, "replan_events": [], "failures": []}


def suite_path(name: str) -> Path:
    """A suite by name (``experiments/suites/NAME.json``) or by a path ending in .json."""
    return Path(name) if name.endswith(".json") else Path("experiments/suites") / f"{name}.json"


def bench_suite(name: str, limit: int, plan_seconds: float, dt: float, start: int = 0, replan: str | None = None,
                arm_aware: bool = False, fallback_seconds: float | None = None, fallback: str = "unconfirmed",
                replan_fallback_seconds: float | None = None) -> dict:
    """The suite's row: tasks ``start`` on until ``limit`` were planned (a task without a first
    plan counts toward ``limit`` and gets its ``per_task`` row, ``no_plan_row``). With
    ``arm_aware`` and ``fallback_seconds``, where the arm-aware first plan is not found, the
    ``fallback`` planner (``fallback_planner``, ``fallback_seconds``) plans the task and that plan
    is executed, the arm's failures replanned around as any (the row's ``fallback``; ``plan_s``
    counts both planners). With ``replan_fallback_seconds``, where no forbidden set gives a replan,
    the ``unconfirmed`` planner (that budget, every entry forbidden) gives the rest
    (``execute_plan``'s ``fallback``; the try's set is ``handling.FALLBACK``)."""
    _suite, entries = load_suite(suite_path(name))
    n = entries[0].task.n_modules
    reports, arm_s, done, sim_steps, sim_s, n_replans, goals, plan_s = [], 0.0, 0, 0, 0.0, 0, 0, 0.0
    physics, per_task, tried, taken, no_plan, fallbacks = [], [], 0, 0, [], []
    # the first plan and the replans of a task share the arm's verdicts (feasibility.ArmVerdicts:
    # a replan's tries and the states the first plan went through ask the same moves)
    verdicts = ArmVerdicts()
    replanner = None if replan is None else planners.arm_replanner(planners.search_of(replan, time_budget=plan_seconds),
                                                                   verdicts=verdicts)
    first_plan = (planners.arm_replanner(planners.search_of("greedy", time_budget=plan_seconds), verdicts=verdicts)
                  if arm_aware else lambda task: planners.plan(task, "greedy", time_budget=plan_seconds))
    replan_fallback = (None if replan_fallback_seconds is None
                       else fallback_planner("unconfirmed", replan_fallback_seconds))
    for entry in entries[start:]:
        if taken >= limit:
            break
        taken += 1
        result = first_plan(entry.task)
        print(f"  {entry.task.name}: {'arm-aware ' if arm_aware else ''}greedy {result.status}, "
              f"{len(result.actions)} moves in {result.time_s:.1f} s", flush=True)
        found = None
        if not result.solved and arm_aware and fallback_seconds is not None:
            found = fallback_planner(fallback, fallback_seconds)(entry.task)
            print(f"  {entry.task.name}: fallback to {fallback} greedy: {found.status}, "
                  f"{len(found.actions)} moves in {found.time_s:.1f} s", flush=True)
            fallbacks.append(entry.task.name)
        if not result.solved and not (found is not None and found.solved):
            per_task.append(no_plan_row(entry.task, result, found, fallback))
            no_plan.append(entry.task.name)
            continue
        first = first_plan_row(entry.task, result, found, fallback)
        actions = result.actions if found is None else found.actions
        plan_s += first["plan_s"]
        done += 1
        start = time.perf_counter()
        motion = handling.execute_plan(entry.task, actions, dt=dt, replan=replanner, progress=_progress,
                                       fallback=replan_fallback)
        arm_s += time.perf_counter() - start
        reports += motion.report
        task_replans = len(motion_replans(motion))
        n_replans += task_replans
        failed_tries = [ev for ev in motion.events if ev.get("kind") == "unexecutable"]
        n_executed = sum(bool(r["executable"]) for r in motion.report)
        task_tried = n_executed + len(failed_tries)
        tried += task_tried
        executed_plan = executed_actions(motion)
        reached = len(executed_plan) == len(motion.report) and rules.check_plan(entry.task, executed_plan).ok
        goals += reached
        print(f"  {entry.task.name}: {len(executed_plan)}/{len(motion.report)} moves executed "
              f"({n_executed} of {task_tried} tried), {task_replans} replans, "
              f"{time.perf_counter() - start:.0f} s", flush=True)
        trajectories = physics_batch.trajectories_from_motion(motion)
        if trajectories:
            batch = physics_batch.make_batch(trajectories)
            start = time.perf_counter()
            verdicts = validate.validate(batch, "cpu")
            sim_s += time.perf_counter() - start
            sim_steps += sum(len(t.q) for t in trajectories)
            judged = validate.move_reports(trajectories, verdicts)
            physics += judged
            failed = [r for r in judged if not r["passed"]]
            print(f"  {entry.task.name}: physics {len(trajectories) - sum(not v.passed for v in verdicts)}/"
                  f"{len(trajectories)} trajectories passed; moves failed: "
                  f"{[(r['move'], r['reason']) for r in failed] or 'none'}", flush=True)
        per_task.append({**first, "moves": len(motion.report),
                         "attempted": sum(map(_attempted, motion.report)),
                         "executable": n_executed, "tried": task_tried, "replans": task_replans,
                         "goal_reached": bool(reached), "replan_events": replan_rows(motion),
                         "failures": [{"move": ev.get("move"), "module": ev.get("module"), "reason": ev.get("reason")}
                                      for ev in failed_tries]})
    model = mjmodel.structure_model(n)
    executed = [r for r in reports if r["executable"]]
    attempted = [r for r in reports if _attempted(r)]
    return {
        "suite": name, "n": n, "tasks": done, "no_first_plan": no_plan, "fallbacks": fallbacks, "fallback": fallback,
        "replan": replan, "arm_aware": arm_aware, "plan_s": plan_s,
        "replans": n_replans, "goals_reached": goals,
        "moves": len(reports), "executable": len(executed),
        "attempted": len(attempted),
        "tried": tried, "executed_of_tried": len(executed) / tried if tried else None,
        "executable_fraction": len(executed) / len(reports) if reports else None,
        "arm_s_per_move": arm_s / len(reports) if reports else None,
        "arm_s_per_attempted_move": arm_s / len(attempted) if attempted else None,
        "planning_s_per_executed_move": (sum(r["planning_time"] for r in executed) / len(executed)
                                         if executed else None),
        "slots": n, "mj_bodies": model.nbody, "mj_geoms": model.ngeom,
        "validation_steps_per_s": sim_steps / sim_s if sim_s else None, "validation_steps": sim_steps,
        "physics_moves": len(physics), "physics_passed": sum(r["passed"] for r in physics),
        "physics_failed": [{k: r[k] for k in ("move", "reason", "samples")} for r in physics if not r["passed"]],
        "per_task": per_task,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--suites", nargs="+", default=["heldout-n8", "heldout-n16", "heldout-n32", "heldout-n64"])
    parser.add_argument("--limit", type=int, default=2)
    parser.add_argument("--start", type=int, default=0, help="skip the first S tasks of each suite")
    parser.add_argument("--plan-seconds", type=float, default=60.0)
    parser.add_argument("--dt", type=float, default=0.05)
    parser.add_argument("--replan", choices=("astar", "wastar", "greedy"), default=None,
                        help="replan around unexecutable moves with this planner")
    parser.add_argument("--arm-aware", action="store_true",
                        help="plan greedily over the arm-feasible moves from the start (not pure greedy)")
    parser.add_argument("--fallback-seconds", type=float, default=None,
                        help="with --arm-aware: where no arm-aware first plan is found, execute --fallback's "
                             "(this budget), replanning around the arm's failures")
    parser.add_argument("--fallback", choices=FALLBACKS, default="unconfirmed",
                        help="unconfirmed: greedy over the arm-feasible moves without the handling's check of "
                             "each move committed to; plain: greedy over every legal move")
    parser.add_argument("--replan-fallback-seconds", type=float, default=None,
                        help="with --replan: where no forbidden set gives a replan, plan the rest by arm-aware "
                             "greedy without the handling's check of each move (this budget)")
    parser.add_argument("--out", default="out/bench/scaling_arm.json")
    args = parser.parse_args(argv)
    rows = []
    print(f"{'suite':14} {'N':>3} {'tasks':>5} {'moves':>5} {'tried':>5} {'exec':>6} {'arm s/move':>10} "
          f"{'s/executed':>10} {'geoms':>6} {'sim steps/s':>11} {'replans':>7} {'goals':>5}")
    for name in args.suites:
        r = bench_suite(name, args.limit, args.plan_seconds, args.dt, args.start, args.replan, args.arm_aware,
                        args.fallback_seconds, args.fallback, args.replan_fallback_seconds)
        rows.append(r)
        frac = "-" if r["executable_fraction"] is None else f"{r['executable_fraction']:.0%}"
        per = "-" if r["arm_s_per_move"] is None else f"{r['arm_s_per_move']:.3f}"
        sim = "-" if r["validation_steps_per_s"] is None else f"{r['validation_steps_per_s']:.0f}"
        done = "-" if r["planning_s_per_executed_move"] is None else f"{r['planning_s_per_executed_move']:.3f}"
        print(f"{name:14} {r['n']:3d} {r['tasks']:5d} {r['moves']:5d} {r['attempted']:5d} {frac:>6} {per:>10} {done:>10} "
              f"{r['mj_geoms']:6d} {sim:>11} {r['replans']:7d} {r['goals_reached']:5d}", flush=True)
        write_json_atomic(args.out, {
            "benchmark": "scaling_arm", "commit": git_commit(), "machine": f"{platform.processor() or platform.machine()}, "
            f"{os.cpu_count()} CPUs", "args": vars(args), "rows": rows,
        })
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
