"""Env steps and training steps per second against the number of devices (data parallelism).

    python experiments/bench_scaling.py [--devices 1 2 4 8] [--n 16] [--batch 65536] [--config FILE]

For each device count D (up to the devices present) the same program runs on a mesh of D
devices: random-legal-action env steps with the batch split by ``shard_map`` (each device steps
its slice; no communication), and training chunks of ``--config`` with ``train.sharding``'s
``envs`` layout (one run's env batch split, gradients averaged by the partitioner). Scaling
efficiency = rate(D) / (D * rate(1)). Prints a table, writes JSON (default out/bench/scaling.json).

On a CPU, ``XLA_FLAGS=--xla_force_host_platform_device_count=4`` gives 4 devices that share the
same cores: that checks the code path, it does not measure scaling.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax
from jax.sharding import PartitionSpec

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import envs  # noqa: E402
from reconfig.core import generate  # noqa: E402
from reconfig.core.io import write_json_atomic  # noqa: E402
from train import sharding  # noqa: E402
from train.algorithms import make_train  # noqa: E402
from train.config import load, replace  # noqa: E402

try:
    from jax import shard_map
except ImportError:  # jax < 0.6
    from jax.experimental.shard_map import shard_map


def _timed(fn, *args, repeats: int = 3) -> float:
    """Best wall time of ``fn(*args)`` after one warm-up call (which compiles)."""
    jax.block_until_ready(fn(*args))
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return best


def env_rate(env, mesh, batch: int, steps: int) -> float:
    """Env steps per second of ``batch`` auto-reset envs split over ``mesh`` by shard_map."""
    per_device = batch // mesh.devices.size

    def local(keys):
        key = keys[0]
        _, illegal, _ = envs.random_rollout(env, key, per_device, steps)
        return illegal[None]

    # check_vma off: the per-device rollout's scan carries start device-invariant (constants).
    run = jax.jit(shard_map(local, mesh=mesh, in_specs=PartitionSpec(sharding.AXIS),
                            out_specs=PartitionSpec(sharding.AXIS), check_vma=False))
    keys = jax.random.split(jax.random.PRNGKey(0), mesh.devices.size)
    return batch * steps / _timed(run, keys)


def train_rate(config, mesh) -> float:
    """Env steps per second of training chunks (rollout + update) in the ``envs`` layout."""
    trainer = make_train(config)
    keys = jax.random.split(jax.random.PRNGKey(0), config.train.num_seeds)
    init = jax.vmap(trainer.init, in_axes=(0, None, None))
    chunk = jax.vmap(trainer.chunk, in_axes=(0, None, None))
    mode = "none" if mesh.devices.size == 1 else "envs"
    program = sharding.shard_program(init, chunk, keys, (trainer.env, trainer.expert), mesh, mode,
                                     config.algo.num_envs)
    runner = program.init(keys, trainer.env, trainer.expert)
    step = lambda r: program.chunk(r, trainer.env, trainer.expert)[0]  # noqa: E731
    seconds = _timed(step, runner, repeats=2)
    return trainer.steps_per_chunk * config.train.num_seeds / seconds


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--devices", type=int, nargs="+", default=[1, 2, 4, 8])
    p.add_argument("--n", type=int, default=16, help="modules per task")
    p.add_argument("--batch", type=int, default=65536, help="env batch for the env-step rate")
    p.add_argument("--steps", type=int, default=64, help="env steps per timed call")
    p.add_argument("--config", default="experiments/paper.toml", help="training config for the train rate")
    p.add_argument("--set", dest="overrides", action="append", default=[], help="config override key=value")
    p.add_argument("--out", default="out/bench/scaling.json")
    args = p.parse_args(argv)

    tasks = [e.task for e in generate.make_suite("scramble", args.n, 32, seed=0, depth=args.n)]
    env = envs.from_suite(tasks)
    config = load(args.config, args.overrides)
    config = replace(config, imitation={"kind": "none"}, train={"num_seeds": 1, "chunks": 1,
                     "total_steps": config.algo.num_envs * config.algo.num_steps * 4})
    counts = [d for d in args.devices if d <= jax.device_count()]
    rows = []
    for d in counts:
        mesh = sharding.data_mesh(d)
        rows.append({"devices": d, "env_steps_per_s": env_rate(env, mesh, args.batch, args.steps),
                     "train_steps_per_s": train_rate(config, mesh)})
    base = rows[0] if rows and rows[0]["devices"] == 1 else None
    print(f"{jax.devices()[0].device_kind} x {jax.device_count()}, N={args.n}, env batch {args.batch}, "
          f"train {args.config} (num_envs {config.algo.num_envs})")
    print(f"{'devices':>8} {'env steps/s':>14} {'eff':>6} {'train steps/s':>14} {'eff':>6}")
    for r in rows:
        for key in ("env", "train"):
            rate = r[f"{key}_steps_per_s"]
            r[f"{key}_efficiency"] = rate / (r["devices"] * base[f"{key}_steps_per_s"]) if base else float("nan")
        print(f"{r['devices']:>8} {r['env_steps_per_s']:>14.3e} {r['env_efficiency']:>6.2f} "
              f"{r['train_steps_per_s']:>14.3e} {r['train_efficiency']:>6.2f}")
    skipped = [d for d in args.devices if d > jax.device_count()]
    if skipped:
        print(f"not run (only {jax.device_count()} devices): {skipped}")
    write_json_atomic(args.out, {"device_kind": jax.devices()[0].device_kind, "device_count": jax.device_count(),
                                 "n_modules": args.n, "batch": args.batch, "config": args.config,
                                 "rows": rows, "not_run": skipped})
    print(json.dumps({"written": args.out}))


if __name__ == "__main__":
    main()
