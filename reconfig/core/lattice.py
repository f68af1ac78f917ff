"""Cube lattice conventions of DESIGN.md: face normals, the 24 rotations, pose 6-vectors, rolls.

Rotations are integer 3x3 matrices (body to world). Code refers to them by their index in
``ROTATIONS`` (identity is index 0); files use the DESIGN pose 6-vector ``pose[d] = l`` where
``R @ n[l] = n[d]``.
"""

from __future__ import annotations

import itertools

import numpy as np

#: Outward normals of faces 0..5 (+x, +y, -x, -y, +z, -z), also the six world directions.
FACE_NORMALS = np.array(
    [[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.int64
)
FACE_NAMES = ("+x", "+y", "-x", "-y", "+z", "-z")
#: Index of the opposite face: 0<->2, 1<->3, 4<->5.
OPPOSITE_FACE = np.array([2, 3, 0, 1, 5, 4], dtype=np.int64)
IDENTITY_POSE = (0, 1, 2, 3, 4, 5)


def _all_rotations() -> np.ndarray:
    mats = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            m = np.zeros((3, 3), dtype=np.int64)
            for row, (col, s) in enumerate(zip(perm, signs)):
                m[row, col] = s
            if round(np.linalg.det(m)) == 1:
                mats.append(m)
    mats.sort(key=lambda m: (not np.array_equal(m, np.eye(3, dtype=np.int64)), m.tobytes()))
    return np.stack(mats)


#: The 24 proper rotations of the cube, shape (24, 3, 3); ``ROTATIONS[0]`` is the identity.
ROTATIONS = _all_rotations()
_ROTATION_INDEX = {m.tobytes(): idx for idx, m in enumerate(ROTATIONS)}


def direction_index(vector) -> int:
    """Index 0..5 of a unit lattice vector (one of ``FACE_NORMALS``)."""
    v = np.asarray(vector, dtype=np.int64)
    for d, n in enumerate(FACE_NORMALS):
        if np.array_equal(n, v):
            return d
    raise ValueError(f"{v.tolist()} is not a unit lattice direction")


def rotation_index(matrix) -> int:
    """Index in ``ROTATIONS`` of a proper cube rotation matrix."""
    m = np.asarray(np.rint(matrix), dtype=np.int64)
    try:
        return _ROTATION_INDEX[m.tobytes()]
    except KeyError:
        raise ValueError(f"{m.tolist()} is not a proper rotation of the cube") from None


def pose_to_rotation(pose) -> np.ndarray:
    """Rotation matrix of a DESIGN pose 6-vector; ValueError if it is not a proper rotation."""
    p = [int(x) for x in pose]
    if len(p) != 6 or sorted(p) != list(range(6)):
        raise ValueError(f"pose {p} is not a permutation of 0..5")
    m = sum(np.outer(FACE_NORMALS[d], FACE_NORMALS[p[d]]) for d in range(6)) // 2
    rotation_index(m)  # raises for reflections and inconsistent permutations
    if not all(np.array_equal(m @ FACE_NORMALS[p[d]], FACE_NORMALS[d]) for d in range(6)):
        raise ValueError(f"pose {p} is not a proper rotation of the cube")
    return m


def rotation_to_pose(matrix) -> tuple[int, ...]:
    """DESIGN pose 6-vector of a rotation matrix: for each world direction, the body face there."""
    m = np.asarray(matrix, dtype=np.int64)
    return tuple(direction_index(m.T @ FACE_NORMALS[d]) for d in range(6))


def roll_matrix(direction: int, quarter_turns: int) -> np.ndarray:
    """Rotation by ``quarter_turns * 90`` degrees about world direction ``direction`` (right hand)."""
    a = FACE_NORMALS[direction]
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]], dtype=np.int64)
    quarter = np.eye(3, dtype=np.int64) + k + k @ k  # Rodrigues with sin = 1, cos = 0
    return np.linalg.matrix_power(quarter, quarter_turns % 4)


#: ``POSES[q]`` is the pose 6-vector of ``ROTATIONS[q]``, shape (24, 6).
POSES = np.array([rotation_to_pose(m) for m in ROTATIONS], dtype=np.int64)
#: ``FACE_DIRECTION[q, l]``: world direction that body face ``l`` points along under rotation q.
FACE_DIRECTION = np.array(
    [[direction_index(m @ n) for n in FACE_NORMALS] for m in ROTATIONS], dtype=np.int64
)
#: ``ROLL[d, r, q]``: index of ``roll_matrix(d, r) @ ROTATIONS[q]``, shape (6, 4, 24).
ROLL = np.array(
    [
        [[rotation_index(roll_matrix(d, r) @ m) for m in ROTATIONS] for r in range(4)]
        for d in range(6)
    ],
    dtype=np.int64,
)

#: ``BODY_FACE[q, d]``: body face of a module with rotation q that points along world direction d.
BODY_FACE = np.argsort(FACE_DIRECTION, axis=1)


def n_rolls(roll_actions: bool) -> int:
    """Size R of the roll axis of the action array: the 4 quarter turns of ``ROLL`` with roll
    actions, else 1 (the only place this is decided)."""
    return ROLL.shape[1] if roll_actions else 1


def neighbours(cell) -> np.ndarray:
    """The six face-adjacent cells of a lattice cell, in face order, shape (6, 3)."""
    return np.asarray(cell, dtype=np.int64)[None, :] + FACE_NORMALS
