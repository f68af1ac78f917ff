"""The factorised action form (envs.factored) equals the dense mask and the NumPy reference."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs import factored
from reconfig.core import generate, rules
from reconfig.core.successors import MoveModel, articulation_points


def _states(n: int, roll: bool, count: int = 4, walk: int = 6):
    """States along random walks of scrambled tasks (tight bounds in the first: R3)."""
    out = []
    for t in range(count):
        entry = generate.scrambled_task(500 + 10 * n + t, n, walk, roll_actions=roll, bounds=2 if t == 0 else 3)
        task, state = entry.task, rules.State.of(entry.task)
        out.append((task, state))
        for action in entry.reference_plan:
            state = rules.apply(task, state, action)
            out.append((task, state))
    return out


def _arrays(task, state):
    return jnp.asarray(state.positions, jnp.int32), jnp.asarray(state.rotations, jnp.int32), jnp.int32(task.bounds)


@pytest.mark.parametrize("n,roll", [(4, False), (9, True), (16, False)])
def test_composed_masks_equal_reference_and_dense(n, roll):
    dense = jax.jit(factored.dense_mask, static_argnums=3)
    jax_dense = jax.jit(envs.legal_mask, static_argnums=3)
    modules = jax.jit(factored.module_mask)
    for task, state in _states(n, roll):
        p, q, b = _arrays(task, state)
        ref = rules.legal_mask(task, state)
        got = np.asarray(dense(p, q, b, task.n_rolls))
        assert np.array_equal(got, ref), task.name
        assert np.array_equal(got, np.asarray(jax_dense(p, q, b, task.n_rolls)))
        assert np.array_equal(np.asarray(modules(p, q, b)), ref.reshape(n, -1).any(axis=1))


def test_cut_vertices_equal_tarjan_at_64_modules():
    """R5 beyond the 32-module bit sets: the JAX cut vertices equal the planners' Tarjan."""
    cut = jax.jit(lambda p: factored.cut_vertices(factored.module_neighbours(p)))
    for seed in range(3):
        task = generate.random_goal_task(seed, 64, bounds=6)
        model = MoveModel(task)
        cells = model.start()[0]
        index = {c: m for m, c in enumerate(cells)}
        adjacency = [[index[c] for c in model.neighbours[cell] if c in index] for cell in cells]
        expected = articulation_points(adjacency)
        got = np.flatnonzero(np.asarray(cut(jnp.asarray(task.positions, jnp.int32))))
        assert set(got.tolist()) == expected


def test_random_move_is_legal_at_40_modules():
    task = generate.random_goal_task(3, 40, bounds=6)
    state = rules.State.of(task)
    draw = jax.jit(factored.random_move, static_argnums=4)
    key = jax.random.key(0)
    for _ in range(5):
        key, sub = jax.random.split(key)
        (i, j, k, r), any_legal = draw(sub, *_arrays(task, state), task.n_rolls)
        assert bool(any_legal)
        action = (int(i), int(j), int(k), int(r))
        assert rules.broken_rule(task, state, action) is None, action
        state = rules.apply(task, state, action)
