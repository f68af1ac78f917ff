"""The JAX mask and step against the NumPy reference (reconfig.core.rules) on hundreds of states."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs import state as st
from reconfig.core import generate, lattice, rules
from reconfig.core.task import GoalEntry, Task

# N from 3 to 16, with and without roll actions; one compile per entry.
CONFIGS = [(3, False), (3, True), (6, True), (9, False), (12, True), (16, False), (16, True)]
TASKS_PER_CONFIG = 5
WALK = 12


def _reference_walk(task: Task, rng: np.random.Generator, steps: int):
    """States along a random walk mixing legal and arbitrary actions, with reference outcomes."""
    state = rules.State.of(task)
    n_actions = int(np.prod(rules.action_shape(task)))
    out = []
    for _ in range(steps):
        mask = rules.legal_mask(task, state)
        legal = np.flatnonzero(mask.reshape(-1))
        if len(legal) and rng.random() < 0.7:
            flat = int(rng.choice(legal))
        else:
            flat = int(rng.integers(n_actions))
        action = rules.unflatten(task, flat)
        rule = rules.broken_rule(task, state, action)
        nxt = state if rule is not None else rules.apply(task, state, action)
        out.append((state, mask, flat, rule, nxt, rules.distance(task, nxt)))
        state = nxt
    return out


def _batched_step(env: envs.Env):
    def one(task, positions, rotations, action):
        state = st.EnvState(task, positions, rotations, jnp.int32(0), st.distance(task, positions, rotations),
                            jnp.bool_(False), jax.random.key(0))
        mask = envs.legal_mask(positions, rotations, task.bounds, env.n_rolls)
        nxt, _reward, _term, _trunc, extras = env.transition(state, action)
        return mask, nxt.positions, envs.poses(nxt), extras
    return jax.jit(jax.vmap(one))


@pytest.mark.parametrize("n,roll", CONFIGS)
def test_mask_and_step_equal_reference(n, roll):
    rng = np.random.default_rng(n * 2 + roll)
    tasks, records = [], []
    for t in range(TASKS_PER_CONFIG):
        bounds = 2 if t == 0 else 3  # tight bounds exercise R3
        task = generate.scrambled_task(100 * n + t, n, 6, roll_actions=roll, bounds=bounds).task
        tasks.append(task)
        records += [(t, *rec) for rec in _reference_walk(task, rng, WALK)]
    env = envs.from_suite(tasks)
    names = env.type_names
    arrays = [st.task_arrays(task, names) for task in tasks]
    batch_task = st.stack([arrays[r[0]] for r in records])
    positions = jnp.asarray(np.stack([r[1].positions for r in records]), jnp.int32)
    rotations = jnp.asarray(np.stack([r[1].rotations for r in records]), jnp.int32)
    actions = jnp.asarray([r[3] for r in records], jnp.int32)
    mask, new_pos, new_poses, extras = _batched_step(env)(batch_task, positions, rotations, actions)
    mask = np.asarray(mask)
    for b, (t, _state, ref_mask, _flat, rule, nxt, dist) in enumerate(records):
        assert np.array_equal(mask[b].reshape(ref_mask.shape), ref_mask), f"mask differs: {tasks[t].name} state {b}"
        assert bool(extras["illegal"][b]) == (rule is not None), (b, rule)
        assert np.array_equal(np.asarray(new_pos[b]), nxt.positions), b
        assert np.array_equal(np.asarray(new_poses[b]), lattice.POSES[nxt.rotations]), b
        assert int(extras["distance"][b]) == dist
        assert bool(extras["solved"][b]) == (dist == 0)
    assert any(r[4] is not None for r in records) and any(r[4] is None for r in records)


def _task_of_cells(cells, roll: bool, bounds: int = 3) -> Task:
    """A task whose modules sit on ``cells`` (cells[0] the origin) with random rotations."""
    rng = np.random.default_rng(len(cells))
    cells = np.asarray(cells, dtype=np.int64)
    rotations = np.concatenate([[0], rng.integers(0, 24, len(cells) - 1)])
    types = {"core": None, "camera": 0, "battery": None}
    module_types = ("core",) + tuple("camera" if m % 2 else "battery" for m in range(1, len(cells)))
    goal = tuple(GoalEntry(t, tuple(int(x) for x in c)) for t, c in zip(module_types, cells))
    return Task("compact", bounds, roll, types, module_types, cells, rotations.astype(np.int64), goal)


def _ring_around(centre):
    """The 18 cells within lattice distance 2 of ``centre`` that touch it or two of its
    neighbours: an empty cell fully enclosed (R7) whose six neighbours can still move."""
    c = np.asarray(centre)
    return [tuple(c + o) for o in np.asarray(envs.tables.NEIGHBOURHOOD) if np.abs(o).max() == 1]


def _broken_rules(task: Task) -> set:
    state = rules.State.of(task)
    n = task.n_modules
    return {rules.broken_rule(task, state, (i, j, k, 0)) for i in range(n) for j in range(n) for k in range(6)}


@pytest.mark.parametrize("roll", [False, True])
def test_compact_structures_exercise_r5_r6_r7(roll):
    # a 3x3 slab whose centre (1, 0, 0) is covered above and below (it cannot be grasped, R6),
    # with a tail through a cut vertex (R5)
    slab = [(x, y, 0) for x in range(3) for y in (-1, 0, 1)]
    plus = [(0, 0, 0)] + [c for c in slab if c != (0, 0, 0)] + [(1, 0, 1), (1, 0, -1), (0, 0, 1), (0, 0, -1), (3, 0, 0), (4, 0, 0)]
    # the 18 cells around the empty (1, 0, 0) that touch it or two of its neighbours, and a tail
    # whose far end is more than two cells from the anchors on the ring's other side (offsets
    # beyond the neighbourhood words must not count as next to the target)
    ring = [(0, 0, 0)] + [c for c in _ring_around((1, 0, 0)) if c != (0, 0, 0)] + [(3, 0, 0), (4, 0, 0)]
    cases = [(plus, {"R1", "R2", "R4", "R5", "R6", None}), (ring, {"R1", "R2", "R4", "R7", None})]
    for cells, expected in cases:
        task = _task_of_cells(cells, roll, bounds=4)
        ref = rules.legal_mask(task, rules.State.of(task))
        got = jax.jit(envs.legal_mask, static_argnums=3)(jnp.asarray(task.positions, jnp.int32), jnp.asarray(task.rotations, jnp.int32),
                              jnp.int32(task.bounds), task.n_rolls)
        assert np.array_equal(np.asarray(got), ref), cells
        assert expected <= _broken_rules(task), cells


@pytest.mark.parametrize("n,roll", [(6, True), (12, False)])
def test_distance_after_moves_equals_the_distance_of_each_legal_successor(n, roll):
    rng = np.random.default_rng(7 + n)
    tasks = [generate.scrambled_task(500 + n + t, n, 8, roll_actions=roll, bounds=3).task for t in range(3)]
    names = envs.from_suite(tasks).type_names
    rolls = 4 if roll else 1
    after = jax.jit(lambda task, p, q: st.distance_after_moves(task, p, q, rolls))
    checked = 0
    for task in tasks:
        arrays = st.task_arrays(task, names)
        for state, mask, *_ in _reference_walk(task, rng, 6):
            got = np.asarray(after(arrays, jnp.asarray(state.positions, jnp.int32),
                                   jnp.asarray(state.rotations, jnp.int32))).reshape(mask.shape)
            for flat in np.flatnonzero(mask.reshape(-1)):
                nxt = rules.apply(task, state, rules.unflatten(task, int(flat)))
                assert got.reshape(-1)[flat] == rules.distance(task, nxt), f"{task.name}: action {flat}"
                checked += 1
    assert checked > 100
