"""A masked categorical distribution over the flat action array (DESIGN "Masks").

Illegal actions get ``finfo.min`` logits (never ``-inf``, never additive), so a state with a single
legal action still has finite log-probabilities, zero entropy and no NaN in any gradient.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


def masked_logits(logits: jax.Array, mask: jax.Array) -> jax.Array:
    """``logits`` with illegal actions (``mask == False``) set to the dtype's most negative value."""
    return jnp.where(mask, logits, jnp.finfo(logits.dtype).min)


@struct.dataclass
class MaskedCategorical:
    """Categorical over the last axis restricted to ``mask``; batch axes broadcast."""

    logits: jax.Array  # already masked
    mask: jax.Array

    @classmethod
    def create(cls, logits: jax.Array, mask: jax.Array) -> MaskedCategorical:
        return cls(masked_logits(logits, mask), mask)

    def log_probs(self) -> jax.Array:
        """Log-probability of every action (finite; illegal ones are very negative)."""
        return jax.nn.log_softmax(self.logits, axis=-1)

    def probs(self) -> jax.Array:
        """Probabilities; exactly 0 for illegal actions."""
        return jnp.where(self.mask, jax.nn.softmax(self.logits, axis=-1), 0.0)

    def sample(self, key: jax.Array) -> jax.Array:
        return jax.random.categorical(key, self.logits, axis=-1)

    def mode(self) -> jax.Array:
        return jnp.argmax(self.logits, axis=-1)

    def log_prob(self, action: jax.Array) -> jax.Array:
        return jnp.take_along_axis(self.log_probs(), action[..., None], axis=-1)[..., 0]

    def entropy(self) -> jax.Array:
        p = self.probs()
        return -jnp.sum(jnp.where(p == 0, 0.0, p * self.log_probs()), axis=-1)


def legal_count(mask: jax.Array) -> jax.Array:
    """Number of legal actions per state (at least 1, so ``log`` of it is finite)."""
    return jnp.maximum(jnp.sum(mask, axis=-1), 1)
