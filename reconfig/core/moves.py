"""The move algebra in JAX (DESIGN "Moves"), written once for the environment (``envs``), its
generator, the networks and the evaluator (``train``) and the arm's feasibility mask: the flat
action layout (encode, decode), the docking direction and target cell of ``(j, k)``, the mover's rolled rotation,
applying a move, its inverse, and the same quantities for every action at once (broadcast over
``(N_i, N_j, 6, R)``). The NumPy reference is ``reconfig.core.rules``;
``tests/core/test_moves.py`` checks each function against it on every action of random states.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from reconfig.core import lattice

_NORMALS = jnp.asarray(lattice.FACE_NORMALS, jnp.int32)
_FACE_DIRECTION = jnp.asarray(lattice.FACE_DIRECTION, jnp.int32)
_ROLL = jnp.asarray(lattice.ROLL, jnp.int32)
_BODY_FACE = jnp.asarray(lattice.BODY_FACE, jnp.int32)


def n_actions(n_modules: int, n_rolls: int) -> int:
    """Size of the flat action index: N * N * 6 * R."""
    return n_modules * n_modules * 6 * n_rolls


def encode(i, j, k, r, n_modules: int, n_rolls: int) -> jax.Array:
    """Flat index of action ``(i, j, k, r)``: ``((i * N + j) * 6 + k) * R + r``."""
    return ((jnp.asarray(i) * n_modules + j) * 6 + k) * n_rolls + r


def decode(action: jax.Array, n_modules: int, n_rolls: int):
    """``(i, j, k, r, in_range)`` of a flat action index; out-of-range indices decode to a
    clipped action with ``in_range`` False."""
    size = n_actions(n_modules, n_rolls)
    a = jnp.asarray(action, jnp.int32)
    in_range = (a >= 0) & (a < size)
    a = jnp.clip(a, 0, size - 1)
    r = a % n_rolls
    a = a // n_rolls
    k = a % 6
    a = a // 6
    return a // n_modules, a % n_modules, k, r, in_range


def docking(rotations: jax.Array, k) -> jax.Array:
    """World direction of body face ``k`` of modules with ``rotations``: the docking axis."""
    return _FACE_DIRECTION[rotations, k]


def turned(direction, r, rotation) -> jax.Array:
    """Rotation of a module docked along ``direction`` and rolled ``r`` quarter turns about it."""
    return _ROLL[direction, r, rotation]


def apply(positions: jax.Array, rotations: jax.Array, i, j, k, r):
    """Configuration after carrying i across body face k of j, rolled r quarter turns (no checks)."""
    direction = docking(rotations[j], k)
    return positions.at[i].set(positions[j] + _NORMALS[direction]), rotations.at[i].set(turned(direction, r, rotations[i]))


def all_docking(rotations: jax.Array) -> jax.Array:
    """(N_j, 6): the docking direction of every ``(j, k)``."""
    return _FACE_DIRECTION[rotations]


def all_targets(positions: jax.Array, rotations: jax.Array):
    """Docking direction (N_j, 6) and target cell (N_j, 6, 3) of every ``(j, k)``."""
    direction = all_docking(rotations)
    return direction, positions[:, None, :] + _NORMALS[direction]


def all_turned(rotations: jax.Array, direction: jax.Array, n_rolls: int) -> jax.Array:
    """(N_i, N_j, 6, R): the rotation of mover i after every action, given ``all_targets``' direction."""
    return _ROLL[direction[None, :, :, None], jnp.arange(n_rolls)[None, None, None, :], rotations[:, None, None, None]]


def inverse(before_p, before_q, after_p, after_q, i, n_rolls: int) -> jax.Array:
    """Flat index of a move that takes module i of the ``after`` configuration back to its
    ``before`` cell and pose (docked on the lowest-numbered module that allows it)."""
    n = before_p.shape[0]
    offset = before_p[i][None, :] - after_p  # from each module to the old cell
    direction = jnp.argmax(jnp.all(offset[:, None, :] == _NORMALS[None], axis=-1), axis=1)
    touching = (jnp.sum(jnp.abs(offset), axis=1) == 1) & (jnp.arange(n) != i)
    face = _BODY_FACE[after_q, direction]  # (N,)
    restores = _ROLL[direction, :n_rolls, after_q[i]] == before_q[i]  # (N, R)
    j = jnp.argmax(touching & jnp.any(restores, axis=1))
    r = jnp.argmax(restores[j])
    return encode(i, j, face[j], r, n, n_rolls)
