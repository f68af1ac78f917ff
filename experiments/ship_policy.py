"""Train a shipped policy, evaluate it on its held-out suites, and install the minimal checkpoint.

    python experiments/ship_policy.py experiments/ship-n16.toml [--set key=value ...]
        [--run runs/ship-n16] [--skip-train [--trained-by COMMAND]] [--widths 1 4 16 64] [--astar 20000]
        [--dest experiments/checkpoints]

1. ``reconfig train --config CONFIG --set ... --out RUN`` (resumes RUN unless ``--fresh``);
2. ``experiments/bench_beam.py`` on every ``experiments/suites/heldout-n<N>*.json`` (or
   ``--suites``): the greedy rollout and beam widths next to A* and the greedy planner;
3. ``experiments/checkpoints/n<N>/`` gets ``config.json``, ``spec.json``, the latest policy item
   of the orbax checkpoint (no optimiser or env state), ``results.json`` and ``README.md`` with
   the command; it is written in a temporary folder first and swapped in by renames, so a
   reader sees the old or the new checkpoint, never half of one. Refused above 10 MB.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "experiments"))

from bench_beam import bench_suite, print_suite  # noqa: E402
from benchlib import git_commit  # noqa: E402

from reconfig.core.io import write_bytes_atomic, write_json_atomic  # noqa: E402

MAX_BYTES = 10 * 1024 * 1024


def _size(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def minimal_copy(run: Path, folder: Path) -> int:
    """Copy a run's config, spec and latest policy item (with orbax's step metadata) into
    ``folder``; returns the step."""
    steps = sorted(int(p.name) for p in (run / "checkpoints").iterdir() if p.name.isdigit())
    if not steps:
        raise SystemExit(f"{run}: no checkpoint saved")
    step = steps[-1]
    source = run / "checkpoints" / str(step)
    target = folder / "checkpoints" / str(step)
    target.mkdir(parents=True)
    for name in ("_CHECKPOINT_METADATA", "commit_success.txt"):
        if (source / name).exists():
            shutil.copy2(source / name, target / name)
    shutil.copytree(source / "policy", target / "policy")
    for name in ("config.json", "spec.json"):
        shutil.copy2(run / name, folder / name)
    return step


def install(folder: Path, dest: Path) -> None:
    """Swap ``folder`` in as ``dest`` by renames (the old one is removed afterwards)."""
    old = dest.with_name(f".{dest.name}.old")
    if old.exists():
        shutil.rmtree(old)
    if dest.exists():
        dest.rename(old)
    folder.rename(dest)
    if old.exists():
        shutil.rmtree(old)


def readme(command: str, results: list[dict], step: int, size: int, seconds: float | None) -> str:
    lines = [f"# Shipped policy: {results[0]['n_modules']} modules", "",
             f"Trained with `{command}` (commit {git_commit()}"
             + (f", {seconds / 60:.1f} min" if seconds is not None else "") + f"); checkpoint step {step}, "
             f"{size / 1024:.0f} KiB. Held-out results (`results.json`; rows from experiments/bench_beam.py):", ""]
    for r in results:
        lines += [f"{r['suite']} (mean assignment lower bound {r['lower_bound']:.2f}):", "",
                  "| planner | solved | mean moves | moves / A* | s per task |", "|---|---|---|---|---|"]
        for row in r["rows"]:
            moves = "-" if row["mean_moves"] is None else f"{row['mean_moves']:.2f}"
            ratio = "-" if row["moves_vs_astar"] is None else f"{row['moves_vs_astar']:.3f}"
            lines.append(f"| {row['planner']} | {100 * row['success_rate']:.1f}% | {moves} | {ratio} | "
                         f"{row['time_per_task_s']:.3f} |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("config", help="experiment config (TOML), e.g. experiments/ship-n16.toml")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--run", default=None, help="run directory (default: train.out of the config)")
    parser.add_argument("--fresh", action="store_true", help="train from scratch instead of resuming")
    parser.add_argument("--skip-train", action="store_true", help="evaluate and install an existing run")
    parser.add_argument("--suites", nargs="*", default=None, help="held-out suites (default heldout-n<N>*.json)")
    parser.add_argument("--widths", type=int, nargs="+", default=[1, 4, 16, 64])
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--astar", type=int, default=20000, help="A* node budget per task (0: no A*)")
    parser.add_argument("--dest", default=str(ROOT / "experiments" / "checkpoints"))
    parser.add_argument("--no-install", action="store_true", help="train and evaluate only")
    parser.add_argument("--trained-by", default=None, metavar="COMMAND",
                        help="with --skip-train: the command that made the run, when not reconfig train "
                             "(e.g. experiments/dagger.py)")
    args = parser.parse_args(argv)
    if args.trained_by and not args.skip_train:
        parser.error("--trained-by names the command of an existing run: use it with --skip-train")

    from train import config as train_config
    from train.loop import run as train_run
    from train.policy import Policy

    config = train_config.load(args.config, args.overrides)
    run = Path(args.run or config.train.out)
    seconds = None
    if not args.skip_train:
        t0 = time.perf_counter()
        train_run(config, out=run, resume=not args.fresh)
        seconds = time.perf_counter() - t0
    n = Policy.load(run).n_modules
    suites = args.suites if args.suites is not None else sorted(
        str(p.relative_to(ROOT)) for p in (ROOT / "experiments" / "suites").glob(f"heldout-n{n}*.json"))
    results = []
    for path in suites:
        results.append(bench_suite(str(ROOT / path) if not Path(path).is_absolute() else path, str(run),
                                   args.widths, args.samples, args.astar))
        results[-1]["path"] = path
        print_suite(results[-1])
    sets = [f"--set '{o}'" for o in args.overrides]
    command = args.trained_by or " ".join(["reconfig train --config", args.config, *sets, "--out", str(run)]
                                          if args.skip_train else ["python experiments/ship_policy.py", args.config, *sets])
    import jax

    write_json_atomic(run / "ship-results.json", {"command": command, "device": str(jax.devices()[0]),
                                                   "suites": results})
    if args.no_install:
        return 0
    dest = Path(args.dest) / f"n{n}"
    staging = Path(args.dest) / f".n{n}.staging"
    if staging.exists():
        shutil.rmtree(staging)
    step = minimal_copy(run, staging)
    for r in results:
        r["checkpoint"] = str(dest.relative_to(ROOT)) if dest.is_relative_to(ROOT) else str(dest)
    write_json_atomic(staging / "results.json", {"command": command, "commit": git_commit(), "step": step,
                                                 "train_seconds": seconds, "suites": results})
    size = _size(staging)
    write_bytes_atomic(staging / "README.md", readme(command, results, step, size, seconds).encode())
    if _size(staging) > MAX_BYTES:
        raise SystemExit(f"{staging}: {_size(staging)} bytes, over the 10 MB limit of a shipped checkpoint")
    install(staging, dest)
    print(f"installed {dest} ({_size(dest) / 1024:.0f} KiB); results {json.dumps([r['suite'] for r in results])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
