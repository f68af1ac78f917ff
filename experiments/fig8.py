"""Fig. 8: mean episode return against env steps for IL+A3C, IL+PPO, IL+SAC, A3C, PPO and SAC.

Each algorithm is one compiled program ``jax.vmap(make_train(config))`` over ``--seeds`` seeds;
the curve is the mean return of the episodes finished in each chunk, mean and spread over seeds.
The x axis counts RL env steps; the imitation phase (GAIL, ``imitation.steps`` env steps) comes
before step 0. Writes a PNG and the curves as JSON.

    python experiments/fig8.py                      # the paper's scale: N = 16, 400k steps
    python experiments/fig8.py --scale cpu          # a small run that finishes on a laptop CPU
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import jax
import numpy as np

from reconfig.core.io import write_json_atomic
from train import config as train_config
from train.algorithms import make_train

CURVES = ("il_a3c", "il_ppo", "il_sac", "a3c", "ppo", "sac")
LABELS = {"il_a3c": "IL+A3C", "il_ppo": "IL+PPO", "il_sac": "IL+SAC", "a3c": "A3C", "ppo": "PPO", "sac": "SAC"}
#: Overrides of each scale on top of the experiment configs.
SCALES = {
    "paper": [],
    "cpu": ["env.suite=\"experiments/suites/train-n8.json\"", "env.heldout=\"experiments/suites/heldout-n8.json\"",
            "env.max_steps=24", "network.channels=[8]", "network.hidden=[128]", "algo.num_envs=16",
            "algo.num_steps=16", "train.total_steps=16384", "train.chunks=8", "imitation.steps=8192",
            "algo.buffer_size=20000", "algo.learning_starts=1024", "algo.lr_actor=3e-4", "algo.lr_critic=1e-3"],
}


def run_curve(name: str, overrides: list[str], seeds: int, seed: int) -> dict:
    config = train_config.load(Path("experiments") / f"{name}.toml", overrides + [f"train.num_seeds={seeds}"])
    trainer = make_train(config)
    keys = jax.random.split(jax.random.PRNGKey(seed), seeds)
    t0 = time.perf_counter()
    _, metrics = jax.block_until_ready(jax.jit(jax.vmap(trainer))(keys))
    seconds = time.perf_counter() - t0
    returns = np.asarray(metrics["mean_return"])  # (seeds, chunks)
    success = np.asarray(metrics["success_rate"])
    steps = trainer.steps_per_chunk * (1 + np.arange(returns.shape[1]))
    return {"name": name, "label": LABELS[name], "steps": steps.tolist(), "returns": returns.tolist(),
            "success": success.tolist(), **_spread("return", returns), **_spread("success", success),
            "seconds_with_compile": seconds, "n_modules": trainer.env.n_modules, "network": config.network.kind,
            "imitation_steps": config.imitation.steps if config.imitation.kind != "none" else 0}


def _spread(name: str, values: np.ndarray) -> dict:
    """Mean and standard deviation over seeds per chunk (NaN where no seed finished an episode)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return {f"{name}_mean": np.nanmean(values, axis=0).tolist(), f"{name}_std": np.nanstd(values, axis=0).tolist()}


def plot(curves: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for c in curves:
        r = np.asarray(c["returns"], dtype=float)
        mean, low, high = np.nanmean(r, 0), np.nanmin(r, 0), np.nanmax(r, 0)
        ax.plot(c["steps"], mean, label=c["label"])
        ax.fill_between(c["steps"], low, high, alpha=0.2)
    ax.set_xlabel("env steps (per seed, after imitation)")
    ax.set_ylabel("mean episode return")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scale", choices=sorted(SCALES), default="paper")
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--curves", default=",".join(CURVES), help="comma-separated subset of " + ",".join(CURVES))
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--out", default=None, help="PNG path (default out/fig8-<scale>.png); JSON next to it")
    args = parser.parse_args(argv)
    out = Path(args.out or f"out/fig8-{args.scale}.png")
    curves = []
    print(f"{'curve':<8} {'N':>3} {'seeds':>5} {'steps':>8} {'first return':>12} {'last return':>12} "
          f"{'last success':>12} {'wall s':>7}")
    for name in args.curves.split(","):
        c = run_curve(name, SCALES[args.scale] + args.overrides, args.seeds, args.seed)
        curves.append(c)
        r, s = np.asarray(c["returns"]), np.asarray(c["success"])
        print(f"{c['label']:<8} {c['n_modules']:>3} {args.seeds:>5} {c['steps'][-1]:>8,d} {np.nanmean(r[:, 0]):>12.3f} "
              f"{np.nanmean(r[:, -1]):>12.3f} {100 * np.nanmean(s[:, -1]):>11.1f}% {c['seconds_with_compile']:>7.1f}",
              flush=True)
        write_json_atomic(out.with_suffix(".json"), {"scale": args.scale, "seeds": args.seeds, "curves": curves})
        plot(curves, out, f"Fig. 8 reproduction ({args.scale} scale, N = {c['n_modules']}, {args.seeds} seeds)")
    print(f"wrote {out} and {out.with_suffix('.json')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
