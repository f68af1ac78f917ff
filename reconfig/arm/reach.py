"""Where the arm's tool reaches, tabulated once, and the arm-feasibility test of single moves in
NumPy (``StateReach``), without JAX: what the handling asks before planning a transfer and what
arm-aware searches ask of the moves they push. ``reconfig.arm.feasibility`` builds the JAX mask
of a whole configuration from the same tables (equal at every action, tested)."""

from __future__ import annotations

import functools

import numpy as np

from reconfig.arm import kinematics as kin
from reconfig.arm.constants import LATCH_CLEARANCE, PULL_DISTANCE
from reconfig.arm.geometry import canonical_x
from reconfig.core import lattice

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


@functools.lru_cache(maxsize=1)
def reach_table() -> np.ndarray:
    """``T[s, x, y, z, d]`` bool: face ``d`` of the cell at offset (x, y, z) - WINDOW from the
    foothold module is reachable at ``SHIFTS[s]`` (foothold on the module's +z face): the tool,
    docking onto the face (z against its normal, x along ``canonical_x``), is within reach and
    has a valid branch of the closed-form IK."""
    w = WINDOW
    offsets = np.stack(np.meshgrid(*[np.arange(-w, w + 1)] * 3, indexing="ij"), axis=-1).astype(np.float64)
    table = np.zeros((len(SHIFTS), 2 * w + 1, 2 * w + 1, 2 * w + 1, 6), dtype=bool)
    for d in range(6):
        normal = lattice.FACE_NORMALS[d].astype(np.float64)
        x = lattice.FACE_NORMALS[canonical_x(d)].astype(np.float64)
        rotation = np.stack([x, np.cross(-normal, x), -normal], axis=1)
        for s, shift in enumerate(SHIFTS):
            position = offsets + shift * normal - np.array([0.0, 0.0, 0.5])
            near = np.linalg.norm(position, axis=-1) <= kin.REACH + 1e-9
            poses = np.tile(np.eye(4), (int(near.sum()), 1, 1))
            poses[:, :3, :3], poses[:, :3, 3] = rotation, position[near]
            table[s, ..., d][near] = kin.inverse_kinematics_batch(poses)[2] == 0
    return table


@functools.lru_cache(maxsize=1)
def world_reach_table() -> np.ndarray:
    """``W[f, s, x, y, z, d]`` bool: ``reach_table`` for a foothold on a face looking along world
    direction ``f``, indexed by the world offset (x, y, z) - WINDOW and world face direction d."""
    table = reach_table()
    w = WINDOW
    offsets = np.stack(np.meshgrid(*[np.arange(-w, w + 1)] * 3, indexing="ij"), axis=-1)  # (X, Y, Z, 3)
    out = np.zeros((6, *table.shape), dtype=bool)
    for f in range(6):
        local = offsets @ BASE_ROTATIONS[f] + w  # the window is a cube: R^T keeps it
        for d in range(6):
            out[f, ..., d] = table[:, local[..., 0], local[..., 1], local[..., 2], LOCAL_DIRECTION[f, d]]
    return out


@functools.lru_cache(maxsize=1)
def _flat_reach_table() -> tuple[np.ndarray, np.ndarray]:
    """``world_reach_table`` padded by 2 offsets (False there), flat, and its strides: every
    cell ``StateReach`` asks about lies within 1 of a move's source or target, and only
    footholds within WINDOW + 1 of that cell are asked."""
    table = np.pad(world_reach_table(), [(0, 0), (0, 0), (2, 2), (2, 2), (2, 2), (0, 0)])
    return table.reshape(-1), np.array(table.strides, dtype=np.int64) // table.itemsize


_FACE_DIRECTION = lattice.FACE_DIRECTION.tolist()
_NORMALS = lattice.FACE_NORMALS
_DIRECTIONS = np.arange(6)
_GRASP_SHIFTS = np.array([1, 0, 0])[:, None]  # pre-grasp and grasp at the source, P1 pulled out
_DOCK_SHIFTS = np.array([0, 1])[:, None]  # dock and post-dock at the target


