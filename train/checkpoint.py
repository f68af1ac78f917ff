"""Orbax checkpoints of a training run, so that a killed run resumes exactly.

A run directory holds ``config.json`` (the validated config), ``spec.json`` (N, the roll axis
and the type vocabulary of the training env, which fixes the meaning of type ids) and ``checkpoints/<chunk>/`` with two
items: ``state``, the whole vmapped runner state (parameters, optimiser and env states, keys,
counters), restored against its abstract tree; and ``policy``, the actor parameters of seed 0 and
the env shape, readable without any template (``load_policy``), for planning and evaluation.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

from reconfig.task import FormatError, write_json_atomic
from train.config import Config, from_dict


def _manager(run_dir: str | Path, max_to_keep: int = 2) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=True)
    return ocp.CheckpointManager(Path(run_dir).absolute() / "checkpoints", options=options, item_names=("state", "policy"))


def save_config(run_dir: str | Path, config: Config) -> None:
    write_json_atomic(Path(run_dir) / "config.json", config.to_dict())


def load_config(run_dir: str | Path) -> Config:
    """The config a run was trained with; FormatError if the directory holds no run."""
    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise FormatError(f"{run_dir}: not a training run directory (no config.json)")
    return from_dict(json.loads(path.read_text()))


def save_spec(run_dir: str | Path, n_modules: int, n_rolls: int, type_names) -> None:
    write_json_atomic(Path(run_dir) / "spec.json",
                      {"n_modules": n_modules, "n_rolls": n_rolls, "type_names": list(type_names)})


def load_spec(run_dir: str | Path) -> dict[str, Any]:
    path = Path(run_dir) / "spec.json"
    if not path.is_file():
        raise FormatError(f"{run_dir}: not a training run directory (no spec.json)")
    return json.loads(path.read_text())


class Checkpointer:
    """Save after each chunk and restore the latest one; orbax writes each step atomically."""

    def __init__(self, run_dir: str | Path, max_to_keep: int = 2):
        self.manager = _manager(run_dir, max_to_keep)

    def latest(self) -> int | None:
        return self.manager.latest_step()

    def save(self, chunk: int, state: Any, policy: dict[str, Any]) -> None:
        self.manager.save(
            chunk,
            args=ocp.args.Composite(state=ocp.args.StandardSave(state), policy=ocp.args.StandardSave(policy)),
        )
        self.manager.wait_until_finished()

    def restore(self, chunk: int, template: Any) -> Any:
        """The runner state saved at ``chunk``, with the structure and dtypes of ``template``."""
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, template)
        out = self.manager.restore(chunk, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract)))
        return out.state

    def close(self) -> None:
        self.manager.close()


def load_policy(run_dir: str | Path) -> tuple[Config, dict[str, Any]]:
    """Config and the latest saved policy item (``params`` of seed 0, ``n_modules``, ``n_rolls``)."""
    config = load_config(run_dir)
    manager = _manager(run_dir)
    step = manager.latest_step()
    if step is None:
        raise FormatError(f"{run_dir}: no checkpoint saved yet")
    policy = manager.restore(step, args=ocp.args.Composite(policy=ocp.args.StandardRestore())).policy
    manager.close()
    return config, jax.tree.map(np.asarray, policy)
