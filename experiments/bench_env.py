"""Env steps per second of the JAX environment with random legal actions (the mask is computed
every step, auto-reset on), against the NumPy reference stepping the same tasks.

    python experiments/bench_env.py [--n 8 16] [--batch 1 16 256 4096 65536] [--out PATH]

Prints a table and writes JSON (default out/bench/env.json). Also reports XLA's own cost analysis
(flops and bytes accessed) of one env step, and a split of the time between the mask alone and
the whole step.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from benchlib import git_commit  # noqa: E402

import envs  # noqa: E402
from reconfig import generate, rules  # noqa: E402
from reconfig.task import write_json_atomic  # noqa: E402


def _tasks(n: int, count: int, roll: bool):
    return [e.task for e in generate.make_suite("scramble", n, count, seed=0, depth=10, roll_actions=roll)]


def reference_steps_per_second(tasks, seconds: float, max_steps: int, seed: int = 0) -> float:
    """The NumPy reference stepping random legal actions through the same tasks, with resets."""
    rng = np.random.default_rng(seed)
    task = tasks[0]
    state, steps, count = rules.State.of(task), 0, 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        legal = np.argwhere(rules.legal_mask(task, state))
        state = rules.apply(task, state, tuple(legal[rng.integers(len(legal))]))
        steps, count = steps + 1, count + 1
        if rules.solved(task, state) or steps >= max_steps:
            task = tasks[rng.integers(len(tasks))]
            state, steps = rules.State.of(task), 0
    return count / (time.perf_counter() - start)


def _timed(fn, args, repeats: int) -> float:
    jax.block_until_ready(fn(*args))  # compile and warm up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def bench_jax(env, batch: int, steps: int, repeats: int, parts: bool) -> dict:
    """Steps per second of ``random_rollout`` (reset excluded), and the time per batched step of
    its parts on the same batch: the mask alone, the action draw, the move alone."""
    rollout = jax.jit(envs.random_rollout, static_argnums=(2, 3))

    def run(key, length):
        states, illegal, finished = rollout(env, key, batch, length)
        return states.steps, illegal, finished

    key = jax.random.key(batch)
    seconds = _timed(lambda: run(key, steps), (), repeats)
    reset_seconds = _timed(lambda: run(key, 1), (), repeats)  # reset plus one step
    _, illegal, finished = run(key, steps)
    step_seconds = max(seconds - reset_seconds, 1e-12) / (steps - 1)

    row = {
        "batch": batch, "steps": steps, "seconds": seconds,
        "steps_per_second": batch / step_seconds, "step_us": step_seconds * 1e6,
        "illegal": int(np.sum(illegal)), "episodes": int(np.sum(finished)),
    }
    if not parts:
        return row
    auto = envs.AutoReset(env)
    states, ts = jax.jit(lambda k: envs.batch_reset(auto, k, batch))(key)
    u = jax.random.uniform(key, (batch,))
    split = {
        "mask": (lambda s: envs.legal_mask(s.positions, s.rotations, s.task.bounds, env.n_rolls).sum(), (states,)),
        "pick": (lambda u, m: envs.wrappers.pick_legal(u, m), (u, ts.observation.action_mask)),
        "move": (lambda s, a: env.transition(s, a)[0].positions, (states, jnp.zeros(batch, jnp.int32))),
    }
    return row | {f"{name}_us": _timed(jax.jit(jax.vmap(f)), args, repeats) * 1e6 for name, (f, args) in split.items()}


def step_cost(env) -> dict:
    """XLA's cost analysis of one unbatched env step (observation included, as the rollout uses it)."""
    state, ts = jax.jit(env.reset)(jax.random.key(0))
    compiled = jax.jit(lambda s, a: env.step(s, a)[1].observation.action_mask).lower(state, jnp.int32(0)).compile()
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return {"flops": float(cost.get("flops", -1)), "bytes_accessed": float(cost.get("bytes accessed", -1))}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, nargs="+", default=[8, 16])
    parser.add_argument("--batch", type=int, nargs="+", default=[1, 16, 256, 4096, 65536])
    parser.add_argument("--roll", action="store_true", help="roll actions (A = N*N*6*4)")
    parser.add_argument("--work", type=int, default=2**16, help="env steps per timed call (per batch size)")
    parser.add_argument("--max-scan", type=int, default=500, help="longest scan per timed call")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--parts-from", type=int, default=4096, help="time the parts from this batch size up")
    parser.add_argument("--ref-seconds", type=float, default=3.0)
    parser.add_argument("--out", default="out/bench/env.json")
    args = parser.parse_args(argv)

    device = jax.devices()[0]
    machine = {"platform": device.platform, "device": device.device_kind, "jax": jax.__version__,
               "python": platform.python_version(), "cpus": os.cpu_count(), "commit": git_commit()}
    machine["load_average_start"] = os.getloadavg()
    print(f"# {machine}", flush=True)
    results = []
    for n in args.n:
        tasks = _tasks(n, 32, args.roll)
        env = envs.from_suite(tasks)
        ref = reference_steps_per_second(tasks, args.ref_seconds, env.params.max_steps)
        cost = step_cost(env)
        print(f"# N={n}: NumPy reference {ref:.1f} steps/s; XLA cost of one step: {cost}", flush=True)
        for batch in args.batch:
            steps = int(min(args.max_scan, max(8, args.work // batch)))
            row = bench_jax(env, batch, steps, args.repeats, batch >= args.parts_from)
            row.update(n=n, roll=args.roll, reference_steps_per_second=ref,
                       speedup=row["steps_per_second"] / ref, **cost)
            results.append(row)
            split = ", ".join(f"{k[:-3]} {row[k]:.1f}" for k in ("mask_us", "pick_us", "move_us") if k in row)
            print(f"N={n:3d} B={batch:6d} T={steps:4d}  {row['steps_per_second']:12.4g} steps/s  "
                  f"step {row['step_us']:9.2f} us ({split})  x{row['speedup']:10.4g} vs NumPy  "
                  f"illegal={row['illegal']}", flush=True)
    print()
    print("| N | batch | env steps/s | step (us) | mask (us) | pick (us) | move (us) | speed-up vs NumPy |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in results:
        split = " | ".join(f"{r[k]:.1f}" if k in r else "" for k in ("mask_us", "pick_us", "move_us"))
        print(f"| {r['n']} | {r['batch']} | {r['steps_per_second']:.3g} | {r['step_us']:.1f} | {split} | {r['speedup']:.3g} |")
    machine["load_average_end"] = os.getloadavg()
    write_json_atomic(args.out, {"machine": machine, "args": vars(args), "results": results})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