class StateReach:
    """``feasibility_mask`` of one configuration, one move at a time, in NumPy (equal to the JAX
    mask at every action, tested): the free footholds are found once, the grasp side of each
    module and the dock side of each target as first asked for."""

    def __init__(self, positions, rotations):
        self.positions = np.asarray(positions, dtype=np.int64).reshape(-1, 3)
        self.rotations = [int(q) for q in rotations]
        n = len(self.positions)
        self.occupant = {tuple(c): m for m, c in enumerate(self.positions.tolist())}
        c_index, f_dir = np.repeat(np.arange(n), 6), np.tile(_DIRECTIONS, n)
        f_cell = self.positions[c_index] + _NORMALS[f_dir]
        free = np.array([tuple(c) not in self.occupant for c in f_cell.tolist()], dtype=bool)
        self.c_index, self.f_dir, self.f_cell = c_index[free], f_dir[free], f_cell[free]
        self.c_pos = self.positions[self.c_index]
        self._table, strides = _flat_reach_table()
        self._strides, self._shift_stride = strides[2:5], int(strides[1])
        self._base = self.f_dir * strides[0] - self.c_pos @ self._strides + (WINDOW + 2) * int(self._strides.sum())
        self._grasp: dict[int, tuple] = {}
        self._dock: dict[tuple, tuple] = {}

    def _near(self, cell) -> np.ndarray:
        """(F,): footholds whose module lies within WINDOW + 1 of ``cell`` (each axis)."""
        return np.abs(self.c_pos - cell).max(axis=1) <= WINDOW + 1

    def _reach(self, cells, d, s, near) -> np.ndarray:
        """(..., F): face ``d`` (...) of ``cells`` (..., 3), each within 1 of the cell that
        ``near`` was found for, reached at ``SHIFTS[s]`` (s (...) or an int) from each foothold."""
        index = self._base + ((cells @ self._strides) + d + np.asarray(s) * self._shift_stride)[..., None]
        return near & self._table[np.where(near, index, 0)]

    def _looks(self, cells) -> np.ndarray:
        """(..., F): the foothold face looks into the cell."""
        return np.all(cells[..., None, :] == self.f_cell, axis=-1)

    def _free(self, cells, mover: int) -> np.ndarray:
        """(K,): the cells (K, 3) are empty once ``mover`` has left its cell."""
        return np.array([self.occupant.get(c, mover) == mover for c in map(tuple, cells.tolist())], dtype=bool)

    def _grasp_side(self, i: int):
        """(6_d, F): pre-grasp, grasp and P1 of grasp direction d reached from a foothold not on
        module i and not looking into the pull-out cell; (6_d,): the pull-out cell is free."""
        side = self._grasp.get(i)
        if side is None:
            src = self.positions[i]
            pulled = src + _NORMALS
            cells = np.stack([np.broadcast_to(src, (6, 3)), np.broadcast_to(src, (6, 3)), pulled])  # (3, 6, 3)
            reach = self._reach(cells, _DIRECTIONS, _GRASP_SHIFTS, self._near(src)).all(axis=0)
            reach &= (self.c_index != i) & ~self._looks(pulled)
            side = self._grasp[i] = (reach, self._free(pulled, -1))
        return side

    def _dock_side(self, target: tuple, axis: int, r: int):
        """For the grasp direction d (rolled to ``d_after``) and approach direction e: (6_d, 6_e,
        F) dock, post-dock and P2 reached from a foothold looking into none of the target, release
        and approach cells; (6_d, 6_e) e allowed; the release (6_d, 3) and approach (6_e, 3) cells."""
        side = self._dock.get((target, axis, r))
        if side is None:
            t = np.array(target, dtype=np.int64)
            d_after = ROLLED_DIRECTION[axis, r]  # (6,): grasp direction d after the roll
            approach = t + _NORMALS  # (6_e, 3)
            near = self._near(t)
            at = self._reach(t, d_after, _DOCK_SHIFTS, near)  # (2, 6_d, F)
            off = self._reach(approach, d_after[:, None], 0, near)  # (6_d, 6_e, F)
            release = t + _NORMALS[d_after]
            dock = at.all(axis=0) & ~self._looks(t)[None] & ~self._looks(release)  # (6_d, F)
            p2 = off & ~self._looks(approach)[None]  # (6_d, 6_e, F)
            e_allowed = _DIRECTIONS[None, :] != lattice.OPPOSITE_FACE[d_after][:, None]
            side = self._dock[(target, axis, r)] = (dock[:, None, :] & p2, e_allowed, release, approach)
        return side

    def feasible(self, action) -> bool:
        """``feasibility_mask`` at action ``(i, j, k, r)`` of this configuration."""
        i, j, k, r = (int(x) for x in action)
        axis = _FACE_DIRECTION[self.rotations[j]][k]
        target = tuple(int(x) for x in self.positions[j] + _NORMALS[axis])
        grasp, grasp_free = self._grasp_side(i)
        if not grasp_free.any():
            return False
        dock, e_allowed, release, approach = self._dock_side(target, axis, r)
        ok = np.any(grasp[:, None, :] & dock, axis=-1) & e_allowed & self._free(approach, i)[None]
        return bool(np.any(np.any(ok, axis=-1) & self._free(release, i) & grasp_free))
