"""Env steps per second of the JAX environment with random legal actions (the mask is computed
every step, auto-reset on), against the NumPy reference stepping the same tasks.

    python experiments/bench_env.py [--n 8 16] [--batch 1 16 256 4096 65536] [--draw rank argmax]
                                    [--check-draws] [--row-seconds S] [--out PATH]
    python experiments/bench_env.py --preset gpu [--out PATH]

Every (N, draw, batch) row runs in its own process under its own time limit (``--row-seconds``),
so a slow or failing row cannot take the others with it, and the JSON (default
out/bench/env.json) is rewritten after each row. A row reports the rollout's steps per second,
the illegal actions it drew, the time per batched step of its parts jitted alone (mask, draw,
move) from ``--parts-from`` up, and with ``--check-draws`` the counts of ``envs.wrappers.
draw_checks`` over a second, checked rollout of the same key (all but ``no_legal_action`` must
be 0). The first row of each N also reports XLA's cost analysis (flops, bytes) of one env step.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from benchlib import git_commit  # noqa: E402

from envs.wrappers import DRAWS  # noqa: E402
from reconfig.core import generate, rules  # noqa: E402
from reconfig.core.io import write_json_atomic  # noqa: E402

#: ``--preset gpu``: the rows of issue 14 on one GPU (N = 16, the rank draw at B = 4096 to 2**20
#: with checks and parts) and the arg-max draw beside it at 65536 (``compare_draws``: checks, no
#: parts); five row processes of at most 100 s each, inside one 10-minute device call.
PRESETS = {
    "gpu": {"n": [16], "batch": [4096, 65536, 262144, 1048576], "draw": ["rank"], "compare_draws": [65536],
            "work": 2**24, "max_scan": 200, "repeats": 3, "ref_seconds": 2.0, "row_seconds": 100,
            "check_draws": True, "parts_from": 4096},
}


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
    import jax

    jax.block_until_ready(fn(*args))  # compile and warm up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def step_cost(env) -> dict:
    """XLA's cost analysis of one unbatched env step (observation included, as the rollout uses it)."""
    import jax
    import jax.numpy as jnp

    state, _ = jax.jit(env.reset)(jax.random.key(0))
    compiled = jax.jit(lambda s, a: env.step(s, a)[1].observation.action_mask).lower(state, jnp.int32(0)).compile()
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return {"flops": float(cost.get("flops", -1)), "bytes_accessed": float(cost.get("bytes accessed", -1))}


def bench_row(spec: dict) -> dict:
    """One row, in this process: steps per second of ``random_rollout`` (reset subtracted), its
    illegal draws, and optionally the parts and the checked rollout."""
    import jax
    import jax.numpy as jnp

    import envs
    from envs import wrappers

    n, batch, steps, draw, repeats = spec["n"], spec["batch"], spec["steps"], spec["draw"], spec["repeats"]
    env = envs.from_suite(_tasks(n, 32, spec["roll"]))
    device = jax.devices()[0]
    row = {"n": n, "batch": batch, "steps": steps, "draw": draw, "roll": spec["roll"],
           "device": device.device_kind, "platform": device.platform, "jax": jax.__version__}
    if spec.get("cost"):
        row.update(step_cost(env))
    key = jax.random.key(batch)
    rollout = jax.jit(envs.random_rollout, static_argnums=(2, 3), static_argnames=("draw", "check_draws"))
    auto = envs.AutoReset(env)
    reset = jax.jit(lambda k: envs.batch_reset(auto, k, batch)[0].steps)

    def run():
        states, illegal, finished = rollout(env, key, batch, steps, draw=draw)
        return states.steps, illegal, finished

    seconds = _timed(run, (), repeats)
    reset_seconds = _timed(reset, (jax.random.split(key)[1],), repeats)
    _, illegal, finished = run()
    step_seconds = max(seconds - reset_seconds, 1e-12) / steps
    row.update(seconds=seconds, reset_seconds=reset_seconds, steps_per_second=batch / step_seconds,
               step_us=step_seconds * 1e6, illegal=int(np.sum(illegal)), episodes=int(np.sum(finished)))
    if spec["check_draws"]:
        _, _, _, checks = rollout(env, key, batch, steps, draw=draw, check_draws=True)
        row["checks"] = {name: int(np.sum(v)) for name, v in checks.items()}
    if spec["parts"]:
        states, ts = jax.jit(lambda k: envs.batch_reset(auto, k, batch))(key)
        parts = {
            "mask": (lambda s: envs.legal_mask(s.positions, s.rotations, s.task.bounds, env.n_rolls).sum(), (states,)),
            "move": (lambda s, a: env.transition(s, a)[0].positions, (states, jnp.zeros(batch, jnp.int32))),
        }
        for name, (f, args) in parts.items():
            row[f"{name}_us"] = _timed(jax.jit(jax.vmap(f)), args, repeats) * 1e6
        draw_one = jax.jit(lambda k, m: wrappers.draw_actions(k, m, draw))
        row["draw_us"] = _timed(draw_one, (key, ts.observation.action_mask), repeats) * 1e6
    return row


