"""``reconfig handle TASK PLAN --out MOTION``: turn a plan into timed arm motion (docs/motion.md)."""

from __future__ import annotations

from reconfig import handling, rules
from reconfig.motion import save_motion
from reconfig.task import load_plan, load_task


def register(sub) -> None:
    parser = sub.add_parser("handle", help="execute a plan with the walking arm and write its motion")
    parser.add_argument("task", help="task file (reconfig-task/1)")
    parser.add_argument("plan", help="plan file (reconfig-plan/1)")
    parser.add_argument("--out", "-o", required=True, help="motion file to write (NPZ, reconfig-motion/1)")
    parser.add_argument("--dt", type=float, default=0.05, help="sample time step in seconds (default 0.05)")
    parser.add_argument("--max-relays", type=int, default=2,
                        help="relays (put down and regrasp) allowed per move (default 2)")
    parser.set_defaults(run=run)


def _line(r: handling.MoveReport) -> str:
    head = f"move {r.move:3d} {list(r.action)}"
    if not r.executable:
        return f"{head}: NOT EXECUTABLE: {r.reason}"
    return (f"{head}: footholds {r.footholds}, {r.walking_steps} walking steps, {r.relays} relays, "
            f"tool path {r.path_length:.2f}, {r.duration:.1f} s, planned in {r.planning_time:.2f} s")


def run(args) -> int:
    from reconfig.cli import InputError

    if not args.dt > 0:
        raise InputError(f"--dt: must be positive, got {args.dt}")
    if args.max_relays < 0:
        raise InputError(f"--max-relays: must be >= 0, got {args.max_relays}")
    task = load_task(args.task)
    plan = load_plan(args.plan)
    check = rules.check_plan(task, plan.actions)
    if check.bad_step is not None:
        raise InputError(f"{args.plan}: {check.message}")
    motion = handling.execute_plan(
        task, plan.actions, dt=args.dt, max_relays=args.max_relays, progress=lambda r: print(_line(r), flush=True)
    )
    save_motion(motion, args.out)
    for r in motion.report:
        if r["reason"] and r["reason"].startswith("not attempted"):
            print(f"move {r['move']:3d} {r['action']}: {r['reason']}")
    done = sum(r["executable"] for r in motion.report)
    print(f"wrote {args.out}: {motion.n_samples} samples, {motion.duration:.1f} s, "
          f"{done}/{len(motion.report)} moves executable")
    return 0 if done == len(motion.report) else 1
