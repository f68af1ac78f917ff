"""``reconfig validate TASK PLAN|MOTION [--backend cpu|mjx]``: simulate the arm executing a plan
(or a motion file from ``reconfig handle``) and report, per move, whether it passes physics
validation; ``reconfig validate --suite SUITE`` does the same for every reference plan of a
suite in one batch (docs/physics.md)."""

from __future__ import annotations

import time
from pathlib import Path

from reconfig.arm import handling
from reconfig.arm.motion import load_motion, mismatch
from reconfig.commands.errors import InputError
from reconfig.core import rules
from reconfig.core.task import load_plan, load_suite, load_task
from reconfig.physics import batch as physics_batch
from reconfig.physics import validate as val
from reconfig.physics.report import save_report, task_report, validation_report


def register(sub) -> None:
    parser = sub.add_parser("validate", help="check in physics simulation that the arm can execute a plan")
    parser.add_argument("task", nargs="?", help="task file (reconfig-task/1)")
    parser.add_argument("input", nargs="?", help="plan file (reconfig-plan/1) or motion file (.npz, reconfig-motion/1)")
    parser.add_argument("--suite", help="validate every reference plan of this suite (reconfig-suite/1) instead")
    parser.add_argument("--backend", choices=val.BACKENDS, default="cpu",
                        help="cpu: C MuJoCo rollout on all cores (default); mjx: MJX on the JAX device")
    parser.add_argument("--devices", type=int, default=0,
                        help="mjx: split the batch over this many devices (default 0: all that JAX sees)")
    parser.add_argument("--dt", type=float, default=0.05, help="sample step when a plan is turned into motion (s)")
    parser.add_argument("--limit", type=int, help="with --suite: only the first LIMIT entries")
    parser.add_argument("--json", help="also write the report here (reconfig-validation/1)")
    parser.add_argument("--motions", metavar="PATTERN",
                        help="with --suite: validate these motion files instead of executing the reference plans; "
                             "'{task}' in PATTERN is each task's name (e.g. out/motions/heldout-n8/{task}.arm.npz); "
                             "a task without its file is skipped and counted")
    parser.set_defaults(run=run)


def _backend_options(args) -> dict:
    """MJX: a device mesh when more than one device is used (``reconfig.core.sharding``)."""
    if args.backend != "mjx":
        return {}
    import jax

    from reconfig.core.sharding import data_mesh

    try:
        mesh = data_mesh(args.devices)
    except ValueError as err:
        raise InputError(f"--devices: {err}".replace("train.devices: ", "")) from None
    return {"mesh": mesh} if mesh.devices.size > 1 and jax.device_count() > 1 else {}


def _motion_of(task, path: str, dt: float):
    if Path(path).suffix == ".npz":
        motion = load_motion(path)
        reason = mismatch(motion, task)
        if reason is not None:
            raise InputError(f"{path}: {reason}")
        return motion
    plan = load_plan(path)
    check = rules.check_plan(task, plan.actions)
    if check.bad_step is not None:
        raise InputError(f"{path}: {check.message}")
    return handling.execute_plan(task, plan.actions, dt=dt)


def _line(m: dict) -> str:
    head = f"move {m['move']:3d} {m.get('action')}"
    if not m["passed"]:
        where = f" (samples {m['samples'][0]}..{m['samples'][1]})" if m.get("samples") else ""
        return f"{head}: FAIL {m['reason']}{where}"
    if "max_error" not in m:
        return f"{head}: pass (no arm motion)"
    return (f"{head}: pass  error max {m['max_error']:.4f} rad rms {m['rms_error']:.4f}, "
            f"torque {m['torque_ratio']:.2f} x limit, penetration {m['penetration']:.3f}, "
            f"arm clearance {m['clearance']:.3f}")


def run(args) -> int:
    if not args.dt > 0:
        raise InputError(f"--dt: must be positive, got {args.dt}")
    if args.motions and not args.suite:
        raise InputError("--motions: only with --suite")
    if args.suite:
        if args.task or args.input:
            raise InputError("give either TASK and PLAN|MOTION or --suite, not both")
        _, entries = load_suite(args.suite)
        entries = entries[: args.limit] if args.limit is not None else entries
        jobs, skipped = [], 0
        for n, e in enumerate(entries):
            if args.motions:
                path = Path(args.motions.replace("{task}", e.task.name))
                if not path.is_file():
                    print(f"[{n + 1}/{len(entries)}] {e.task.name}: no motion file {path}, skipped", flush=True)
                    skipped += 1
                    continue
                motion = load_motion(path)
                reason = mismatch(motion, e.task)
                if reason is not None:
                    raise InputError(f"{path}: {reason}")
            else:
                motion = handling.execute_plan(e.task, e.reference_plan, dt=args.dt)
            jobs.append((e.task.name, motion))
            print(f"[{n + 1}/{len(entries)}] {e.task.name}: {motion.n_samples} samples", flush=True)
    else:
        if not (args.task and args.input):
            raise InputError("TASK and PLAN|MOTION are required (or --suite)")
        task = load_task(args.task)
        jobs, skipped = [(task.name, _motion_of(task, args.input, args.dt))], 0
    per_job = [physics_batch.trajectories_from_motion(m) for _, m in jobs]
    flat = [t for ts in per_job for t in ts]
    results = []
    if flat:
        start = time.perf_counter()
        batch = physics_batch.make_batch(flat)
        results = val.validate(batch, args.backend, **_backend_options(args))
        elapsed = time.perf_counter() - start
        print(f"simulated {batch.size} stretches x {batch.n_steps} steps on {args.backend} in {elapsed:.1f} s")
    reports, k = [], 0
    for (name, motion), ts in zip(jobs, per_job):
        reports.append(task_report(name, motion, ts, results[k : k + len(ts)]))
        k += len(ts)
    for r in reports:
        print(f"{r['task']}: {'PASS' if r['passed'] else 'FAIL'}")
        for m in r["moves"]:
            print("  " + _line(m))
    if args.json:
        save_report(validation_report(args.backend, reports), args.json)
    passed = sum(r["passed"] for r in reports)
    missing = f" ({skipped} skipped: no motion file)" if skipped else ""
    print(f"{passed}/{len(reports)} tasks pass physics validation{missing}")
    return 0 if passed == len(reports) and not skipped else 1
