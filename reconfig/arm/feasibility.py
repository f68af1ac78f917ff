"""Arm-feasibility mask: the moves that the walking arm cannot execute from any single foothold.

A move ``(i, j, k, r)`` is executed by one transfer (``reconfig.arm.handling``): from a foothold
(free face of a module other than ``i``) the tool latches a free face ``d`` of ``i``, pulls the
module out along ``d`` (P1), carries it to P2 one cell off the target along a free direction
``e``, pushes it in and lets go. Here a move is *feasible* when some foothold and some grasp
face reach all six key tool poses (pre-grasp, grasp, P1, P2, dock, post-dock) within the joint
limits by the closed-form IK, with the faces and cells involved free, as the handling requires.
It is a necessary condition of a single transfer: carry paths, link collisions and relays
(put down elsewhere, walk, regrasp) are not considered, so the physics validator and the
handling remain the judges of a whole plan.

Reach is tabulated once in the base frame (``reach_table``); ``feasibility_mask`` evaluates the
mask of one configuration in JAX, shaped like the env's action mask, and ``arm_mask_fn`` wraps
it with the signature ``envs`` takes as its optional extra mask (``with_arm_mask`` puts it on an
env: TOML ``env.arm_mask``). ``ArmAwareModel`` is the search planners' move model restricted to
the moves the mask keeps and not forbidden (moves the handling found it cannot execute).

Relation to the handling (tested on small tasks, ``tests/arm/test_feasibility.py``): the mask is
exact about reach (the roll joints J1 and J5 span two turns, so the base and tool frames' turn
about their z axes does not matter); it is **conservative** in that a move it masks out can
still be executed by relays (put down elsewhere, regrasp); it is **optimistic** in that a
move it keeps can fail: the foothold may not be reachable by walking (the mask takes every free
face as a foothold), and carry paths, IK branches along the lines and link collisions are not
checked. Every move the handling executes in one transfer is kept.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from reconfig.arm import kinematics as kin
from reconfig.arm.constants import LATCH_CLEARANCE, PULL_DISTANCE
from reconfig.arm.geometry import canonical_x
from reconfig.core import lattice, moves
from reconfig.core.successors import MoveModel
from reconfig.core.task import Task

#: Half width of the tabulated window of cell offsets from the foothold module.
WINDOW = int(np.ceil(kin.REACH)) + 2
#: Tool positions along the face normal, from the cell centre: latched, pre-grasp/post-dock.
SHIFTS = (0.5, 0.5 + LATCH_CLEARANCE)
if PULL_DISTANCE != 1.0:
    raise ImportError("feasibility assumes the handling pulls a module out by one cell")


def _base_rotations() -> np.ndarray:
    """For each world direction f, a cube rotation taking base z (+z) to f."""
    return np.stack([lattice.ROTATIONS[int(np.nonzero(lattice.FACE_DIRECTION[:, 4] == f)[0][0])] for f in range(6)])


BASE_ROTATIONS = _base_rotations()
#: ``LOCAL_DIRECTION[f, d]``: world direction d seen in the base frame of a foothold facing f.
LOCAL_DIRECTION = np.array(
    [[lattice.direction_index(BASE_ROTATIONS[f].T @ lattice.FACE_NORMALS[d]) for d in range(6)] for f in range(6)]
)
#: ``ROLLED_DIRECTION[a, r, d]``: direction d after r quarter turns about direction a.
ROLLED_DIRECTION = np.array(
    [[[lattice.direction_index(lattice.roll_matrix(a, r) @ lattice.FACE_NORMALS[d]) for d in range(6)]
      for r in range(4)] for a in range(6)]
)


def _reachable(offset: np.ndarray, d: int, shift: float) -> bool:
    """Whether the tool reaches face direction ``d`` of the cell at ``offset`` from the foothold
    module (foothold on its +z face, base frame = world axes), ``shift`` out from the centre."""
    normal = lattice.FACE_NORMALS[d].astype(np.float64)
    position = offset + shift * normal - np.array([0.0, 0.0, 0.5])
    if np.linalg.norm(position) > kin.REACH + 1e-9:
        return False
    z = -normal
    x = lattice.FACE_NORMALS[canonical_x(d)].astype(np.float64)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, np.cross(z, x), z, position
    return kin.inverse_kinematics(pose).reachable


@functools.lru_cache(maxsize=1)
def reach_table() -> np.ndarray:
    """``T[s, x, y, z, d]`` bool: face ``d`` of the cell at offset (x, y, z) - WINDOW from the
    foothold module is reachable at ``SHIFTS[s]`` (foothold on the module's +z face)."""
    w = WINDOW
    table = np.zeros((len(SHIFTS), 2 * w + 1, 2 * w + 1, 2 * w + 1, 6), dtype=bool)
    for s, shift in enumerate(SHIFTS):
        for x, y, z in np.ndindex(2 * w + 1, 2 * w + 1, 2 * w + 1):
            for d in range(6):
                table[s, x, y, z, d] = _reachable(np.array([x - w, y - w, z - w], dtype=np.float64), d, shift)
    return table


def _occupied(cells, positions, skip=None):
    """``cells`` (..., 3) occupied by a module (other than index ``skip`` (...,) if given)."""
    same = jnp.all(cells[..., None, :] == positions, axis=-1)  # (..., N)
    if skip is not None:
        same = same & (jnp.arange(positions.shape[0]) != skip[..., None])
    return jnp.any(same, axis=-1)


def feasibility_mask(positions, rotations, n_rolls: int = 1) -> jax.Array:
    """(N*N*6*n_rolls,) bool, flat like the env's action mask: True where some foothold reaches
    every key pose of the move. Rule legality is not part of it (AND it with the legal mask)."""
    table = jnp.asarray(reach_table())
    base_rot = jnp.asarray(BASE_ROTATIONS)
    local_dir = jnp.asarray(LOCAL_DIRECTION)
    normals = jnp.asarray(lattice.FACE_NORMALS)
    positions = jnp.asarray(positions)
    rotations = jnp.asarray(rotations)
    n = positions.shape[0]
    w = WINDOW

    def reach(cell, d, s, c_pos, f):
        """Reach of face d of ``cell`` at shift s from footholds (c_pos (F,3), f (F,)): (..., F)."""
        delta = cell[..., None, :] - c_pos  # (..., F, 3)
        local = jnp.einsum("fji,...fj->...fi", base_rot[f], delta) + w
        inside = jnp.all((local >= 0) & (local <= 2 * w), axis=-1)
        local = jnp.clip(local, 0, 2 * w)
        dl = local_dir[f, d[..., None]]
        return inside & table[s, local[..., 0], local[..., 1], local[..., 2], dl]

    # footholds: every (module c, face direction f), F = 6N
    c_index = jnp.repeat(jnp.arange(n), 6)
    f_dir = jnp.tile(jnp.arange(6), n)
    c_pos = positions[c_index]
    f_cell = c_pos + normals[f_dir]  # cell the foothold face looks into
    f_free = ~_occupied(f_cell, positions)  # (F,)

    looks = lambda cell: jnp.all(cell[..., None, :] == f_cell, axis=-1)  # noqa: E731
    zero, one = jnp.int32(0), jnp.int32(1)

    # grasp side, over (i, d, F): pre-grasp, grasp and P1 reached; the foothold is free, not on
    # module i, and does not look into the cell the module is pulled into
    i = jnp.arange(n)[:, None]
    d = jnp.arange(6)[None, :]
    src = jnp.broadcast_to(positions[i], (n, 6, 3))
    dd = jnp.broadcast_to(d, (n, 6))
    pulled = src + normals[dd]
    grasp_side = (
        reach(src, dd, one, c_pos, f_dir) & reach(src, dd, zero, c_pos, f_dir) & reach(pulled, dd, zero, c_pos, f_dir)
        & f_free & (c_index != i[..., None]) & ~looks(pulled)
    )  # (N, 6, F)
    grasp_free = ~_occupied(pulled, positions, jnp.broadcast_to(i, (n, 6)))  # (N, 6)

    # dock side, over (j, k, r, d[, e], F): dock, post-dock and P2 reached; the foothold does
    # not look into the target, the release cell or the approach cell
    r = jnp.arange(n_rolls)[None, None, :, None]
    d4 = jnp.arange(6)[None, None, None, :]
    shape = (n, 6, n_rolls, 6)
    direction, cells = moves.all_targets(positions, rotations)  # (N_j, 6), (N_j, 6, 3)
    axis = jnp.broadcast_to(direction[:, :, None, None], shape)
    target = jnp.broadcast_to(cells[:, :, None, None, :], (*shape, 3))  # (N, 6, R, 6, 3)
    d_after = jnp.asarray(ROLLED_DIRECTION)[axis, jnp.broadcast_to(r, shape), jnp.broadcast_to(d4, shape)]
    dock_side = (
        reach(target, d_after, zero, c_pos, f_dir) & reach(target, d_after, one, c_pos, f_dir)
        & ~looks(target) & ~looks(target + normals[d_after])
    )  # (N, 6, R, 6, F)
    e = jnp.arange(6)
    approach = target[..., None, :] + normals[e]  # (N, 6, R, 6, 6, 3)
    da_e = jnp.broadcast_to(d_after[..., None], shape + (6,))
    p2_side = reach(approach, da_e, zero, c_pos, f_dir) & ~looks(approach)  # (N, 6, R, 6, 6, F)
    e_allowed = e != jnp.asarray(lattice.OPPOSITE_FACE)[d_after[..., None]]  # (N, 6, R, 6, 6)

    # cells that must be free once i has left its cell: depend on i too
    ii = jnp.arange(n)[:, None, None, None, None, None]
    release_free = ~_occupied(target + normals[d_after], positions, jnp.arange(n)[:, None, None, None, None])
    approach_free = ~_occupied(approach, positions, ii)  # (N_i, N, 6, R, 6, 6)

    both = (
        grasp_side[:, None, None, None, :, None, :]
        & dock_side[None, :, :, :, :, None, :]
        & p2_side[None]
    )  # (N_i, N_j, 6, R, 6_d, 6_e, F)
    ok = jnp.any(both, axis=-1) & approach_free & e_allowed[None]
    per_grasp = jnp.any(ok, axis=-1) & release_free & grasp_free[:, None, None, None, :]
    return jnp.any(per_grasp, axis=-1).reshape(-1)


def arm_mask_fn(roll_actions: bool = False):
    """The mask as ``envs``' optional ``arm_mask_fn(task, positions, rotations) -> (A,) bool``."""
    n_rolls = lattice.n_rolls(roll_actions)

    def fn(task, positions, rotations):
        return feasibility_mask(positions, rotations, n_rolls)

    return fn


def with_arm_mask(env, on: bool = True):
    """``env`` with the feasibility mask AND-ed into its action mask (unchanged if not ``on``)."""
    return env.replace(arm_mask_fn=arm_mask_fn(env.roll_actions)) if on else env


_MASK = jax.jit(feasibility_mask, static_argnums=2)
#: ``_FACE_TOWARD[q][d]``: the body face that points along world direction ``d`` under rotation ``q``.
_FACE_TOWARD = lattice.BODY_FACE.tolist()


class ArmAwareModel(MoveModel):
    """The search planners' move model with only arm-feasible moves: a successor is kept when
    ``feasibility_mask`` keeps one of its actions (anchor and roll are tried in order) and the
    step from the state's identity to the successor's is not in ``forbidden``, a set that may
    grow while a search runs (``handling.execute_plan`` adds the moves the handling could not
    execute): ``(key, child key)`` forbids one move, ``(key, element)`` every move of the module
    with that identity code from that state."""

    def __init__(self, task: Task, forbidden: set | frozenset = frozenset()):
        super().__init__(task)
        self.forbidden = forbidden
        self._masks: dict[tuple, np.ndarray] = {}

    def arm_mask(self, cells, rotations) -> np.ndarray:
        """The feasibility mask of a state, (N, N, 6, R) bool, cached per state."""
        state = (cells, rotations)
        mask = self._masks.get(state)
        if mask is None:
            mask = np.asarray(_MASK(self.positions(cells), np.asarray(rotations), self.n_rolls))
            mask = self._masks[state] = mask.reshape(self.n, self.n, 6, self.n_rolls)
        return mask

    def successors(self, cells, rotations, wanted=None):
        """As ``MoveModel.successors`` (``wanted`` as in ``moves``), restricted to arm-feasible,
        not forbidden moves."""
        mask = self.arm_mask(cells, rotations)
        key = self.key(cells, rotations) if self.forbidden else None
        for i, t, anchors in self.moves(cells, wanted):
            if key is not None and (key, self.element(i, cells[i], rotations[i])) in self.forbidden:
                continue
            seen = set()
            for j, d in anchors:
                k = _FACE_TOWARD[rotations[j]][d]
                for r in range(self.n_rolls):
                    if not mask[i, j, k, r]:
                        continue
                    new_cells, new_rots = self.apply(cells, rotations, (i, j, k, r))
                    facing = self.facing(i, new_rots[i])
                    if facing in seen:
                        continue
                    seen.add(facing)
                    if key is not None and (key, self.key(new_cells, new_rots)) in self.forbidden:
                        continue
                    yield (i, j, k, r), t, new_rots[i]
