"""Gradients of a mean loss over a batch, optionally accumulated over microbatches so that a large
batch fits in device memory: the result is the gradient of the whole batch's mean (up to the order
of floating-point sums), whatever the microbatch size."""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp


def mean_grad(loss_fn: Callable, params, batch: dict, microbatch_size: int = 0):
    """``(grads, info)`` of ``loss_fn(params, batch) -> (mean loss, info)``.

    ``microbatch_size`` 0 (or at least the batch) takes one gradient; otherwise the batch is cut
    into equal microbatches (the size must divide the batch), their gradients and infos are
    averaged inside one ``lax.scan``.
    """
    size = jax.tree.leaves(batch)[0].shape[0]
    if microbatch_size <= 0 or microbatch_size >= size:
        return jax.grad(loss_fn, has_aux=True)(params, batch)
    if size % microbatch_size:
        raise ValueError(f"microbatch size {microbatch_size} does not divide the batch of {size}")
    count = size // microbatch_size
    micro = jax.tree.map(lambda x: x.reshape((count, microbatch_size) + x.shape[1:]), batch)

    def add(total, mb):
        grads, info = jax.grad(loss_fn, has_aux=True)(params, mb)
        return jax.tree.map(jnp.add, total, (grads, info)), None

    first = jax.eval_shape(lambda mb: jax.grad(loss_fn, has_aux=True)(params, mb), jax.tree.map(lambda x: x[0], micro))
    zeros = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), first)
    total, _ = jax.lax.scan(add, zeros, micro)
    return jax.tree.map(lambda x: x / count, total)
