"""Shared fixtures of the training tests: a tiny suite of 4-module tasks and a tiny config."""

from __future__ import annotations

import json
from pathlib import Path

from reconfig.core import generate
from reconfig.core.task import save_suite
from train import config as train_config


def tiny_suite(directory: Path, n_modules: int = 4, count: int = 8, depth: int = 2, seed: int = 0) -> Path:
    path = directory / f"tiny-n{n_modules}.json"
    if not path.exists():
        save_suite(path.stem, generate.make_suite("scramble", n_modules, count, seed, depth=depth), path)
    return path


def tiny_config(suite: Path, out: Path, **sections) -> train_config.Config:
    """A config small enough to compile and run in seconds; ``sections`` override keys per table."""
    return train_config.from_dict(tiny_data(suite, out, **sections))


def tiny_toml(path: Path, suite: Path, out: Path, **sections) -> Path:
    """``tiny_config``'s values as a TOML file (absolute paths), for ``reconfig train --config``."""
    lines = []
    for section, values in tiny_data(suite.absolute(), out.absolute(), **sections).items():
        lines.append(f"[{section}]")
        lines += [f"{key} = {json.dumps(value)}" for key, value in values.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def tiny_data(suite: Path, out: Path, **sections) -> dict:
    data = {
        "env": {"suite": str(suite), "max_steps": 8},
        "network": {"kind": "paper", "channels": [4], "hidden": [16], "width": 16, "layers": 1, "heads": 1},
        "algo": {"name": "ppo", "num_envs": 4, "num_steps": 4, "num_minibatches": 2, "update_epochs": 1,
                 "batch_size": 8, "buffer_size": 256, "learning_starts": 16},
        "imitation": {"steps": 8, "batch_size": 8},
        "train": {"total_steps": 64, "chunks": 2, "out": str(out)},
    }
    for section, values in sections.items():
        data.setdefault(section, {}).update(values)
    return data


def tiny_cost_model(out: Path) -> Path:
    """A cost-to-go run folder (train.cost_to_go) of 4-module tasks, trained for a few steps."""
    from train.config import NetworkConfig
    from train.cost_to_go import CostConfig, train_cost

    if not (out / "cost.json").exists():
        config = CostConfig(n_modules=4, scrambles=8, independent=2, max_depth=5, steps=20, batch_size=16,
                            network=NetworkConfig(kind="attention", width=8, layers=1, heads=1, hidden=(8,)))
        train_cost(config, out, print_fn=lambda *_: None)
    return out
