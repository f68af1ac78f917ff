"""A uniform replay buffer in device memory: a circular pytree of transitions (SAC's)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class Buffer:
    """Circular buffer of transitions (a pytree with a leading ``capacity`` axis)."""

    data: dict
    ptr: jax.Array
    size: jax.Array

    @property
    def capacity(self) -> int:
        return jax.tree.leaves(self.data)[0].shape[0]


def init(example: dict, capacity: int) -> Buffer:
    """An empty buffer shaped like one ``example`` transition."""
    data = jax.tree.map(lambda x: jnp.zeros((capacity,) + jnp.shape(x), jnp.asarray(x).dtype), example)
    return Buffer(data, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32))


def add(buffer: Buffer, batch: dict) -> Buffer:
    """Append a flat batch of transitions, overwriting the oldest when full."""
    n = jax.tree.leaves(batch)[0].shape[0]
    idx = (buffer.ptr + jnp.arange(n)) % buffer.capacity
    data = jax.tree.map(lambda d, x: d.at[idx].set(x), buffer.data, batch)
    return Buffer(data, (buffer.ptr + n) % buffer.capacity, jnp.minimum(buffer.size + n, buffer.capacity))


def sample(buffer: Buffer, key: jax.Array, batch_size: int) -> dict:
    """``batch_size`` transitions drawn uniformly (with replacement) from the filled part."""
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buffer.size, 1))
    return jax.tree.map(lambda d: d[idx], buffer.data)
