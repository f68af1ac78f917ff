"""Benchmark of physics validation: simulated arm steps and trajectories per second.

    .venv/bin/python experiments/bench_physics.py [--backends cpu mjx] [--batches 1 16 256 4096]
        [--steps 200] [--reps 3] [--variants] [--out out/bench/physics.json]

Trajectories are real: the stretches of arm motion of the first task of the held-out N=16 suite
(``reconfig.arm.handling`` executes its reference plan), cut into windows of ``--steps`` simulation
steps over 16 structure slots and repeated to fill each batch. A timed run is a whole
validation (initial states, simulation, verdict metrics folded per trajectory); MJX times
exclude compilation (one untimed run per shape first). ``--variants`` also times, at
``--variant-batch``, the C back end without its free-space pre-pass (the model as it was before
it), with one solver iteration, with Euler integration, on one thread, and MJX without the
contact caps, to show what limits the speed; each C variant row counts the verdicts that differ
from the default's on the same batch. ``--whole`` adds a row for one validation of the whole
motion (its stretches at their own lengths, as ``reconfig validate`` runs it). The table prints
the device; ratios only between rows of one run.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import mujoco
import numpy as np

from reconfig.arm import handling
from reconfig.core.io import write_json_atomic
from reconfig.core.task import load_suite
from reconfig.physics import batch as physics_batch
from reconfig.physics import mjmodel
from reconfig.physics import validate as val

SUITE = Path(__file__).parent / "suites" / "heldout-n16.json"
N_SLOTS = 16


def stretches() -> list[physics_batch.Trajectory]:
    """The real motion stretches of one N=16 task (its reference plan executed by the arm)."""
    _, entries = load_suite(SUITE)
    entry = next(e for e in entries if e.reference_plan)
    return physics_batch.trajectories_from_motion(handling.execute_plan(entry.task, entry.reference_plan, dt=0.05))


def windows(steps: int, whole: list[physics_batch.Trajectory]) -> list[physics_batch.Trajectory]:
    """Windows of ``steps`` samples of the stretches ``whole``."""
    out = []
    for t in whole:
        for start in range(0, len(t.q) - steps + 1, steps):
            mask = None if t.clearance_mask is None else t.clearance_mask[start : start + steps]
            out.append(physics_batch.Trajectory(t.q[start : start + steps], t.base_frame, t.cells, t.carried, mask))
    return out


def batch_of(pool: list[physics_batch.Trajectory], size: int) -> physics_batch.Batch:
    return physics_batch.make_batch([pool[b % len(pool)] for b in range(size)], n_slots=N_SLOTS)


def model_variant(iterations: int | None = None, contacts: int | None = None, integrator: str | None = None):
    """The structure model with other solver iterations, integrator or MJX contact cap (-1: no cap)."""
    model = mjmodel.structure_model(N_SLOTS)
    if iterations is not None:
        model.opt.iterations = iterations
    if integrator is not None:
        model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    if contacts is not None:
        for name in ("max_contact_points", "max_geom_pairs"):
            model.numeric_data[model.numeric(name).id] = contacts
    return model


def time_cpu(batch: physics_batch.Batch, reps: int, model=None, free_space: bool = True, nthread: int | None = None,
             padding: float | None = None):
    """Median wall and process CPU seconds of a validation (CPU seconds count every thread,
    so they show the cost on a machine shared with other work), thread count, the folded
    metrics of the last run and the simulator's routing counts."""
    from reconfig.physics.validate_cpu import Simulator

    sim = Simulator(N_SLOTS, model=model, free_space=free_space, nthread=nthread)
    if padding is not None:
        sim.padding = padding
    times, cpu = [], []
    for _ in range(reps):
        sim.stats = {"slots": {}, "reruns": 0}  # the last run's routing
        start, start_cpu = time.perf_counter(), time.process_time()
        reduced = sim.reduce(batch, chunk=max(64, batch.size // (4 * sim.nthread)))
        times.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return float(np.median(times)), float(np.median(cpu)), sim.nthread, reduced, sim.stats


def time_mjx(batch: physics_batch.Batch, reps: int, model=None) -> float:
    import jax

    from reconfig.physics import validate_mjx

    run = validate_mjx.make_validator(N_SLOTS, model=model)
    data = jax.device_put(validate_mjx.device_batch(batch))
    jax.block_until_ready(run(data))  # compile
    times = []
    for _ in range(reps):
        start = time.perf_counter()
        jax.block_until_ready(run(data))
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def device_name(backend: str, nthread: int | None = None) -> str:
    if backend == "mjx":
        import jax

        d = jax.devices()[0]
        return f"{d.platform}:{getattr(d, 'device_kind', d.platform)}"
    return f"cpu:{platform.processor() or platform.machine()} x{nthread or os.cpu_count()} threads"


def row(backend, device, batch, steps, seconds, variant="default", cpu_seconds=None, **extra) -> dict:
    """One table row; ``steps`` per trajectory, or the batch's valid steps when None."""
    total = int(batch.valid.sum()) if steps is None else batch.size * steps
    return {
        "backend": backend, "device": device, "variant": variant, "batch": batch.size, "steps": total // batch.size,
        "seconds": seconds, "steps_per_s": total / seconds, "trajectories_per_s": batch.size / seconds,
        "steps_per_cpu_s": None if cpu_seconds is None else total / cpu_seconds, **extra,
    }


def differing(reduced: dict, reference: dict) -> dict:
    """How many trajectories' verdicts (pass or fail, reason) differ, and the largest
    difference of any verdict number."""
    from reconfig.physics import verdict

    pairs = list(zip(verdict.verdicts(reduced), verdict.verdicts(reference)))
    return {
        "verdicts_differ": sum((a.passed, a.reason) != (b.passed, b.reason) for a, b in pairs),
        "largest_metric_difference": max(float(np.max(np.abs(np.asarray(reduced[k], float) - np.asarray(reference[k], float))))
                                         for k in reduced),
    }


#: The C back end as it was before the pre-pass and the length-aware chunks.
BEFORE = {"free_space": False, "padding": float("inf")}
CPU_VARIANTS = {
    "before (no pre-pass, count chunks)": BEFORE,
    "pre-pass off": {"free_space": False},
    "iterations=1": {"model": {"iterations": 1}},
    "integrator=euler": {"model": {"integrator": "euler"}},
    "1 thread": {"nthread": 1},
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backends", nargs="+", default=["cpu"], choices=val.BACKENDS)
    parser.add_argument("--batches", nargs="+", type=int, default=[1, 16, 256, 1024, 4096, 8192])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--variants", action="store_true", help="also time solver and contact variants")
    parser.add_argument("--variant-batch", type=int, default=4096, help="batch size of the variants")
    parser.add_argument("--whole", action="store_true", help="also time one validation of the whole motion (C)")
    parser.add_argument("--out", default="out/bench/physics.json")
    args = parser.parse_args()

    whole = stretches()
    pool = windows(args.steps, whole)
    print(f"{len(pool)} windows of {args.steps} steps from real N=16 motion; {N_SLOTS} structure slots", flush=True)
    rows = []
    for backend in args.backends:
        for size in args.batches:
            batch = batch_of(pool, size)
            if backend == "cpu":
                seconds, cpu_seconds, nthread, _, stats = time_cpu(batch, args.reps)
                rows.append(row(backend, device_name("cpu", nthread), batch, args.steps, seconds,
                                cpu_seconds=cpu_seconds, routing=stats))
            else:
                seconds = time_mjx(batch, args.reps)
                rows.append(row(backend, device_name("mjx"), batch, args.steps, seconds))
            print(f"  {backend} batch {size}: {rows[-1]['steps_per_s']:.3g} steps/s", flush=True)
        if args.variants and backend == "cpu":
            batch = batch_of(pool, args.variant_batch)
            seconds, cpu_seconds, nthread, reference, stats = time_cpu(batch, args.reps)
            rows.append(row(backend, device_name("cpu", nthread), batch, args.steps, seconds, "default",
                            cpu_seconds, routing=stats, verdicts_differ=0))
            for name, kw in CPU_VARIANTS.items():
                kw = dict(kw)
                model = model_variant(**kw.pop("model")) if "model" in kw else None
                seconds, cpu_seconds, nthread, reduced, stats = time_cpu(batch, args.reps, model, **kw)
                rows.append(row(backend, device_name("cpu", nthread), batch, args.steps, seconds, name,
                                cpu_seconds, routing=stats, **differing(reduced, reference)))
                print(f"  {backend} {name} batch {batch.size}: {rows[-1]['steps_per_s']:.3g} steps/s, "
                      f"{rows[-1]['verdicts_differ']} verdicts differ", flush=True)
        if args.variants and backend == "mjx":
            batch = batch_of(pool, args.variant_batch)
            for name, kw in {"iterations=1": {"iterations": 1}, "contacts=unpruned": {"contacts": -1}}.items():
                seconds = time_mjx(batch, args.reps, model_variant(**kw))
                rows.append(row(backend, device_name("mjx"), batch, args.steps, seconds, name))
                print(f"  {backend} {name} batch {batch.size}: {rows[-1]['steps_per_s']:.3g} steps/s", flush=True)
        if args.whole and backend == "cpu":
            batch = physics_batch.make_batch(whole, n_slots=N_SLOTS)
            seconds, cpu_seconds, nthread, reference, stats = time_cpu(batch, args.reps)
            rows.append(row(backend, device_name("cpu", nthread), batch, None, seconds, "whole motion",
                            cpu_seconds, routing=stats, verdicts_differ=0))
            for name, kw in {"whole motion, pre-pass off": {"free_space": False}, "whole motion, before": BEFORE}.items():
                seconds, cpu_seconds, nthread, reduced, stats = time_cpu(batch, args.reps, **kw)
                rows.append(row(backend, device_name("cpu", nthread), batch, None, seconds, name,
                                cpu_seconds, routing=stats, **differing(reduced, reference)))
                print(f"  {backend} {name}: {rows[-1]['steps_per_s']:.3g} steps/s", flush=True)

    print(f"\n{'backend':7} {'device':34} {'variant':36} {'batch':>6} {'steps/s':>10} {'traj/s':>10} "
          f"{'steps/cpu-s':>12} {'differ':>6} {'max diff':>8}")
    for r in rows:
        per_cpu = "-" if r["steps_per_cpu_s"] is None else f"{r['steps_per_cpu_s']:.3g}"
        print(f"{r['backend']:7} {r['device'][:34]:34} {r['variant']:36} {r['batch']:6d} "
              f"{r['steps_per_s']:10.3g} {r['trajectories_per_s']:10.3g} {per_cpu:>12} {r.get('verdicts_differ', '-'):>6} "
              f"{r.get('largest_metric_difference', 0.0):8.1e}")
    write_json_atomic(args.out, {"benchmark": "physics", "steps": args.steps, "n_slots": N_SLOTS, "rows": rows})
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
