"""The move rules R1..R8 of DESIGN "Moves" for all actions at once, with array operations only.

Per pair of modules ``(j, m)`` the offset ``pos[m] - pos[j]`` is looked up in
``tables.OFFSET_BITS``; summing over ``m`` gives each module a 24-bit word of which cells within
lattice distance 2 are occupied. From it follow, per module ``j`` and world direction ``d``: the
target cell is in bounds (R3), empty (R4) and has an empty neighbour (R7, with the mover still
in place). R7 for a given mover ``i`` also holds when ``pos[i]`` is next to the target (the mover
leaves it). R5 is a breadth-first search from module 0 on N-bit adjacency rows, for every
removed module at once. Bit sets hold up to 32 modules.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax

from envs import tables
from reconfig.core import moves

MAX_MODULES = 32


def _u32(x):
    return jnp.asarray(x, jnp.uint32)


def offset_bits(diff: jax.Array) -> jax.Array:
    """``OFFSET_BITS`` of offsets (..., 3): 0 beyond lattice distance 2 in any coordinate (not
    the zero offset's entry, whose bits 24..29 say it is next to every ``n[d]``)."""
    near = jnp.all(jnp.abs(diff) <= 2, axis=-1)
    code = (diff[..., 0] + 2) * 25 + (diff[..., 1] + 2) * 5 + (diff[..., 2] + 2)
    return jnp.where(near, jnp.asarray(tables.OFFSET_BITS)[jnp.where(near, code, tables.CODE_CENTRE)], 0)


def offset_words(positions: jax.Array) -> jax.Array:
    """``OFFSET_BITS`` of ``pos[m] - pos[j]`` for every pair, (N, N) int32, rows j."""
    return offset_bits(positions[None, :, :] - positions[:, None, :])


def _bit_rows(touch: jax.Array) -> jax.Array:
    n = touch.shape[0]
    return jnp.sum(jnp.where(touch, _u32(1) << jnp.arange(n, dtype=jnp.uint32), _u32(0)), axis=1, dtype=jnp.uint32)


def adjacency_rows(words: jax.Array) -> jax.Array:
    """Face adjacency as bit rows: bit x of row m is set when modules m and x touch, (N,) uint32."""
    return _bit_rows((words & tables.FACE_MASK) != 0)


def face_rows(positions: jax.Array) -> jax.Array:
    """``adjacency_rows`` straight from the positions (L1 distance 1), without the offset words."""
    return _bit_rows(jnp.sum(jnp.abs(positions[None, :, :] - positions[:, None, :]), axis=-1) == 1)


def connected_without(rows: jax.Array, removed: jax.Array) -> jax.Array:
    """R5 for each bit set ``removed`` (any leading shape, uint32, module 0 never in it): whether
    the modules outside it stay face-connected. Breadth-first from module 0, N-2 rounds of
    elementwise bit operations (unrolled off the CPU, where compile time matters more)."""
    n = rows.shape[0]
    allowed = _u32(0xFFFFFFFF >> (32 - n)) & ~removed

    def grow(_, reached):
        spread = jnp.zeros_like(reached)
        for m in range(n):
            spread = spread | jnp.where(((reached >> m) & 1) != 0, rows[m], _u32(0))
        return (reached | spread) & allowed

    start = jnp.broadcast_to(_u32(1), removed.shape)
    reached = lax.fori_loop(0, max(n - 2, 0), grow, start, unroll=jax.default_backend() != "cpu")
    return reached == allowed


def _direction_bits(flags: jax.Array) -> jax.Array:
    """Pack a (..., 6) bool array into 6-bit words."""
    return jnp.sum(jnp.where(flags, 1 << jnp.arange(6, dtype=jnp.int32), 0), axis=-1, dtype=jnp.int32)


def target_bits(positions: jax.Array, hood: jax.Array, bounds: jax.Array):
    """``open_`` and ``free`` words of ``target_words`` for any leading shape: positions (..., 3),
    their neighbourhood words ``hood`` (...)."""
    cells = positions[..., None, :] + jnp.asarray(tables.NORMALS)
    inside = _direction_bits(jnp.all(jnp.abs(cells) <= bounds, axis=-1))
    free_mask = jnp.asarray(tables.FREE_MASK)
    enclosed = _direction_bits((hood[..., None] & free_mask) == free_mask)
    open_ = inside & ~hood & tables.FACE_MASK
    return open_, open_ & ~enclosed


def target_words(positions: jax.Array, bounds: jax.Array, words: jax.Array):
    """Per module j, 6-bit words over world directions d of the cell ``pos[j] + n[d]``:
    ``open_`` when it is in bounds and empty (R3, R4), ``free`` when it also has an empty
    neighbour with everyone in place (R7 for any mover)."""
    hood = jnp.sum(words & tables.NEIGHBOURHOOD_MASK, axis=1, dtype=jnp.int32)  # distinct bits
    return (*target_bits(positions, hood, bounds), hood)


def legal_world(positions: jax.Array, bounds: jax.Array) -> jax.Array:
    """Legal moves in world directions: ``[i, j]`` is a 6-bit word over the direction d of the
    target ``pos[j] + n[d]``, zero when i cannot move; (N, N) int32."""
    n = positions.shape[0]
    words = offset_words(positions)
    open_, free, hood = target_words(positions, bounds, words)
    ids = jnp.arange(n)
    removed = _u32(1) << ids.astype(jnp.uint32)
    grip = (hood & tables.FACE_MASK) != tables.FACE_MASK
    can_move = (ids != 0) & grip & connected_without(adjacency_rows(words), removed)
    vacated = (words.T >> 24) & open_[None, :]  # [i, j]: i sits next to the target: R7 after i leaves
    ok = free[None, :] | vacated
    keep = can_move[:, None] & (ids[:, None] != ids[None, :])
    return jnp.where(keep, ok, 0)


def legal_mask(positions: jax.Array, rotations: jax.Array, bounds: jax.Array, n_rolls: int) -> jax.Array:
    """The legal-action mask of DESIGN "Moves", shape (N, N, 6, n_rolls) bool, equal to
    ``reconfig.core.rules.legal_mask``. ``k`` is a body face of j: its world direction is
    ``FACE_DIRECTION[rot[j], k]``."""
    world = legal_world(positions, bounds)
    direction = moves.all_docking(rotations)  # (N, 6): [j, k] -> d
    # one (N, N) column per (k, r), stacked last: cheaper for XLA's CPU back end than a
    # broadcast shift, whose flat reshape turns into per-element index arithmetic
    columns = [((world >> direction[None, :, k]) & 1) != 0 for k in range(6) for _ in range(n_rolls)]
    n = positions.shape[0]
    return jnp.stack(columns, axis=-1).reshape(n, n, 6, n_rolls)


def action_legal(positions: jax.Array, rotations: jax.Array, bounds: jax.Array, i, j, k) -> jax.Array:
    """Whether the move ``(i, j, k, r)`` (any valid r) is legal, () bool: the rules for one
    action, so a step need not build the whole mask. Only the offset words of modules i and j
    are formed (2N pairs), and the face adjacency for R5 straight from the positions."""
    near_i = offset_bits(positions - positions[i])
    near_j = offset_bits(positions - positions[j])
    hood_i = jnp.sum(near_i & tables.NEIGHBOURHOOD_MASK, dtype=jnp.int32)
    hood_j = jnp.sum(near_j & tables.NEIGHBOURHOOD_MASK, dtype=jnp.int32)
    open_, free = target_bits(positions[j], hood_j, bounds)
    direction = moves.docking(rotations[j], k)
    removed = _u32(1) << jnp.asarray(i, jnp.uint32)
    grip = (hood_i & tables.FACE_MASK) != tables.FACE_MASK
    connected = connected_without(face_rows(positions), removed)
    ok = free | ((near_j[i] >> 24) & open_)
    return (i != 0) & (i != j) & grip & connected & (((ok >> direction) & 1) != 0)
