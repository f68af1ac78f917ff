"""The factorised action form (envs.factored) equals the dense mask and the NumPy reference."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import networkx as nx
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
    dense = jax.jit(factored.legal_mask, static_argnums=3)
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


def _grid_structures(n: int, count: int, seed: int = 1):
    """``count`` random face-connected sets of ``n`` cells (breadth-first from a random cell of
    a dense random box: many cycles and cross edges), in random module order, with their face
    graph."""
    rng = np.random.default_rng(seed + n)
    out = []
    while len(out) < count:
        side = int(rng.integers(3, 7))
        cells = [tuple(int(v) for v in c) for c in np.argwhere(rng.random((side,) * 3) < rng.uniform(0.4, 0.9))]
        graph = nx.Graph()
        graph.add_nodes_from(cells)
        graph.add_edges_from((a, b) for a in cells for b in cells if sum(abs(x - y) for x, y in zip(a, b)) == 1)
        if len(cells) < n:
            continue
        start = cells[int(rng.integers(len(cells)))]
        part = [start] + [b for _, b in nx.bfs_edges(graph, start)]
        if len(part) < n:
            continue
        order = [part[m] for m in rng.permutation(n)]
        out.append((order, graph.subgraph(order)))
    return out


def _tree_structures():
    """Face-connected structures without cycles, where the spanning tree is the whole graph and
    deep: a line and a staircase of 64 modules, and a comb (a line with one-module teeth on every
    other module), each in random module order."""
    rng = np.random.default_rng(7)
    line = [(x, 0, 0) for x in range(64)]
    stairs = [(m // 2 + m % 2, m // 2, 0) for m in range(64)]
    comb = [(x, 0, 0) for x in range(22)] + [(x, 1, 0) for x in range(0, 22, 2)]
    out = []
    for cells in (line, stairs, comb, line[:1], line[:2]):
        graph = nx.Graph()
        graph.add_nodes_from(cells)
        graph.add_edges_from((a, b) for a in cells for b in cells if sum(abs(x - y) for x, y in zip(a, b)) == 1)
        assert nx.is_tree(graph)
        out.append(([cells[m] for m in rng.permutation(len(cells))], graph))
    return out


@pytest.mark.parametrize("dtype, module_dtype, backend", [("int8", "int8", None), ("int16", "int16", None),
                                                          ("int32", "int32", None), ("int16", "int8", None),
                                                          ("int16", None, "gpu")])
def test_cut_vertices_equal_networkx(dtype, module_dtype, backend, monkeypatch):
    """R5 (Tarjan-Vishkin on an Euler tour) against networkx's articulation points on dense
    random structures, where breadth-first trees have many cross edges, and on trees (lines,
    staircases, combs), whose tours are long and whose every inner module is a cut vertex; in
    each integer type that numbers the structure's tour slots (int8: up to 63 modules), with
    int8 module numbers beside int16 tour slots (the GPU's default at 64 modules), and in the
    forms a GPU compiles (``backend``: several rounds a convergence check, the fixed points'
    index carried and kept, the default types and cell look-ups off the CPU)."""
    if backend is not None:
        monkeypatch.setattr(jax, "default_backend", lambda: backend)
    cut = jax.jit(lambda p: factored.cut_vertices(factored.module_neighbours(p), dtype, module_dtype))
    structures = [s for n in (2, 7, 24, 40, 64) for s in _grid_structures(n, 60 if n < 40 else 15)]
    for order, graph in structures + _tree_structures():
        if dtype not in factored.r5_dtypes(len(order)):
            continue
        expected = {order.index(c) for c in nx.articulation_points(graph)}
        got = np.flatnonzero(np.asarray(cut(jnp.asarray(order, jnp.int32))))
        assert set(got.tolist()) == expected, order


def test_take_under_vmap_equals_take_for_every_batching():
    """``factored._take``'s batching rule (one gather from the lanes laid end to end) gives
    ``take``'s values with batched values, batched indices or both, nested vmaps included."""
    values = jnp.arange(3 * 4 * 7, dtype=jnp.int16).reshape(3, 4, 7) * 5 - 40
    index = (jnp.arange(3 * 4 * 2 * 5, dtype=jnp.int8).reshape(3, 4, 2, 5) * 3) % 7
    expect = jnp.take_along_axis(values[:, :, None, :], index.astype(jnp.int32).reshape(3, 4, 1, 10), axis=-1)
    expect = expect.reshape(3, 4, 2, 5)
    np.testing.assert_array_equal(jax.jit(jax.vmap(jax.vmap(factored._take)))(values, index), expect)
    np.testing.assert_array_equal(jax.vmap(factored._take, in_axes=(0, None))(values[:, 0], index[0, 0]),
                                  jnp.stack([jnp.take(v, index[0, 0]) for v in values[:, 0]]))
    np.testing.assert_array_equal(jax.vmap(factored._take, in_axes=(None, 0))(values[0, 0], index[:, 0]),
                                  jnp.take(values[0, 0], index[:, 0]))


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


def _path_graph_structures(n: int, seed: int = 0):
    """Adversarial 64-module structures for R5 (the deepest spanning trees, the most rounds of
    any round-based search): a straight line, a snake of rows one cell apart (a path, every
    inner module a cut vertex), a ring (no cut vertex), two rings joined by a line, and random
    face trees; each in its natural module order (module 0 at an end) and a random order."""
    rng = np.random.default_rng(seed)
    line = [(x, 0, 0) for x in range(n)]
    snake, x, y, step = [], 0, 0, 1
    while len(snake) < n:
        snake.append((x, y, 0))
        if 0 <= x + step < 9:
            x += step
        else:
            snake += [(x, y + 1, 0)]
            y, step = y + 2, -step
    side = n // 4 + 1
    ring = [c for c in ((x, y, 0) for x in range(side) for y in range(side)) if c[0] in (0, side - 1) or c[1] in (0, side - 1)]
    small = [(x, y, 0) for x in range(7) for y in range(7) if x in (0, 6) or y in (0, 6)]  # 24 cells
    rings = small + [(x + 7 + n - 48, y, 0) for x, y, _ in small] + [(7 + k, 3, 0) for k in range(n - 48)]
    trees = []
    for _ in range(3):
        cells = {(0, 0, 0)}
        while len(cells) < n:
            a = list(cells)[int(rng.integers(len(cells)))]
            c = tuple(int(v) for v in np.add(a, rng.permutation(np.eye(3, dtype=int))[0] * rng.choice([-1, 1])))
            touching = sum(tuple(np.add(c, s * e)) in cells for e in np.eye(3, dtype=int) for s in (-1, 1))
            if c not in cells and touching == 1:
                cells.add(c)
        trees.append(sorted(cells))
    out = []
    for cells in [line, snake[:n], ring, rings, *trees]:
        assert len(set(cells)) == n, len(set(cells))
        out += [list(cells), [cells[m] for m in rng.permutation(n)]]
    return out


def test_r5_on_long_paths_rings_and_trees():
    """R5 equals networkx's articulation points on structures whose spanning trees are as deep
    as can be (lines, snakes: depth 63) and on rings and trees, and the one-module
    ``separates`` of the step's rule check agrees with it."""
    n = 64
    cut = jax.jit(lambda p: factored.cut_vertices(factored.module_neighbours(p)))
    each = jax.jit(lambda p: jax.vmap(lambda i: factored.separates(factored.module_neighbours(p), i))(jnp.arange(1, n)))
    for order in _path_graph_structures(n):
        graph = nx.Graph((a, b) for a in order for b in order if sum(abs(x - y) for x, y in zip(a, b)) == 1)
        expected = {order.index(c) for c in nx.articulation_points(graph)}
        p = jnp.asarray(order, jnp.int32)
        got = np.asarray(cut(p))
        assert set(np.flatnonzero(got).tolist()) == expected, order
        assert np.array_equal(np.asarray(each(p)), got[1:])


def test_every_look_up_finds_the_same_neighbours():
    """``occupants`` by comparisons equals the sorted search on every cell of each module's
    neighbourhood, empty cells included; and ``neighbourhood`` gives the same face neighbours
    and neighbourhood words by each of ``LOOKUPS``."""
    for order, _graph in _grid_structures(40, 4) + _tree_structures()[:2]:
        p = jnp.asarray(order, jnp.int32)
        cells = p[:, None, :] + factored._NEIGHBOURHOOD
        by_sort = np.asarray(factored.occupants(p, cells, compare=False))
        np.testing.assert_array_equal(np.asarray(factored.occupants(p, cells, compare=True)), by_sort)
        assert (by_sort == -1).any() and (by_sort >= 0).any()
        faces, hood = factored.neighbourhood(p, "sorted")
        np.testing.assert_array_equal(np.asarray(faces), by_sort[:, :6])
        for form in factored.LOOKUPS:
            other_faces, other_hood = factored.neighbourhood(p, form)
            np.testing.assert_array_equal(np.asarray(other_faces), np.asarray(faces), err_msg=form)
            np.testing.assert_array_equal(np.asarray(other_hood), np.asarray(hood), err_msg=form)


def test_unknown_look_ups_and_too_narrow_integer_types_are_refused():
    p = jnp.zeros((64, 3), jnp.int32).at[:, 0].set(jnp.arange(64))
    with pytest.raises(ValueError, match="lookup"):
        factored.neighbourhood(p, "hashed")
    with pytest.raises(ValueError, match="int8 cannot number the 129 tour slots"):
        factored.cut_vertices(factored.module_neighbours(p), "int8")
