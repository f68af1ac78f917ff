"""Training throughput: env steps per second of whole jitted training programs (compile excluded).

Each row is one program ``jax.vmap(make_train(config))`` over ``seeds`` lanes (seeds or sweep
members: the same program either way) running ``--updates`` updates of ``envs`` envs x the
config's ``num_steps``; it is compiled ahead of time, then timed for one whole run. Every row runs
in its own process under ``--row-timeout`` seconds, so one slow or out-of-memory row cannot take
the others with it, and rows not started within ``--budget`` seconds are listed as not run.
Prints a table as rows finish and writes JSON after each (default out/bench/train.json).

Large batches: PPO keeps minibatches of at most ``--max-minibatch`` samples (more minibatches),
and A2C/PPO gradients are accumulated over microbatches of at most ``--max-microbatch`` samples
(per network), so memory stays bounded; both are ordinary config keys
(``algo.num_minibatches``, ``algo.microbatch_size``) that any config can set.

    python experiments/bench_train.py                       # this CPU: two small rows
    python experiments/bench_train.py --preset gpu          # one GPU, N = 16, in priority order
    python experiments/bench_train.py --preset grid         # the whole algorithm x network x envs x seeds grid
    python experiments/bench_train.py --preset scale-cpu    # N = 8 to 64: pairwise vs factored head (issue 15)
    python experiments/bench_train.py --preset scale-gpu    # the same at GPU size

Every row also reports XLA's memory analysis of the compiled program (``temp_mb``: scratch
memory; ``args_mb``: inputs) and the process's peak resident memory (``max_rss_mb``).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "experiments"))

#: Base config and overrides of each algorithm.
ALGOS = {
    "a2c": ("experiments/a3c.toml", []),
    "ppo": ("experiments/ppo.toml", []),
    "sac": ("experiments/sac.toml", ["algo.buffer_size=100000"]),
    "gail": ("experiments/a3c.toml", ["algo.name=\"gail\"", "algo.policy=\"a2c\""]),
    "gail-ppo": ("experiments/ppo.toml", ["algo.name=\"gail\"", "algo.policy=\"ppo\""]),
    "bc": ("experiments/ppo.toml", ["algo.name=\"bc\"", "imitation.kind=\"none\"", "imitation.batch_size=4096"]),
}
NETWORKS = {
    "paper": [],
    "attention": ["network.kind=\"attention\"", "network.width=64", "network.layers=2", "network.heads=4",
                  "network.hidden=[128]"],
}
MAX_MICROBATCH = {"paper": 32768, "attention": 4096}
#: Overrides every row of a preset gets (before ``--set``).
PRESET_SETS = {"cpu": ["env.suite=\"experiments/suites/train-n8.json\"", "env.max_steps=24"]}
#: Program-layout variants of the latency preset: (label, overrides, XLA_FLAGS added).
CUDA_GRAPH_LOOPS = "--xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL"
#: (algo, network, envs, seeds[, variant label, overrides, XLA flags])
PRESETS = {
    "cpu": [("a2c", "paper", 16, 1), ("ppo", "attention", 16, 2)],
    "gpu": [
        ("ppo", "attention", 1024, 1), ("ppo", "attention", 8192, 1), ("ppo", "attention", 16384, 1),
        ("a2c", "paper", 32, 1), ("a2c", "paper", 1024, 1), ("a2c", "paper", 8192, 1),
        ("a2c", "paper", 32, 16), ("a2c", "paper", 32, 128), ("a2c", "paper", 1024, 128),
        ("ppo", "paper", 8192, 1), ("ppo", "paper", 1024, 16), ("ppo", "attention", 32, 128),
        ("ppo", "attention", 1024, 16), ("gail", "paper", 1024, 1), ("gail-ppo", "attention", 1024, 1),
        ("sac", "paper", 1024, 1), ("sac", "attention", 1024, 1), ("bc", "attention", 1024, 1),
    ],
    "latency": [
        ("a2c", "paper", 32, 1, "plain", [], ""),
        ("a2c", "paper", 32, 1, "unroll 24", ["train.unroll=24"], ""),
        ("a2c", "paper", 32, 1, "loops as CUDA graphs", [], CUDA_GRAPH_LOOPS),
        ("a2c", "paper", 32, 1, "both", ["train.unroll=24"], CUDA_GRAPH_LOOPS),
    ],
    "scale-cpu": [
        ("ppo", "attention", 8, 1, f"N={n} {actions} {head}", [
            f"env.suite=\"experiments/suites/heldout-n{n}.json\"", "env.max_steps=64", f"env.actions=\"{actions}\"",
            "network.kind=\"attention\"", f"network.head=\"{head}\""], "")
        for n in (8, 16, 32, 64) for actions, head in (("factored", "pairwise"), ("factored", "factored"))],
    "scale-gpu": [
        ("ppo", "attention", envs, 1, f"N={n} factored {head}", [
            f"env.suite=\"experiments/suites/heldout-n{n}.json\"", "env.max_steps=128", "env.actions=\"factored\"",
            "network.kind=\"attention\"", f"network.head=\"{head}\""], "")
        for n in (64, 32) for head in ("factored", "pairwise") for envs in (1024, 256)],
    "grid": list(itertools.product(("a2c", "ppo", "gail", "gail-ppo", "sac", "bc"), ("paper", "attention"),
                                   (32, 1024, 8192), (1, 16, 128))),
}


def _divisor_at_least(total: int, low: int) -> int:
    return next(d for d in range(max(1, low), total + 1) if total % d == 0)


def row_overrides(algo: str, network: str, envs: int, seeds: int, updates: int, num_steps: int,
                  max_minibatch: int) -> tuple[str, list[str]]:
    """The config file and ``--set`` overrides of one row."""
    path, extra = ALGOS[algo]
    per_update = envs * num_steps
    sets = [*extra, *NETWORKS[network], f"algo.num_envs={envs}", f"train.num_seeds={seeds}", "train.chunks=1",
            f"train.total_steps={per_update * updates}", "imitation.kind=\"none\""]
    gradient_batch = per_update
    if algo in ("ppo", "gail-ppo"):
        minibatches = _divisor_at_least(per_update, max(4, math.ceil(per_update / max_minibatch)))
        sets.append(f"algo.num_minibatches={minibatches}")
        gradient_batch = per_update // minibatches
    cap = MAX_MICROBATCH[network]
    if algo in ("a2c", "ppo", "gail", "gail-ppo") and gradient_batch > cap:
        pieces = _divisor_at_least(gradient_batch, math.ceil(gradient_batch / cap))
        sets.append(f"algo.microbatch_size={gradient_batch // pieces}")
    if algo == "bc":
        sets.append(f"imitation.steps={updates}")
    return path, sets


def bench_row(algo: str, network: str, envs: int, seeds: int, updates: int, max_minibatch: int,
              extra: list[str] = ()) -> dict:
    """Compile and time one row in this process (``extra``: overrides applied first)."""
    import jax

    from train import config as train_config
    from train.algorithms import make_train

    probe = train_config.load(ALGOS[algo][0], list(extra))
    path, sets = row_overrides(algo, network, envs, seeds, updates, probe.algo.num_steps, max_minibatch)
    sets = [*extra, *sets]
    config = train_config.load(path, sets)
    t0 = time.perf_counter()
    trainer = make_train(config)
    setup_s = time.perf_counter() - t0
    keys = jax.random.split(jax.random.PRNGKey(0), seeds)
    t0 = time.perf_counter()
    compiled = jax.jit(jax.vmap(trainer)).lower(keys).compile()
    compile_s = time.perf_counter() - t0
    memory = compiled.memory_analysis()
    t0 = time.perf_counter()
    runner, metrics = jax.block_until_ready(compiled(keys))
    run_s = time.perf_counter() - t0
    if algo == "bc":
        steps, n_updates = config.imitation.steps * config.imitation.batch_size, config.imitation.steps
    else:
        steps, n_updates = trainer.total_steps, trainer.updates_per_chunk * config.train.chunks
    success = float(jax.numpy.nanmean(metrics["success_rate"][:, -1])) if "success_rate" in metrics else float("nan")
    return {
        "algo": algo, "network": network, "n_modules": trainer.env.n_modules, "num_envs": envs, "seeds": seeds,
        "num_steps": config.algo.num_steps, "updates": n_updates, "steps_per_seed": steps, "overrides": sets,
        "setup_s": round(setup_s, 2), "compile_s": round(compile_s, 2), "run_s": round(run_s, 4),
        "env_steps_per_s": steps * seeds / run_s, "updates_per_s": n_updates / run_s, "success_rate": success,
        "unit": "expert samples" if algo == "bc" else "env steps",
        "temp_mb": round(getattr(memory, "temp_size_in_bytes", float("nan")) / 2**20, 1),
        "args_mb": round(getattr(memory, "argument_size_in_bytes", float("nan")) / 2**20, 1),
        "max_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    }


def _run_isolated(spec: tuple, updates: int, max_minibatch: int, timeout: float, extra: list[str]) -> dict:
    algo, network, envs, seeds = spec[:4]
    variant, overrides, xla_flags = spec[4:] if len(spec) > 4 else ("", [], "")
    cmd = [sys.executable, __file__, "--row", json.dumps([algo, network, envs, seeds]), "--updates", str(updates),
           "--max-minibatch", str(max_minibatch), *(f"--set={x}" for x in [*extra, *overrides])]
    base = {"algo": algo, "network": network, "num_envs": envs, "seeds": seeds, "variant": variant}
    env = {**os.environ, "XLA_FLAGS": f"{os.environ.get('XLA_FLAGS', '')} {xla_flags}".strip()}
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT, env=env)
    except subprocess.TimeoutExpired:
        return {**base, "status": f"did not finish in {timeout:.0f} s"}
    for line in reversed(proc.stdout.splitlines()):
        if line.startswith("{"):
            return {**json.loads(line), "variant": variant, "xla_flags": xla_flags, "status": "ok"}
    tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
    return {**base, "status": f"failed (exit {proc.returncode}): {tail[:160]}"}


def _print_row(row: dict) -> None:
    head = f"{row['algo']:<9} {row['network']:<9} {row['num_envs']:>6} {row['seeds']:>5}"
    if row.get("variant"):
        head += f" [{row['variant']}]"
    if row.get("status") != "ok":
        print(f"{head}  {row['status']}", flush=True)
        return
    print(f"{head} {row['steps_per_seed']:>11,d} {row['compile_s']:>9.1f} {row['run_s']:>8.3f} "
          f"{row['env_steps_per_s']:>13,.0f} {row['updates_per_s']:>9.1f} {100 * row['success_rate']:>8.1f}% "
          f"{row['temp_mb']:>8.1f} {row['max_rss_mb']:>8.1f}", flush=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", choices=sorted(PRESETS), default="cpu")
    parser.add_argument("--updates", type=int, default=8, help="updates per row (BC: gradient steps)")
    parser.add_argument("--max-minibatch", type=int, default=8192, help="PPO: most samples per minibatch")
    parser.add_argument("--row-timeout", type=float, default=150.0, help="seconds per row, compile included")
    parser.add_argument("--budget", type=float, default=float("inf"), help="start no row after this many seconds")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override applied to every row (after the preset's own)")
    parser.add_argument("--row", help=argparse.SUPPRESS)  # internal: one row, JSON [algo, network, envs, seeds]
    parser.add_argument("--out", default="out/bench/train.json")
    args = parser.parse_args(argv)
    if args.row:
        print(json.dumps(bench_row(*json.loads(args.row), args.updates, args.max_minibatch, args.overrides)))
        return 0
    import jax
    from benchlib import git_commit

    from reconfig.core.io import write_json_atomic

    device = jax.devices()[0]
    machine = f"{device.platform}: {getattr(device, 'device_kind', '')} ({platform.node()})"
    print(f"bench_train ({args.preset}) on {machine}, jax {jax.__version__}, {args.updates} updates per row")
    print(f"{'algo':<9} {'network':<9} {'envs':>6} {'seeds':>5} {'steps/seed':>11} {'compile s':>9} {'run s':>8} "
          f"{'env steps/s':>13} {'updates/s':>9} {'success':>9} {'temp MB':>8} {'RSS MB':>8}", flush=True)
    rows, start = [], time.perf_counter()
    for spec in PRESETS[args.preset]:
        if time.perf_counter() - start > args.budget:
            row = {"algo": spec[0], "network": spec[1], "num_envs": spec[2], "seeds": spec[3],
                   "variant": spec[4] if len(spec) > 4 else "",
                   "status": f"not run (budget of {args.budget:.0f} s spent)"}
        else:
            row = _run_isolated(spec, args.updates, args.max_minibatch, args.row_timeout,
                                PRESET_SETS.get(args.preset, []) + args.overrides)
        rows.append(row)
        _print_row(row)
        write_json_atomic(Path(args.out), {"preset": args.preset, "machine": machine, "jax": jax.__version__,
                                           "commit": git_commit(), "updates": args.updates, "rows": rows})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
