"""``reconfig handle TASK PLAN --out MOTION [--replan PLANNER]``: turn a plan into timed arm motion, replanning
where the arm cannot execute a move (docs/motion.md)."""

from __future__ import annotations

from reconfig.arm import handling
from reconfig.arm.motion import executed_actions, replans, save_motion
from reconfig.arm.recorder import MoveReport
from reconfig.commands import planners
from reconfig.commands.errors import InputError
from reconfig.core import rules
from reconfig.core.task import Plan, load_plan, load_task, save_plan


def register(sub) -> None:
    parser = sub.add_parser("handle", help="execute a plan with the walking arm and write its motion")
    parser.add_argument("task", help="task file (reconfig-task/1)")
    parser.add_argument("plan", help="plan file (reconfig-plan/1)")
    parser.add_argument("--out", "-o", required=True, help="motion file to write (NPZ, reconfig-motion/1)")
    parser.add_argument("--dt", type=float, default=0.05, help="sample time step in seconds (default 0.05)")
    parser.add_argument("--max-relays", type=int, default=2,
                        help="relays (put down and regrasp) allowed per move (default 2)")
    parser.add_argument("--replan", choices=("astar", "wastar", "greedy", "none"), default="astar",
                        help="when the arm cannot execute a move: plan again from there with this planner, "
                             "arm-aware and that move forbidden, and go on (default astar; none: stop there)")
    parser.add_argument("--executed", default=None,
                        help="plan file to write with the moves actually executed (reconfig-plan/1)")
    parser.set_defaults(run=run)


def _line(r: MoveReport) -> str:
    head = f"move {r.move:3d} {list(r.action)}"
    if not r.executable:
        return f"{head}: NOT EXECUTABLE: {r.reason}"
    return (f"{head}: footholds {r.footholds}, {r.walking_steps} walking steps, {r.relays} relays, "
            f"tool path {r.path_length:.2f}, {r.duration:.1f} s, planned in {r.planning_time:.2f} s")


def run(args) -> int:
    if not args.dt > 0:
        raise InputError(f"--dt: must be positive, got {args.dt}")
    if args.max_relays < 0:
        raise InputError(f"--max-relays: must be >= 0, got {args.max_relays}")
    task = load_task(args.task)
    plan = load_plan(args.plan)
    check = rules.check_plan(task, plan.actions)
    if check.bad_step is not None:
        raise InputError(f"{args.plan}: {check.message}")
    replan = None if args.replan == "none" else planners.arm_replanner(planners.search_of(args.replan),
                                                                        relays=args.max_relays > 0)
    motion = handling.execute_plan(
        task, plan.actions, dt=args.dt, max_relays=args.max_relays, progress=lambda r: print(_line(r), flush=True),
        replan=replan,
    )
    save_motion(motion, args.out)
    for ev in replans(motion):
        new = "no plan found, stopped" if ev["by"] is None else f"replaced by {len(ev['by'])} moves {ev['by']}"
        print(f"replanned at move {ev['move']:3d}: {len(ev['replaced'])} moves {ev['replaced']} {new}")
    for r in motion.report:
        if r["reason"] and r["reason"].startswith("not attempted"):
            print(f"move {r['move']:3d} {r['action']}: {r['reason']}")
    done = sum(r["executable"] for r in motion.report)
    reached = "goal reached" if done == len(motion.report) and rules.solved(task, _final(motion)) else "goal NOT reached"
    print(f"wrote {args.out}: {motion.n_samples} samples, {motion.duration:.1f} s, "
          f"{done}/{len(motion.report)} moves executable, {len(replans(motion))} replans, {reached}")
    if args.executed is not None:
        save_plan(Plan(task.name, f"handle ({plan.planner}, replan {args.replan})", tuple(executed_actions(motion))),
                  args.executed)
        print(f"wrote {args.executed}: the {done} executed moves")
    return 0 if done == len(motion.report) else 1


def _final(motion) -> rules.State:
    return rules.State(motion.positions[-1], motion.rotations[-1])