def _run_row(spec: dict, seconds: float) -> dict:
    """``bench_row`` in a child process under a time limit; a row that fails or runs out says so."""
    cmd = [sys.executable, __file__, "--row", json.dumps(spec)]
    start = time.perf_counter()
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds)
    except subprocess.TimeoutExpired:
        return spec | {"error": f"timed out after {seconds:.0f} s"}
    lines = [line for line in out.stdout.splitlines() if line.startswith("{")]
    if out.returncode != 0 or not lines:
        return spec | {"error": f"exit {out.returncode}: {out.stderr.strip().splitlines()[-1:] or ''}"}
    return json.loads(lines[-1]) | {"wall_seconds": time.perf_counter() - start}


def _print_row(r: dict) -> None:
    if "error" in r:
        print(f"N={r['n']:3d} B={r['batch']:8d} {r['draw']:6s}  {r['error']}", flush=True)
        return
    split = ", ".join(f"{k[:-3]} {r[k]:.1f}" for k in ("mask_us", "draw_us", "move_us") if k in r)
    checks = f"  checks={r['checks']}" if "checks" in r else ""
    print(f"N={r['n']:3d} B={r['batch']:8d} {r['draw']:6s} T={r['steps']:4d}  {r['steps_per_second']:12.4g} steps/s  "
          f"step {r['step_us']:9.2f} us ({split})  x{r['speedup']:10.4g} vs NumPy  illegal={r['illegal']}{checks}",
          flush=True)


def _table(results: list) -> None:
    print()
    print("| N | draw | batch | scan T | env steps/s | step (us) | mask (us) | draw (us) | move (us) | speed-up vs NumPy "
          "| illegal drawn | check failures |")
    print("| ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in results:
        if "error" in r:
            print(f"| {r['n']} | {r['draw']} | {r['batch']} | {r['steps']} | {r['error']} | | | | | | | |")
            continue
        split = " | ".join(f"{r[k]:.1f}" if k in r else "" for k in ("mask_us", "draw_us", "move_us"))
        failures = "" if "checks" not in r else sum(v for k, v in r["checks"].items() if k != "no_legal_action")
        print(f"| {r['n']} | {r['draw']} | {r['batch']} | {r['steps']} | {r['steps_per_second']:.3g} | {r['step_us']:.1f} "
              f"| {split} | {r['speedup']:.3g} | {r['illegal']} | {failures} |")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", choices=sorted(PRESETS), help="a fixed set of rows (overrides the sizes below)")
    parser.add_argument("--n", type=int, nargs="+", default=[8, 16])
    parser.add_argument("--batch", type=int, nargs="+", default=[1, 16, 256, 4096, 65536])
    parser.add_argument("--draw", nargs="+", default=["rank"], choices=DRAWS, help="action draws")
    parser.add_argument("--roll", action="store_true", help="roll actions (A = N*N*6*4)")
    parser.add_argument("--work", type=int, default=2**16, help="env steps per timed call (per batch size)")
    parser.add_argument("--max-scan", type=int, default=500, help="longest scan per timed call")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--parts-from", type=int, default=4096, help="time the parts from this batch size up")
    parser.add_argument("--check-draws", action="store_true", help="also run the checked rollout of each row")
    parser.add_argument("--row-seconds", type=float, default=600.0, help="time limit of each row's process")
    parser.add_argument("--ref-seconds", type=float, default=3.0)
    parser.add_argument("--out", default="out/bench/env.json")
    parser.add_argument("--row", help=argparse.SUPPRESS)  # internal: run one row spec (JSON) here
    args = parser.parse_args(argv)
    if args.row:
        print(json.dumps(bench_row(json.loads(args.row))), flush=True)
        return 0
    compare = []
    if args.preset:
        preset = PRESETS[args.preset]
        compare = preset["compare_draws"]
        for name in ("n", "batch", "draw", "work", "max_scan", "repeats", "ref_seconds", "row_seconds", "check_draws",
                     "parts_from"):
            setattr(args, name, preset[name])

    machine = {"python": platform.python_version(), "cpus": os.cpu_count(), "commit": git_commit(),
               "load_average_start": os.getloadavg()}
    print(f"# {machine}", flush=True)
    results = []
    for n in args.n:
        tasks = _tasks(n, 32, args.roll)
        ref = reference_steps_per_second(tasks, args.ref_seconds, 100)
        print(f"# N={n}: NumPy reference {ref:.1f} steps/s (this machine's CPU)", flush=True)
        for batch in args.batch:
            extra = [d for d in DRAWS if d not in args.draw] if batch in compare else []
            for draw in args.draw + extra:
                spec = {"n": n, "batch": batch, "steps": int(min(args.max_scan, max(8, args.work // batch))),
                        "draw": draw, "roll": args.roll, "repeats": args.repeats, "check_draws": args.check_draws,
                        "parts": batch >= args.parts_from and draw not in extra,
                        "cost": not results or results[-1]["n"] != n}
                row = _run_row(spec, args.row_seconds)
                row.update(reference_steps_per_second=ref)
                if "steps_per_second" in row:
                    row["speedup"] = row["steps_per_second"] / ref
                results.append(row)
                _print_row(row)
                machine["load_average_end"] = os.getloadavg()
                write_json_atomic(args.out, {"machine": machine, "args": vars(args), "results": results})
    _table(results)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
