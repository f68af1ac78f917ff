"""Array form of tasks and the environment state (pytrees), and their conversion from ``reconfig``.

A task becomes ``TaskArrays``: fixed-shape int32 arrays for N modules and the N goal entries (a
well-formed goal has one entry per module). Type ids index a type vocabulary (a tuple of names)
fixed per environment, so tasks with different ``types`` dicts can share one bank.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs import tables
from reconfig.core import moves
from reconfig.core.task import Task


@struct.dataclass
class TaskArrays:
    """One task as arrays (add a leading axis for a bank of tasks).

    positions (N, 3) and rotations (N,): the start configuration; types (N,): type id of each
    module; faces (N,): functional body face of each module, -1 if none; goal_positions (N, 3),
    goal_types (N,), goal_facing (N,): the goal entries, facing -1 for "any"; bounds (): R3 bound.
    """

    positions: jax.Array
    rotations: jax.Array
    types: jax.Array
    faces: jax.Array
    goal_positions: jax.Array
    goal_types: jax.Array
    goal_facing: jax.Array
    bounds: jax.Array


@struct.dataclass
class EnvState:
    """The environment state: the task being solved, the current configuration, the step count,
    the number of unsatisfied goal entries, whether no action is legal, the key that later resets
    draw from, and the configuration's legal moves where its observation gave them.

    ``moves`` is the ``envs.factored.MoveWords`` of this configuration once ``Env.reset`` or
    ``Env.step`` observed it (``actions = "factored"`` without an arm mask), so the next step
    checks its move in O(N); ``None`` otherwise, and then the step checks the rules in full.
    ``neighbourhood`` is the configuration's ``envs.factored.Neighbourhood`` in the same envs
    (looked up at reset, then kept up to date by each step in O(N)); ``None`` otherwise, and then
    the next observation looks it up. Code that changes ``positions`` or ``rotations`` must set
    ``moves``, ``neighbourhood`` and ``goals`` to ``None``. ``goals`` is the configuration's
    ``GoalStatus`` in the same envs (made at reset, moved by each step in O(G)); ``None``
    otherwise, and then the step and the observation compare every module with every entry."""

    task: TaskArrays
    positions: jax.Array  # (N, 3) int32
    rotations: jax.Array  # (N,) int32, index into lattice.ROTATIONS
    steps: jax.Array  # () int32
    distance: jax.Array  # () int32
    stuck: jax.Array  # () bool: no legal action in this configuration
    key: jax.Array
    moves: Any = None  # envs.factored.MoveWords of this configuration, or None
    neighbourhood: Any = None  # envs.factored.Neighbourhood of this configuration, or None
    goals: Any = None  # GoalStatus of this configuration, or None


def type_vocabulary(tasks: Sequence[Task]) -> tuple[str, ...]:
    """Type names of all tasks in order of first appearance."""
    names: dict[str, None] = {}
    for task in tasks:
        for name in task.types:
            names.setdefault(name, None)
    return tuple(names)


def _task_numpy(task: Task, names: Sequence[str]) -> dict[str, np.ndarray]:
    """The fields of ``TaskArrays`` of ``task`` as NumPy int32 arrays; ValueError naming the task."""
    missing = [t for t in task.types if t not in names]
    if missing:
        raise ValueError(f"task {task.name}: types {missing} are not in the vocabulary {list(names)}")
    if len(task.goal) != task.n_modules:
        raise ValueError(f"task {task.name}: {len(task.goal)} goal entries for {task.n_modules} modules")
    index: dict[str, int] = {}
    for i, name in enumerate(names):
        index.setdefault(name, i)
    fields = {
        "positions": task.positions,
        "rotations": task.rotations,
        "types": [index[t] for t in task.module_types],
        "faces": [-1 if task.types[t] is None else task.types[t] for t in task.module_types],
        "goal_positions": np.reshape([g.pos for g in task.goal], (-1, 3)),
        "goal_types": [index[g.type] for g in task.goal],
        "goal_facing": [-1 if g.facing is None else g.facing for g in task.goal],
        "bounds": task.bounds,
    }
    return {k: np.asarray(v, np.int32) for k, v in fields.items()}


def task_arrays(task: Task, type_names: Sequence[str] | None = None) -> TaskArrays:
    """The array form of ``task``; ``type_names`` (default the task's own) fixes the type ids."""
    names = list(task.type_names if type_names is None else type_names)
    return TaskArrays(**{k: jnp.asarray(v) for k, v in _task_numpy(task, names).items()})


def bank_arrays(tasks: Sequence[Task], type_names: Sequence[str]) -> TaskArrays:
    """Same-size tasks as one bank (a leading task axis), built on the host and moved to the
    device once per field: fast for many thousands of tasks."""
    rows = [_task_numpy(t, list(type_names)) for t in tasks]
    return TaskArrays(**{k: jnp.asarray(np.stack([r[k] for r in rows])) for k in rows[0]})


def stack(items: Sequence[TaskArrays]) -> TaskArrays:
    """Stack same-size task arrays along a new leading axis (a bank), on the host (one
    ``jnp.stack`` of thousands of arrays compiles for minutes)."""
    return jax.tree.map(lambda *xs: jnp.asarray(np.stack([np.asarray(x) for x in xs])), *items)


def positions(state: EnvState) -> jax.Array:
    """Module positions of a single state, (N, 3) int32."""
    return state.positions


def poses(state: EnvState) -> jax.Array:
    """DESIGN pose 6-vectors of a single state's modules, (N, 6) int32."""
    return jnp.asarray(tables.POSES)[state.rotations]


def facing(task: TaskArrays, rotations: jax.Array) -> jax.Array:
    """World direction of each module's functional face, -1 for orientation-free modules, for
    rotations of shape (N, ...): module i's along the first axis (such as its rotation after
    every action, ``moves.all_turned``)."""
    faces = task.faces.reshape(task.faces.shape + (1,) * (rotations.ndim - 1))
    return jnp.where(faces >= 0, jnp.asarray(tables.FACE_DIRECTION)[rotations, jnp.maximum(faces, 0)], -1)


def _meets(task: TaskArrays, positions: jax.Array, rotations: jax.Array) -> jax.Array:
    """(G, N) bool: module n holds goal entry g (its type on the entry's cell, with the
    required facing if the entry has one)."""
    at = jnp.all(positions[None, :, :] == task.goal_positions[:, None, :], axis=-1)
    typed = task.types[None, :] == task.goal_types[:, None]
    faced = (task.goal_facing[:, None] < 0) | (facing(task, rotations)[None, :] == task.goal_facing[:, None])
    return at & typed & faced


def satisfied(task: TaskArrays, positions: jax.Array, rotations: jax.Array) -> jax.Array:
    """Goal entries that hold (DESIGN "Goal"), (N,) bool: a module of the entry's type on its
    cell, with the required facing if the entry has one."""
    return jnp.any(_meets(task, positions, rotations), axis=1)


def distance(task: TaskArrays, positions: jax.Array, rotations: jax.Array) -> jax.Array:
    """Number of unsatisfied goal entries, () int32."""
    return jnp.sum(~satisfied(task, positions, rotations)).astype(jnp.int32)


@struct.dataclass
class GoalStatus:
    """Which goal entries hold, ``satisfied`` (G,) bool, and which modules hold one, ``held``
    (N,) bool, of one configuration; ``moved`` keeps them up to date move by move in O(G)
    (``of`` compares every module with every entry, O(G N))."""

    satisfied: jax.Array
    held: jax.Array

    @classmethod
    def of(cls, task: TaskArrays, positions: jax.Array, rotations: jax.Array) -> GoalStatus:
        """The status of configuration ``(positions, rotations)`` of ``task``."""
        meets = _meets(task, positions, rotations)
        return cls(jnp.any(meets, axis=1), jnp.any(meets, axis=0))

    def moved(self, task: TaskArrays, positions: jax.Array, i, cell: jax.Array, rotation) -> GoalStatus:
        """The status after module ``i`` leaves ``positions[i]`` for the empty ``cell`` (3,) with
        ``rotation``, every other module staying put; equal to ``of`` the moved configuration:
        only the entries of the two cells can change (one module a cell), and only i's hold."""
        left = jnp.all(task.goal_positions == positions[i], axis=-1)
        face = task.faces[i]
        faced = jnp.where(face >= 0, jnp.asarray(tables.FACE_DIRECTION)[rotation, jnp.maximum(face, 0)], -1)
        meets = (jnp.all(task.goal_positions == cell, axis=-1) & (task.goal_types == task.types[i])
                 & ((task.goal_facing < 0) | (task.goal_facing == faced)))
        return GoalStatus((self.satisfied & ~left) | meets, self.held.at[i].set(jnp.any(meets)))

    @property
    def distance(self) -> jax.Array:
        """Number of unsatisfied goal entries, () int32 (``distance``; over any leading batch axes)."""
        return jnp.sum(~self.satisfied, axis=-1).astype(jnp.int32)


def distance_after_moves(task: TaskArrays, positions: jax.Array, rotations: jax.Array, n_rolls: int) -> jax.Array:
    """``distance`` after every action ``(i, j, k, r)``, (N_i, N_j, 6, R) int32, without applying
    any: the mover's own entry is lost, the entry of the target cell (if any) is met when the
    mover's type and its rolled facing fit it. Meaningful for legal actions (the target cell
    is empty)."""
    meets = _meets(task, positions, rotations)
    direction, cells = moves.all_targets(positions, rotations)  # (N_j, 6), (N_j, 6, 3)
    here = jnp.all(cells[:, :, None, :] == task.goal_positions[None, None, :, :], axis=-1)  # (N_j, 6, G)
    has_entry = jnp.any(here, axis=-1)
    entry = jnp.argmax(here, axis=-1)
    new_facing = facing(task, moves.all_turned(rotations, direction, n_rolls))  # (N_i, N_j, 6, R)
    want = task.goal_facing[entry][None, :, :, None]
    fits = (has_entry[None, :, :, None] & (task.types[:, None, None, None] == task.goal_types[entry][None, :, :, None])
            & ((want < 0) | (new_facing == want)))
    lost = jnp.any(meets, axis=0)[:, None, None, None]
    return (jnp.sum(~jnp.any(meets, axis=1)) + lost - fits).astype(jnp.int32)
