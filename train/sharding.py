"""Data parallelism through JAX's SPMD partitioner: one program, its arrays sharded over a mesh.

Nothing here is a hand-written collective. A run's state is placed on a one-axis device mesh
(axis ``"data"``) and constrained to keep that layout; XLA partitions the same program that runs
on one device and inserts the reductions (gradient means over the env batch, the mean over a
sweep's seeds for the progress line) itself, so 1 and D devices give the same results up to the
order of floating-point reductions. Two layouts:

- ``seeds``: the leading seed axis of a vmapped sweep is split across devices; each device runs
  whole runs of its own seeds (no communication inside a run).
- ``envs``: one run's env batch (env states, observations, running episode sums) is split across
  devices; parameters and optimiser states are replicated and gradients are averaged across
  devices by the partitioner.

``auto`` picks ``seeds`` when the number of seeds divides evenly, else ``envs``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from reconfig.core.sharding import AXIS, data_mesh, shard_batch

__all__ = ["AXIS", "MODES", "ShardedProgram", "choose_mode", "data_mesh", "place", "runner_shardings",
           "shard_batch", "shard_program"]
MODES = ("auto", "seeds", "envs", "none")
#: Runner fields whose leaves carry the env batch on axis 1 (after the seed axis).
ENV_BATCH_FIELDS = ("env_state", "obs", "stats")


def choose_mode(mode: str, num_seeds: int, num_envs: int, num_devices: int) -> str:
    """Resolve ``auto`` and check that the sharded axis divides evenly over the devices."""
    if mode not in MODES:
        raise ValueError(f"train.shard: expected one of {', '.join(MODES)}, got {mode!r}")
    if num_devices == 1 or mode == "none":
        return "none"
    if mode == "auto":
        mode = "seeds" if num_seeds % num_devices == 0 else "envs"
    size = num_seeds if mode == "seeds" else num_envs
    if size % num_devices:
        what = "train.num_seeds" if mode == "seeds" else "algo.num_envs"
        raise ValueError(f"{what}: {size} does not divide over {num_devices} devices (train.shard = {mode!r})")
    return mode


def runner_shardings(runner: Any, mesh: Mesh, mode: str, num_envs: int) -> Any:
    """A pytree of ``NamedSharding`` for a vmapped runner (leading seed axis on every leaf)."""
    replicated = NamedSharding(mesh, PartitionSpec())
    if mode == "none":
        return jax.tree.map(lambda _: replicated, runner)
    if mode == "seeds":
        return jax.tree.map(lambda _: NamedSharding(mesh, PartitionSpec(AXIS)), runner)
    split_envs = NamedSharding(mesh, PartitionSpec(None, AXIS))

    def env_leaf(x):
        return split_envs if len(x.shape) >= 2 and x.shape[1] == num_envs else replicated

    out = jax.tree.map(lambda _: replicated, runner)
    return dataclasses.replace(
        out, **{f: jax.tree.map(env_leaf, getattr(runner, f)) for f in ENV_BATCH_FIELDS}
    ) if dataclasses.is_dataclass(runner) else out


@dataclasses.dataclass(frozen=True)
class ShardedProgram:
    """``init(keys, *args)`` and ``chunk(runner, *args)`` jitted with the runner kept in layout."""

    init: Callable
    chunk: Callable
    mesh: Mesh
    mode: str
    shardings: Any


def shard_program(init: Callable, chunk: Callable, keys: jax.Array, args: tuple, mesh: Mesh, mode: str,
                  num_envs: int, donate: bool = False) -> ShardedProgram:
    """Jit a vmapped ``init``/``chunk`` pair so the runner lives sharded over ``mesh``.

    ``init(keys, *args) -> runner`` and ``chunk(runner, *args) -> (runner, metrics)`` are the
    seed-vmapped functions of a ``train.trainer.Trainer``; ``args`` (env, expert data) stay replicated.
    ``donate``: the chunk consumes its input runner (updated in place; the caller must not reuse it).
    """
    shapes = jax.eval_shape(init, keys, *args)
    shardings = runner_shardings(shapes, mesh, mode, num_envs)

    def init_laid_out(keys, *args):
        return jax.lax.with_sharding_constraint(init(keys, *args), shardings)

    def chunk_laid_out(runner, *args):
        runner = jax.lax.with_sharding_constraint(runner, shardings)
        runner, metrics = chunk(runner, *args)
        return jax.lax.with_sharding_constraint(runner, shardings), metrics

    chunk_jit = jax.jit(chunk_laid_out, donate_argnums=0 if donate else ())
    return ShardedProgram(jax.jit(init_laid_out), chunk_jit, mesh, mode, shardings)


def place(tree: Any, shardings: Any) -> Any:
    """Put a host or device pytree (e.g. a restored checkpoint) into the given layout."""
    return jax.device_put(tree, shardings)
