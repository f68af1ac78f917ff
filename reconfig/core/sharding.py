"""Batches split over a device mesh with JAX's SPMD partitioner (``jax.sharding``).

A one-axis mesh (axis ``"data"``) over the devices of every process; a batch pytree is placed
with its leading axis split over it, and any jitted function of it runs partitioned, with
the same results as on one device. Used by MJX physics validation and, through
``train.sharding``, by training.
"""

from __future__ import annotations

from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

AXIS = "data"


def data_mesh(num_devices: int = 0) -> Mesh:
    """A one-axis mesh over the first ``num_devices`` devices of all processes (0: all of them)."""
    devices = jax.devices()
    n = len(devices) if num_devices <= 0 else num_devices
    if n > len(devices):
        raise ValueError(f"train.devices: {n} devices asked for, {len(devices)} available")
    return Mesh(np.array(devices[:n]), (AXIS,))


def shard_batch(tree: Any, mesh: Mesh, axis: int = 0) -> Any:
    """Split every leaf of a batch pytree along ``axis`` over the mesh (sizes must divide evenly)."""
    spec = PartitionSpec(*([None] * axis), AXIS)
    n = mesh.devices.size

    def put(x):
        if x.shape[axis] % n:
            raise ValueError(f"batch of {x.shape[axis]} does not divide over {n} devices")
        return jax.device_put(x, NamedSharding(mesh, spec))

    return jax.tree.map(put, tree)


def pad_batch(tree: Any, multiple: int) -> tuple[Any, int]:
    """Pad the leading axis of every leaf (NumPy arrays) to a multiple by repeating the last
    row; returns the padded tree and the original size."""
    size = jax.tree.leaves(tree)[0].shape[0]
    extra = -size % multiple
    if not extra:
        return tree, size
    return jax.tree.map(lambda x: np.concatenate([x, np.repeat(x[-1:], extra, axis=0)]), tree), size
