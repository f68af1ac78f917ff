"""Observations: the legal-action mask, the paper's per-module matrix of the current and the
target configuration, and per-module features, goal features and adjacency for per-module
networks. Every field is documented in docs/env.md."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from envs import factored, tables
from envs import state as st
from reconfig.core import moves

#: Columns of ``Observation.matrix``: module position (3), pose 6-vector (6), type id (1), goal
#: entry position (3), one-hot goal facing (6, all zero for "any"), goal entry type id (1).
MATRIX_COLUMNS = 20
ROTATION_CLASSES = 24


@struct.dataclass
class Features:
    """The fields every observation has; N modules, G = N goal entries, T types (docs/env.md)."""

    positions: jax.Array  # (N, 3) int32, relative to module 0
    poses: jax.Array  # (N, 6) int32
    rotations: jax.Array  # (N,) int32
    types: jax.Array  # (N,) int32
    facing: jax.Array  # (N,) int32, -1 none
    goal_positions: jax.Array  # (G, 3) int32
    goal_types: jax.Array  # (G,) int32
    goal_facing: jax.Array  # (G,) int32, -1 any
    satisfied: jax.Array  # (G,) bool
    matrix: jax.Array  # (N, 20) float32
    module_features: jax.Array  # (N, 3 + 24 + 7 + T + 2) float32
    goal_features: jax.Array  # (G, 3 + 7 + T + 1) float32
    time_left: jax.Array  # () float32, fraction of max_steps left


@struct.dataclass
class Observation(Features):
    """What a policy sees (the dense form, and any env with an arm mask): ``Features`` plus the
    flat legal-action mask (A,) and the (N, N) face adjacency."""

    action_mask: jax.Array  # (A,) bool
    adjacency: jax.Array  # (N, N) bool

    def any_legal(self) -> jax.Array:
        """Whether some action is legal, over any leading batch axes."""
        return jnp.any(self.action_mask, axis=-1)

    def allows(self, actions: jax.Array) -> jax.Array:
        """Whether each flat action (one per observation of the batch) is legal (False outside
        ``[0, A)``)."""
        a = jnp.asarray(actions, jnp.int32)
        size = self.action_mask.shape[-1]
        hit = jnp.take_along_axis(self.action_mask, jnp.clip(a, 0, size - 1)[..., None], axis=-1)[..., 0]
        return hit & (a >= 0) & (a < size)

    def dense(self) -> Observation:
        """This observation (already dense)."""
        return self


@struct.dataclass
class FactoredObservation(Features):
    """The observation of an ``actions = "factored"`` env, O(N) per state: ``Features`` plus the
    legal moves as ``envs.factored.MoveWords`` (3N bytes) and each module's face neighbours
    (N, 6) int32, -1 none. ``action_mask`` and ``adjacency`` are composed from them on demand
    (the same arrays as ``Observation``'s; O(N^2), transient under jit); ``target_mask(i)`` is
    one module's row in O(N). Leading batch axes are allowed everywhere."""

    moves: factored.MoveWords
    neighbours: jax.Array  # (N, 6) int32
    n_rolls: int = struct.field(pytree_node=False, default=1)

    def _per_state(self, fn, *args):
        """``fn(obs, *args)`` on each unbatched observation, over the leading batch axes."""
        lead = self.rotations.shape[:-1]
        if not lead:
            return fn(self, *args)
        flat = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[len(lead):]), (self, *args))
        out = jax.vmap(fn)(*flat)
        return out.reshape(lead + out.shape[1:])

    @property
    def action_mask(self) -> jax.Array:
        """(..., A) bool: the flat mask, composed (``envs.factored.words_legal_mask``)."""
        return self._per_state(
            lambda o: factored.words_legal_mask(o.moves, o.positions, o.rotations, o.n_rolls).reshape(-1))

    @property
    def adjacency(self) -> jax.Array:
        """(..., N, N) bool: face adjacency, from ``neighbours``."""
        n = self.rotations.shape[-1]
        return jnp.any(self.neighbours[..., :, None, :] == jnp.arange(n)[:, None], axis=-1)

    def target_mask(self, i) -> jax.Array:
        """(..., N, 6) bool: module ``i``'s legal targets (all False if it cannot move)."""
        i = jnp.broadcast_to(jnp.asarray(i, jnp.int32), self.rotations.shape[:-1])
        return self._per_state(lambda o, m: factored.words_target_mask(o.moves, o.positions, o.rotations, m), i)

    def any_legal(self) -> jax.Array:
        """Whether some action is legal, over any leading batch axes."""
        return jnp.any(self.moves.module, axis=-1)

    def allows(self, actions: jax.Array) -> jax.Array:
        """Whether each flat action (one per observation of the batch) is legal, O(N) each."""
        def one(o, a):
            n = o.rotations.shape[0]
            i, j, k, _r, in_range = moves.decode(a, n, o.n_rolls)
            return in_range & factored.words_allow(o.moves, o.positions, o.rotations, i, j, k)

        return self._per_state(one, jnp.asarray(actions, jnp.int32))

    def dense(self) -> Observation:
        """The same state as an ``Observation`` (flat mask and adjacency composed; O(N^2)), for
        code that reads the dense fields, such as the library adapters."""
        shared = {f.name: getattr(self, f.name) for f in dataclasses.fields(Features)}
        return Observation(**shared, action_mask=self.action_mask, adjacency=self.adjacency)


