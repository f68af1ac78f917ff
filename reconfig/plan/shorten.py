"""Shorten a legal plan by merging moves: a post-pass that never lengthens a plan.

Two kinds of pairs of moves become one move (or none), each only if every step between stays
legal; the plan then ends in the same state (up to interchangeable modules) and is shorter:

- **One module twice**: module ``i`` moves from ``a`` to ``b`` at step ``p`` and next from ``b``
  to ``c`` at step ``s``. It moves from ``a`` to ``c`` at ``s`` (waiting on ``a``) or at ``p``
  (going straight to ``c``), or not at all when ``c == a`` with the same rotation.
- **Make way, then fill** (without rolls, where a module's rotation never changes): module ``i``
  leaves cell ``x`` for ``y`` at ``p`` and a module ``i2`` with the same identity (type and
  facing) fills ``x`` from ``z`` at ``s``, neither moving in between. Then ``i`` stays on ``x``
  and ``i2`` goes from ``z`` to ``y`` at ``s`` or at ``p``; the later steps swap the names of
  ``i`` and ``i2`` (the same cells, so the same legality).

Moves are kept as (module, target cell, rotation after) and re-encoded with
``MoveModel.action_to``, so a step that docked onto a moved module may dock onto another one.
"""

from __future__ import annotations

from reconfig.core import lattice
from reconfig.core.successors import MoveModel

_FACE_DIRECTION = lattice.FACE_DIRECTION.tolist()
_FACE_TOWARD = lattice.BODY_FACE.tolist()
Action = tuple[int, int, int, int]
Step = tuple[int, int, int]  # (module, target cell, rotation after the move)


def _replay(model: MoveModel, actions) -> tuple[list[tuple], list[Step]]:
    """The state before each action and the actions as steps."""
    cells, rots = model.start()
    states, steps = [], []
    for action in actions:
        states.append((cells, rots))
        cells, rots = model.apply(cells, rots, action)
        i = action[0]
        steps.append((i, cells[i], rots[i]))
    return states, steps


def _encode(model: MoveModel, state, steps: list[Step]) -> list[Action] | None:
    """The actions of ``steps`` played from ``state``, or None as soon as one is illegal."""
    cells, rots = state
    actions = []
    for i, t, q in steps:
        action = model.action_to(cells, rots, i, t, q)
        if action is None:
            return None
        actions.append(action)
        cells, rots = cells[:i] + (t,) + cells[i + 1:], rots[:i] + (q,) + rots[i + 1:]
    return actions


def _first_legal(model: MoveModel, state, variants) -> list[Action] | None:
    for variant in variants:
        actions = _encode(model, state, variant)
        if actions is not None:
            return actions
    return None


def _same_module(model: MoveModel, state, steps: list[Step], p: int, s: int) -> list[Action] | None:
    """Steps ``p..s`` (module ``i`` moves at both ends only) with one move of ``i`` or none."""
    i, t, q = steps[s]
    cells, rots = state
    between = steps[p + 1:s]
    variants = [between] if (t, q) == (cells[i], rots[i]) else []
    return _first_legal(model, state, variants + [between + [steps[s]], [steps[s]] + between])


def _make_way(model: MoveModel, state, steps: list[Step], p: int, s: int) -> list[Action] | None:
    """Steps ``p..s`` (``i`` leaves ``x`` for ``y``, ``i2`` fills ``x``) with ``i`` staying on ``x``
    and ``i2`` moving to ``y`` instead."""
    i, y, _q = steps[p]
    i2 = steps[s][0]
    moved = (i2, y, state[1][i2])
    between = steps[p + 1:s]
    return _first_legal(model, state, [between + [moved], [moved] + between])


def _swap_names(rotations, actions: list[Action], a: int, b: int) -> list[Action]:
    """``actions`` with modules ``a`` and ``b`` exchanged (as mover and as anchor), for a model
    without rolls (each module keeps its start ``rotations``): the anchor's face is re-encoded."""
    swap = {a: b, b: a}
    out = []
    for i, j, k, r in actions:
        j2 = swap.get(j, j)
        if j2 != j:
            k = _FACE_TOWARD[rotations[j2]][_FACE_DIRECTION[rotations[j]][k]]
        out.append((swap.get(i, i), j2, k, r))
    return out


def shorten(model: MoveModel, actions) -> tuple[Action, ...]:
    """``actions`` (a legal plan from the task's start) with pairs of moves merged while that is
    legal (module docstring); the end state is the same up to interchangeable modules."""
    actions = [tuple(a) for a in actions]
    rotations0 = model.start()[1]
    fixed_rotations = model.n_rolls == 1
    start = 0  # pairs that end before ``start`` were all tried on the same prefix
    while True:
        states, steps = _replay(model, actions)
        last: dict[int, int] = {}  # module -> its last move so far
        left: dict[int, int] = {}  # cell -> the last step that left it so far
        for s, (i, t, _q) in enumerate(steps):
            p = last.get(i)
            merged = None
            if s >= start and p is not None:
                merged, tail = _same_module(model, states[p], steps, p, s), actions[s + 1:]
            w = left.get(t)
            if merged is None and s >= start and fixed_rotations and w is not None:
                other = steps[w][0]
                same = model.element(other, t, rotations0[other]) == model.element(i, t, rotations0[i])
                if other != i and same and last.get(other) == w and (p is None or p < w):
                    merged = _make_way(model, states[w], steps, w, s)
                    p, tail = w, _swap_names(rotations0, actions[s + 1:], i, other)
            if merged is not None:
                actions = actions[:p] + merged + tail
                start = p
                break
            last[i] = s
            left[states[s][0][i]] = s
        else:
            return tuple(actions)
