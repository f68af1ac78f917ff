"""``reconfig train --config FILE [--set key=value ...]``: train a policy (train.loop.run)."""

from __future__ import annotations

from pathlib import Path


def register(sub) -> None:
    parser = sub.add_parser("train", help="train a policy from a TOML experiment config")
    parser.add_argument("--config", "-c", required=True, help="experiment config (TOML), e.g. experiments/demo.toml")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config key, TOML syntax (repeatable): --set algo.lr_actor=3e-4")
    parser.add_argument("--out", default=None, help="run directory (default: train.out of the config)")
    parser.add_argument("--fresh", action="store_true",
                        help="start over: remove the previous run in the run directory (after saying what) "
                             "instead of resuming its latest checkpoint")
    parser.add_argument("--allow-changes", action="store_true",
                        help="resume although env.heldout, train.devices or train.shard changed "
                             "(any other change refuses; docs/training.md)")
    parser.set_defaults(run=run)


def run(args) -> int:
    from reconfig.core.task import load_suite
    from train import config as train_config
    from train.distributed import initialize_from_environment, is_main_process
    from train.evaluate import summary
    from train.heldout import save_heldout
    from train.loop import run as train_run
    from train.policy import Policy

    config = train_config.load(args.config, args.overrides)
    initialize_from_environment()  # several hosts: docs/scaling.md
    out = Path(args.out or config.train.out)
    train_run(config, out=out, resume=not args.fresh, allow_changes=args.allow_changes)
    if config.env.heldout and is_main_process():
        _name, entries = load_suite(config.env.heldout)
        result = summary(Policy.load(out).evaluate(entries),
                         [len(e.reference_plan) if e.reference_plan else None for e in entries])
        save_heldout(out, config.env.heldout, result)
        print(f"held-out {config.env.heldout}: success {100 * result['success_rate']:.1f}% of {result['tasks']}, "
              f"mean moves {result['mean_moves']:.2f}")
    print(f"run directory: {out}")
    return 0
