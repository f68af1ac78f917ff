"""The JAX move algebra (``reconfig.core.moves``) against the NumPy reference (``reconfig.core.rules``) on
every action of random states: layout, target cells, docking axes, rolled rotations, applying a
move and its inverse."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from reconfig.core import generate, lattice, moves, rules


def _states(roll: bool):
    """(task, state) pairs: a scrambled 5-module task and states along a random walk from it, and a 6-module task."""
    rng = np.random.default_rng(3)
    out = []
    for n, seed, count in ((5, 0, 3), (6, 1, 1)):
        task = generate.make_suite("scramble", n, 1, seed, depth=4, roll_actions=roll)[0].task
        state = rules.State.of(task)
        for _ in range(count):
            out.append((task, state))
            legal = np.argwhere(rules.legal_mask(task, state))
            state = rules.apply(task, state, legal[rng.integers(len(legal))])
    return out


@pytest.mark.parametrize("roll", [False, True])
def test_layout_targets_and_turns_match_the_reference_on_every_action(roll):
    for task, state in _states(roll):
        n, r_count = task.n_modules, task.n_rolls
        pos, rot = jnp.asarray(state.positions, jnp.int32), jnp.asarray(state.rotations, jnp.int32)
        direction, cells = (np.asarray(x) for x in moves.all_targets(pos, rot))
        rolled = np.asarray(moves.all_turned(rot, jnp.asarray(direction), r_count))
        assert np.array_equal(np.asarray(moves.all_docking(rot)), direction)
        flat = np.arange(moves.n_actions(n, r_count))
        i, j, k, r, ok = (np.asarray(x) for x in jax.jit(moves.decode, static_argnums=(1, 2))(flat, n, r_count))
        assert ok.all() and not np.asarray(moves.decode(-1, n, r_count)[4])
        assert np.array_equal(np.asarray(moves.encode(i, j, k, r, n, r_count)), flat)
        for a in flat:
            action = (int(i[a]), int(j[a]), int(k[a]), int(r[a]))
            assert rules.unflatten(task, a) == action and rules.flat_index(task, action) == a
            jj, kk, rr = action[1:]
            assert direction[jj, kk] == rules.docking_direction(state, jj, kk) == moves.docking(rot[jj], kk)
            assert np.array_equal(cells[jj, kk], rules.target_cell(state, jj, kk))
            assert rolled[action] == lattice.ROLL[direction[jj, kk], rr, state.rotations[action[0]]]


@pytest.mark.parametrize("roll", [False, True])
def test_apply_and_inverse_match_the_reference_on_every_legal_action(roll):
    apply = jax.jit(moves.apply)
    inverse = jax.jit(moves.inverse, static_argnums=5)
    for task, state in _states(roll):
        pos, rot = jnp.asarray(state.positions, jnp.int32), jnp.asarray(state.rotations, jnp.int32)
        for action in map(tuple, np.argwhere(rules.legal_mask(task, state))):
            after = rules.apply(task, state, action)
            p, q = apply(pos, rot, *action)
            assert np.array_equal(np.asarray(p), after.positions) and np.array_equal(np.asarray(q), after.rotations)
            if rules.inverse_action(task, state, action) is None:
                continue  # no exact inverse exists (a roll about an axis nothing docks along)
            back = rules.unflatten(task, int(inverse(pos, rot, p, q, action[0], task.n_rolls)))
            undone = rules.apply(task, after, back)
            assert np.array_equal(undone.positions, state.positions) and np.array_equal(undone.rotations, state.rotations)


def test_replay_gives_every_state_and_names_the_illegal_step():
    entry = generate.scrambled_task(2, 6, 4)
    states = rules.replay(entry.task, entry.reference_plan)
    assert len(states) == len(entry.reference_plan) + 1 and rules.solved(entry.task, states[-1])
    for before, after, action in zip(states, states[1:], entry.reference_plan):
        assert np.array_equal(rules.apply(entry.task, before, action).positions, after.positions)
    bad = [tuple(entry.reference_plan[0]), (0, 1, 0, 0)]
    with pytest.raises(ValueError, match="step 1: action \\[0, 1, 0, 0\\] breaks R1"):
        rules.replay(entry.task, bad)


def test_n_rolls_is_derived_in_one_place():
    assert lattice.n_rolls(False) == 1 and lattice.n_rolls(True) == lattice.ROLL.shape[1] == 4
    for roll in (False, True):
        task = generate.make_suite("scramble", 4, 1, 0, depth=1, roll_actions=roll)[0].task
        assert rules.action_shape(task)[-1] == task.n_rolls == lattice.n_rolls(roll)
