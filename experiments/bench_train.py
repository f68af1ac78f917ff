"""Training throughput: env steps per second of whole jitted training runs (compile excluded).

Each row compiles ``jax.vmap(make_train(config))`` over ``seeds`` seeds once, then times one
complete run of the budget (imitation phase included when the config has one). Prints a table
and writes JSON (default out/bench/train.json).

    python experiments/bench_train.py                       # this CPU: small rows
    python experiments/bench_train.py --preset gpu          # one GPU: N = 16, paper network
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import jax

from reconfig.task import write_json_atomic
from train import config as train_config
from train.loop import make_train

#: (label, config file, overrides, seeds)
PRESETS = {
    "cpu": [
        ("a2c n8 paper-net", "experiments/a3c.toml", ["env.suite=\"experiments/suites/train-n8.json\"",
                                                      "train.total_steps=24576", "train.chunks=4"], 1),
        ("ppo n8 paper-net", "experiments/ppo.toml", ["env.suite=\"experiments/suites/train-n8.json\"",
                                                      "train.total_steps=24576", "train.chunks=4"], 1),
    ],
    "gpu": [
        ("a2c (A3C) 400k", "experiments/a3c.toml", [], 1),
        ("a2c (A3C) 400k", "experiments/a3c.toml", [], 128),
        ("ppo 400k", "experiments/ppo.toml", [], 128),
        ("sac 400k", "experiments/sac.toml", ["algo.buffer_size=100000"], 8),
        ("IL+A3C (paper.toml)", "experiments/paper.toml", [], 4),
    ],
}


def bench_row(label: str, path: str, overrides: list[str], seeds: int) -> dict:
    config = train_config.load(path, overrides + [f"train.num_seeds={seeds}"])
    trainer = make_train(config)
    keys = jax.random.split(jax.random.PRNGKey(0), seeds)
    t0 = time.perf_counter()
    compiled = jax.jit(jax.vmap(trainer)).lower(keys).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(keys))  # warm-up run
    t0 = time.perf_counter()
    runner, metrics = jax.block_until_ready(compiled(keys))
    run_s = time.perf_counter() - t0
    il_steps = config.imitation.steps if config.imitation.kind == "gail" else 0
    steps = (trainer.total_steps + il_steps) * seeds
    return {
        "label": label, "config": path, "algo": config.algo.name, "imitation": config.imitation.kind,
        "network": config.network.kind, "n_modules": trainer.env.n_modules, "seeds": seeds,
        "num_envs": config.algo.num_envs, "steps_per_seed": trainer.total_steps + il_steps,
        "compile_s": round(compile_s, 2), "run_s": round(run_s, 4), "env_steps_per_s": steps / run_s,
        "final_mean_return": float(metrics["mean_return"][:, -1].mean()),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", choices=sorted(PRESETS), default="cpu")
    parser.add_argument("--out", default="out/bench/train.json")
    args = parser.parse_args(argv)
    device = jax.devices()[0]
    machine = f"{device.platform}: {getattr(device, 'device_kind', '')} ({platform.node()})"
    print(f"bench_train ({args.preset}) on {machine}")
    header = f"{'run':<22} {'N':>3} {'seeds':>5} {'envs':>5} {'steps/seed':>10} {'compile s':>9} {'run s':>8} {'env steps/s':>12}"
    print(header)
    rows = []
    for label, path, overrides, seeds in PRESETS[args.preset]:
        row = bench_row(label, path, overrides, seeds)
        rows.append(row)
        print(f"{label:<22} {row['n_modules']:>3} {seeds:>5} {row['num_envs']:>5} {row['steps_per_seed']:>10,d} "
              f"{row['compile_s']:>9.1f} {row['run_s']:>8.3f} {row['env_steps_per_s']:>12,.0f}", flush=True)
    out = Path(args.out)
    write_json_atomic(out, {"preset": args.preset, "machine": machine, "jax": jax.__version__, "rows": rows})
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
