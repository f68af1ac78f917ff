"""Refit: behaviour cloning of other networks, from fresh parameters, on the labels a DAgger run
saved, each planned on the held-out suites. Is the policy at N = 64 short of capacity or of data?

    python experiments/dagger_refit.py --data runs/dagger-n64/data [--config experiments/scale-n64.toml]
        --variant NAME:KEY=VALUE,KEY=VALUE ... [--baselines RUN ...] [--bc-steps 10000] [--lr 1e-3] [--batch-size 256]
        [--suites experiments/suites/heldout-n64.json ...] [--widths 16] [--seed 0]
        [--runs runs/refit] [--out out/bench/dagger_refit.json]

Each ``--variant`` is a name and its config overrides (``network.width=128,network.layers=3``;
``imitation.steps`` and ``imitation.lr`` override ``--bc-steps`` and ``--lr``). It is cloned on
every label file (``*.npz``, ``reconfig.core.experts``) of the ``--data`` folders into the run
folder ``RUNS/NAME`` (a variant whose folder holds a checkpoint is not cloned again), then planned
like ``dagger.py``'s rounds (``bench_beam.policy_row``: greedy rollout and each beam width of
``--widths``, every plan checked by the rules, moves against greedy's). The record is rewritten
after every variant, so a stopped run keeps the finished ones. A variant's run folder is a
``--start`` for ``dagger.py`` (its rounds keep the start's network; ``--with-data`` the labels). ``--baselines``: run
folders planned the same way first, in the same process and on the same device, to compare with.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_data import bc_config, clone  # noqa: E402
from benchlib import write_record  # noqa: E402
from dagger import greedy_mean_moves, heldout_rows, load_heldout  # noqa: E402

from reconfig.core.experts import load_experts  # noqa: E402


def parse_variant(text: str) -> tuple[str, list[str]]:
    """``NAME:KEY=VALUE,KEY=VALUE`` as the name and its overrides (none after a bare ``NAME``)."""
    name, _, overrides = text.partition(":")
    items = [o for o in overrides.split(",") if o]
    if not name or any("=" not in o for o in items):
        raise SystemExit(f"--variant {text!r}: expected NAME:KEY=VALUE,KEY=VALUE")
    return name, items


def n_parameters(policy) -> int:
    """The number of policy parameters (actor and critic) of a loaded ``Policy``."""
    import jax

    return int(sum(x.size for x in jax.tree.leaves(policy.params)))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    here = Path(__file__).resolve().parent
    parser.add_argument("--data", nargs="+", required=True, help="folders of label files (*.npz)")
    parser.add_argument("--config", default="experiments/scale-n64.toml", help="train config (network, env)")
    parser.add_argument("--variant", nargs="+", required=True, metavar="NAME:KEY=VALUE,...")
    parser.add_argument("--baselines", nargs="*", default=[], metavar="RUN", help="run folders planned first")
    parser.add_argument("--bc-steps", type=int, default=10_000)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--suites", nargs="+", default=[str(here / "suites" / "heldout-n64.json")])
    parser.add_argument("--widths", type=int, nargs="+", default=[16])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--runs", default="runs/refit")
    parser.add_argument("--out", default="out/bench/dagger_refit.json")
    args = parser.parse_args(argv)

    from train.checkpoint import Checkpointer
    from train.policy import Policy

    variants = [parse_variant(v) for v in args.variant]
    files = [f for folder in args.data for f in sorted(Path(folder).glob("*.npz"))]
    if not files:
        raise SystemExit(f"--data {' '.join(args.data)}: no label files (*.npz)")
    data = [load_experts(f) for f in files]
    print(f"{len(files)} label files, {sum(d.n_steps for d in data)} pairs", flush=True)
    heldout = load_heldout(args.suites)
    baselines, results = [], []

    def record():
        write_record(args.out, benchmark="dagger_refit", args=vars(args), baselines=baselines, variants=results,
                     greedy_mean_moves=greedy_mean_moves(heldout))

    for run in args.baselines:
        print(f"baseline {run}:", flush=True)
        baselines.append({"run": run, "parameters": n_parameters(Policy.load(run)),
                          "suites": heldout_rows(run, heldout, args.widths)})
        record()
    for name, overrides in variants:
        run = Path(args.runs) / name
        config = bc_config(args.config, run, args.bc_steps, args.batch_size, args.lr, overrides)
        if Checkpointer(run).latest() is None:
            result = clone(config, data, run, args.seed)
            print(f"{name}: BC {result['train_s']:.0f} s ({config.imitation.steps} steps) on {result['pairs']} pairs: "
                  f"loss {result['final_bc_loss']:.3f}, accuracy {result['final_bc_accuracy']:.3f}", flush=True)
        else:
            result = {"run": str(run), "cloned_before": True}
            print(f"{name}: cloned before ({run})", flush=True)
        t0 = time.perf_counter()
        result.update(variant=name, overrides=overrides, parameters=n_parameters(Policy.load(run)),
                      suites=heldout_rows(str(run), heldout, args.widths))
        result["plan_s"] = time.perf_counter() - t0
        results.append(result)
        record()
    return 0


if __name__ == "__main__":
    sys.exit(main())
