"""The plan shortener (reconfig.plan.shorten): shorter or equal, legal, same end state."""

from __future__ import annotations

import numpy as np
import pytest

from reconfig.core import generate, rules
from reconfig.core.successors import MoveModel
from reconfig.plan.shorten import shorten


def _walk(task, steps, seed):
    """A random legal walk from the task's start."""
    rng = np.random.default_rng(seed)
    state, actions = rules.State.of(task), []
    for _ in range(steps):
        legal = np.argwhere(rules.legal_mask(task, state))
        action = tuple(int(x) for x in legal[rng.integers(len(legal))])
        state = rules.apply(task, state, action)
        actions.append(action)
    return actions


def _end_key(model, actions):
    cells, rots = model.start()
    for action in actions:
        cells, rots = model.apply(cells, rots, action)
    return model.key(cells, rots)


@pytest.mark.parametrize("roll", [False, True])
def test_shortened_walks_stay_legal_and_end_in_the_same_state(roll):
    before = after = 0
    for seed in range(4):
        task = generate.scrambled_task(seed, 8, 4, roll_actions=roll, bounds=4).task
        model = MoveModel(task)
        actions = _walk(task, 12, seed)
        short = shorten(model, actions)
        assert len(short) <= len(actions)
        assert rules.check_plan(task, short).bad_step is None
        assert _end_key(model, short) == _end_key(model, actions)
        before, after = before + len(actions), after + len(short)
    assert after < before  # random walks wander: some moves merge


def test_a_move_and_its_undo_vanish_and_a_detour_becomes_one_move():
    task = generate.scrambled_task(1, 8, 4, bounds=4).task
    model = MoveModel(task)
    there = _walk(task, 1, 0)
    state = rules.apply(task, rules.State.of(task), there[0])
    back = [tuple(int(x) for x in a) for a in np.argwhere(rules.legal_mask(task, state))
            if rules.apply(task, state, a).positions.tolist() == rules.State.of(task).positions.tolist()]
    assert back and shorten(model, there + back[:1]) == ()
    detour = there + _walk_from(task, state, there[0][0], 1)
    short = shorten(model, detour)
    assert len(short) == 1 and _end_key(model, short) == _end_key(model, detour)


def _walk_from(task, state, module, steps):
    """``steps`` legal moves of ``module`` from ``state`` that do not bring it back to its start cell."""
    home = rules.State.of(task).positions[module].tolist()
    out = []
    for _ in range(steps):
        legal = [tuple(int(x) for x in a) for a in np.argwhere(rules.legal_mask(task, state)) if a[0] == module]
        action = next(a for a in legal if rules.apply(task, state, a).positions[module].tolist() != home)
        state = rules.apply(task, state, action)
        out.append(action)
    return out
