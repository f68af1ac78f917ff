"""Run by tests/core/test_sharding.py in a subprocess with 4 forced host devices (XLA_FLAGS must be set
before jax starts): a sharded training chunk against the unsharded one, in both layouts.

Prints one JSON object: the largest parameter difference per layout and the device counts.
"""

import json
import sys
import tempfile
from pathlib import Path

import jax
import numpy as np

from reconfig.core import generate
from reconfig.core.task import save_suite
from train import sharding
from train.algorithms import make_train
from train.config import from_dict


def tiny_config(suite: Path, num_seeds: int, algo: str) -> dict:
    """A run small enough to compile three times in a test."""
    return {
        "env": {"suite": str(suite), "max_steps": 6},
        "network": {"kind": "paper", "channels": [4], "hidden": [16]},
        "algo": {"name": algo, "num_envs": 8, "num_steps": 4, "num_minibatches": 2, "update_epochs": 1},
        "train": {"total_steps": 64, "chunks": 1, "num_seeds": num_seeds},
    }


def run_once(trainer, keys, mesh=None, mode="none"):
    """One init and one chunk, unsharded (mesh None) or laid out over the mesh."""
    init = jax.vmap(trainer.init, in_axes=(0, None, None))
    chunk = jax.vmap(trainer.chunk, in_axes=(0, None, None))
    args = (trainer.env, trainer.expert)
    if mesh is None:
        start = jax.jit(init)(keys, *args)
        runner, _ = jax.jit(chunk)(start, *args)
    else:
        program = sharding.shard_program(init, chunk, keys, args, mesh, mode, trainer.config.algo.num_envs)
        start = program.init(keys, *args)
        runner, _ = program.chunk(start, *args)
    params = lambda r: jax.tree.map(np.asarray, trainer.policy_params(r))  # noqa: E731
    return params(start), params(runner), runner


def max_diff(a, b) -> float:
    return max(float(np.max(np.abs(x - y))) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


def norm_diff(a, b) -> float:
    return float(np.sqrt(sum(np.sum((x - y) ** 2) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))))


def same_tree(a, b) -> bool:
    return all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


def main(algo: str) -> None:
    out = {"devices": jax.device_count()}
    with tempfile.TemporaryDirectory() as tmp:
        suite = Path(tmp) / "s.json"
        save_suite("tiny", generate.make_suite("scramble", 4, 4, seed=0, depth=3), suite)
        mesh = sharding.data_mesh(4)
        trainer = make_train(from_dict(tiny_config(suite, 4, algo)))
        keys = jax.random.split(jax.random.PRNGKey(0), 4)
        start, plain, plain_runner = run_once(trainer, keys)
        update = norm_diff(start, plain)
        out["update_norm"] = update
        for mode in ("seeds", "envs"):
            _, sharded, runner = run_once(trainer, keys, mesh, mode)
            out[mode] = {
                # Adam's first steps are ~lr * sign(g): where g is ~0 a rounding difference can flip
                # a sign, so compare the update as a whole rather than element by element.
                "relative_update_diff": norm_diff(plain, sharded) / update,
                "max_param_diff": max_diff(plain, sharded),
                "env_states_equal": same_tree(plain_runner.env_state, runner.env_state),
                "obs_shards": len(jax.tree.leaves(runner.obs)[0].sharding.device_set),
            }
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "a2c")