def _one_hot_direction(direction: jax.Array) -> jax.Array:
    """(…, 7): one-hot over the six directions, last column set for "none" (-1)."""
    return jax.nn.one_hot(jnp.where(direction < 0, 6, direction), 7, dtype=jnp.float32)


def observe(
    task: st.TaskArrays,
    positions: jax.Array,
    rotations: jax.Array,
    *,
    n_types: int,
    n_rolls: int,
    steps: jax.Array | int = 0,
    max_steps: jax.Array | int = 1,
    arm_mask: jax.Array | None = None,
    actions: str = "dense",
    neighbourhood: factored.Neighbourhood | None = None,
    goals: st.GoalStatus | None = None,
) -> Observation | FactoredObservation:
    """The observation of configuration ``(positions, rotations)`` of ``task``.

    ``arm_mask`` (A,) bool, optional, is AND-ed into the action mask (moves the arm cannot
    execute); ``None`` keeps the rules' mask. ``actions`` (``envs.factored.ACTION_FORMS``) picks
    how the mask is computed (the same mask either way): ``"factored"`` without an arm mask gives
    a ``FactoredObservation`` (O(N) per state; its ``action_mask`` is composed on demand), any
    other an ``Observation``; ``neighbourhood``, the configuration's ``envs.factored.Neighbourhood``
    where the caller keeps it, spares that form its cell look-ups, and ``goals``, the
    configuration's ``envs.state.GoalStatus`` where the caller keeps it, every form its
    module-by-entry comparisons. Usable on its own to turn expert (state, action) pairs into
    observations.
    """
    n = positions.shape[0]
    rel = positions - positions[0]
    pose = jnp.asarray(tables.POSES)[rotations]
    face_dir = st.facing(task, rotations)
    goals = st.GoalStatus.of(task, positions, rotations) if goals is None else goals
    goal_ok = goals.satisfied
    scale = 1.0 / jnp.maximum(task.bounds, 1).astype(jnp.float32)
    goal_facing_hot = jax.nn.one_hot(task.goal_facing, 6, dtype=jnp.float32)  # -1 gives zeros
    matrix = jnp.concatenate(
        [
            rel.astype(jnp.float32),
            pose.astype(jnp.float32),
            task.types[:, None].astype(jnp.float32),
            task.goal_positions.astype(jnp.float32),
            goal_facing_hot,
            task.goal_types[:, None].astype(jnp.float32),
        ],
        axis=1,
    )
    module_features = jnp.concatenate(
        [
            rel.astype(jnp.float32) * scale,
            jax.nn.one_hot(rotations, ROTATION_CLASSES, dtype=jnp.float32),
            _one_hot_direction(face_dir),
            jax.nn.one_hot(task.types, n_types, dtype=jnp.float32),
            (jnp.arange(n) == 0)[:, None].astype(jnp.float32),
            goals.held[:, None].astype(jnp.float32),
        ],
        axis=1,
    )
    goal_features = jnp.concatenate(
        [
            task.goal_positions.astype(jnp.float32) * scale,
            _one_hot_direction(task.goal_facing),
            jax.nn.one_hot(task.goal_types, n_types, dtype=jnp.float32),
            goal_ok[:, None].astype(jnp.float32),
        ],
        axis=1,
    )
    time_left = 1.0 - jnp.asarray(steps, jnp.float32) / jnp.maximum(jnp.asarray(max_steps, jnp.float32), 1.0)
    shared = dict(
        positions=rel,
        poses=pose,
        rotations=rotations,
        types=task.types,
        facing=face_dir,
        goal_positions=task.goal_positions,
        goal_types=task.goal_types,
        goal_facing=task.goal_facing,
        satisfied=goal_ok,
        matrix=matrix,
        module_features=module_features,
        goal_features=goal_features,
        time_left=time_left,
    )
    if actions == "factored" and arm_mask is None:
        p = factored.parts(positions, rotations, task.bounds, neighbourhood)
        return FactoredObservation(**shared, moves=factored.move_words(p), neighbours=p.neighbours, n_rolls=n_rolls)
    legal = factored.action_rules(actions)[0](positions, rotations, task.bounds, n_rolls).reshape(-1)
    if arm_mask is not None:
        legal = legal & arm_mask
    adjacency = jnp.sum(jnp.abs(positions[:, None, :] - positions[None, :, :]), axis=-1) == 1
    return Observation(**shared, action_mask=legal, adjacency=adjacency)
