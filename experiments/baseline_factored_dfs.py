"""Benchmark baseline, frozen: ``envs/factored.py`` as of commit 17d1917 (before issue 15's
data-parallel R5), kept only so ``experiments/bench_scaling_n.py`` can time the sequential
depth-first R5 and the N x N pair words side by side with ``envs.factored`` in one run. Not used
by the env or training. Its original docstring:

The factorised action form for large N: the module to move, then the target face.

The dense mask of DESIGN "Moves" has N * N * 6 * R entries (393,216 at N = 256 without rolls)
and its R5 check holds N-bit rows (``envs.mask``: at most 32 modules). Here the same rules are
split in two masks, composed exactly: ``module_mask`` (N,) says which modules have a legal move,
``target_mask(i)`` (N, 6) which body faces ``k`` of which modules ``j`` module ``i`` may dock
onto; action ``(i, j, k, r)`` is legal iff ``module_mask[i] & target_mask(i)[j, k]`` and
``0 <= r < R``. R5 is one depth-first search from module 0 for the cut vertices (Tarjan's
low points; ``7 N`` fixed steps of a ``fori_loop``), so any N works; R3, R4, R6 and R7 come from
``envs.mask.offset_words`` and ``envs.mask.target_words``. Memory per state is O(N^2) while a
mask is computed and N + 6 N booleans for the two masks.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax

from envs import mask as masks
from envs import tables
from reconfig.core import moves


def module_neighbours(positions: jax.Array) -> jax.Array:
    """``[m, d]``: the module in the cell next to module m along world direction d, -1 if
    none; (N, 6) int32."""
    diff = positions[None, :, :] - positions[:, None, :]  # [m, x] = pos[x] - pos[m]
    hit = jnp.all(diff[:, :, None, :] == jnp.asarray(tables.NORMALS)[None, None], axis=-1)  # (N, N, 6)
    return jnp.where(jnp.any(hit, axis=1), jnp.argmax(hit, axis=1), -1).astype(jnp.int32)


def cut_vertices(neighbours: jax.Array) -> jax.Array:
    """R5 for every module at once: ``[m]`` is True when the structure without m falls apart
    (m is a cut vertex), (N,) bool, for a connected structure. Iterative Tarjan from module 0:
    each step either follows one of the current module's six faces or finishes it, so ``7 N``
    steps visit everything."""
    n = neighbours.shape[0]
    minus = jnp.full(n, -1, jnp.int32)
    init = (jnp.int32(0), minus.at[0].set(0), jnp.zeros(n, jnp.int32), minus, jnp.zeros(n, jnp.int32),
            jnp.int32(0), jnp.zeros(n, bool), jnp.int32(0), jnp.bool_(False))

    def step(_, carry):
        v, order, low, parent, ptr, counter, cut, root_children, done = carry
        d = ptr[v]
        follow = ~done & (d < 6)
        w = neighbours[v, jnp.minimum(d, 5)]
        ws = jnp.maximum(w, 0)
        fresh = follow & (w >= 0) & (order[ws] < 0)
        back = follow & (w >= 0) & (order[ws] >= 0) & (w != parent[v])
        ptr = ptr.at[v].add(follow.astype(jnp.int32))
        counter = counter + fresh.astype(jnp.int32)
        order = order.at[ws].set(jnp.where(fresh, counter, order[ws]))
        low = low.at[ws].set(jnp.where(fresh, counter, low[ws]))
        parent = parent.at[ws].set(jnp.where(fresh, v, parent[ws]))
        root_children = root_children + (fresh & (v == 0)).astype(jnp.int32)
        low = low.at[v].set(jnp.where(back, jnp.minimum(low[v], order[ws]), low[v]))
        finish = ~done & (d >= 6)
        p = parent[v]
        ps = jnp.maximum(p, 0)
        up = finish & (p >= 0)
        low = low.at[ps].set(jnp.where(up, jnp.minimum(low[ps], low[v]), low[ps]))
        cut = cut.at[ps].set(cut[ps] | (up & (p != 0) & (low[v] >= order[ps])))
        done = done | (finish & (p < 0))
        v = jnp.where(fresh, w, jnp.where(up, p, v))
        return v, order, low, parent, ptr, counter, cut, root_children, done

    out = lax.fori_loop(0, 7 * n, step, init)
    cut, root_children = out[6], out[7]
    return cut.at[0].set(root_children > 1)


def _parts(positions: jax.Array, bounds: jax.Array):
    """``(words, open_, free, movable)``: the pair words and target words of ``envs.mask``, and
    R1, R5, R6 per module, (N,) bool."""
    n = positions.shape[0]
    words = masks.offset_words(positions)
    open_, free, hood = masks.target_words(positions, bounds, words)
    grip = (hood & tables.FACE_MASK) != tables.FACE_MASK
    movable = (jnp.arange(n) != 0) & grip & ~cut_vertices(module_neighbours(positions))
    return words, open_, free, movable


def _target_words(words, open_, free, i) -> jax.Array:
    """(N,) 6-bit words over world directions of the targets next to each j that module i may
    move to (R2, R3, R4, R7): free ones, and those enclosed but for i's own cell."""
    n = words.shape[0]
    vacated = (words[:, i] >> 24) & open_
    return jnp.where(jnp.arange(n) != i, free | vacated, 0)


def _modules(words, open_, free, movable) -> jax.Array:
    n = words.shape[0]
    vacated = (words.T >> 24) & open_[None, :]  # [i, j]
    reach = jnp.where(jnp.eye(n, dtype=bool), 0, free[None, :] | vacated)
    return movable & jnp.any(reach != 0, axis=1)


def _targets(words, open_, free, movable, rotations, i) -> jax.Array:
    direction = moves.all_docking(rotations)  # (N, 6): [j, k] -> d
    ok = _target_words(words, open_, free, i)
    return movable[i] & (((ok[:, None] >> direction) & 1) != 0)


def random_move(key: jax.Array, positions: jax.Array, rotations: jax.Array, bounds: jax.Array, n_rolls: int):
    """A uniformly random legal module, then a uniformly random legal target of it and roll:
    ``(i, j, k, r)`` int32, and whether any move was legal."""
    n = positions.shape[0]
    pick_module, pick_target, pick_roll = jax.random.split(key, 3)
    parts = _parts(positions, bounds)
    movable = _modules(*parts)
    i = jax.random.categorical(pick_module, jnp.where(movable, 0.0, -jnp.inf))
    targets = _targets(*parts, rotations, i).reshape(-1)
    t = jax.random.categorical(pick_target, jnp.where(targets, 0.0, -jnp.inf))
    r = jax.random.randint(pick_roll, (), 0, n_rolls)
    return (i.astype(jnp.int32), (t // 6).astype(jnp.int32), (t % 6).astype(jnp.int32), r), jnp.any(movable) & (n > 1)
