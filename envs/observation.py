"""Observations: the legal-action mask, the paper's per-module matrix of the current and the
target configuration, and per-module features, goal features and adjacency for per-module
networks. Every field is documented in docs/env.md."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from envs import factored, tables
from envs import state as st

#: Columns of ``Observation.matrix``: module position (3), pose 6-vector (6), type id (1), goal
#: entry position (3), one-hot goal facing (6, all zero for "any"), goal entry type id (1).
MATRIX_COLUMNS = 20
ROTATION_CLASSES = 24


@struct.dataclass
class Observation:
    """What a policy sees; N modules, G = N goal entries, A actions, T types (see docs/env.md)."""

    action_mask: jax.Array  # (A,) bool
    positions: jax.Array  # (N, 3) int32, relative to module 0
    poses: jax.Array  # (N, 6) int32
    rotations: jax.Array  # (N,) int32
    types: jax.Array  # (N,) int32
    facing: jax.Array  # (N,) int32, -1 none
    goal_positions: jax.Array  # (G, 3) int32
    goal_types: jax.Array  # (G,) int32
    goal_facing: jax.Array  # (G,) int32, -1 any
    satisfied: jax.Array  # (G,) bool
    adjacency: jax.Array  # (N, N) bool
    matrix: jax.Array  # (N, 20) float32
    module_features: jax.Array  # (N, 3 + 24 + 7 + T + 2) float32
    goal_features: jax.Array  # (G, 3 + 7 + T + 1) float32
    time_left: jax.Array  # () float32, fraction of max_steps left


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
) -> Observation:
    """The observation of configuration ``(positions, rotations)`` of ``task``.

    ``arm_mask`` (A,) bool, optional, is AND-ed into the action mask (moves the arm cannot
    execute); ``None`` keeps the rules' mask. ``actions`` (``envs.factored.ACTION_FORMS``) picks
    how the mask is computed (the same mask either way). Usable on its own to turn expert (state, action)
    pairs into observations.
    """
    n = positions.shape[0]
    legal = factored.action_rules(actions)[0](positions, rotations, task.bounds, n_rolls).reshape(-1)
    if arm_mask is not None:
        legal = legal & arm_mask
    rel = positions - positions[0]
    pose = jnp.asarray(tables.POSES)[rotations]
    face_dir = st.facing(task, rotations)
    goal_ok = st.satisfied(task, positions, rotations)
    adjacency = jnp.sum(jnp.abs(positions[:, None, :] - positions[None, :, :]), axis=-1) == 1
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
    on_goal = jnp.any(
        jnp.all(positions[:, None, :] == task.goal_positions[None, :, :], axis=-1)
        & (task.types[:, None] == task.goal_types[None, :])
        & goal_ok[None, :],
        axis=1,
    )
    module_features = jnp.concatenate(
        [
            rel.astype(jnp.float32) * scale,
            jax.nn.one_hot(rotations, ROTATION_CLASSES, dtype=jnp.float32),
            _one_hot_direction(face_dir),
            jax.nn.one_hot(task.types, n_types, dtype=jnp.float32),
            (jnp.arange(n) == 0)[:, None].astype(jnp.float32),
            on_goal[:, None].astype(jnp.float32),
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
    return Observation(
        action_mask=legal,
        positions=rel,
        poses=pose,
        rotations=rotations,
        types=task.types,
        facing=face_dir,
        goal_positions=task.goal_positions,
        goal_types=task.goal_types,
        goal_facing=task.goal_facing,
        satisfied=goal_ok,
        adjacency=adjacency,
        matrix=matrix,
        module_features=module_features,
        goal_features=goal_features,
        time_left=time_left,
    )
