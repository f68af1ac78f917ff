"""Constant lookup tables of the JAX environment, derived from ``reconfig.core.lattice``.

Neighbourhood bits: a cell's surroundings within lattice (L1) distance 2 are the 24 offsets with
``|o|_1`` in {1, 2}; bit ``b`` of a neighbourhood word stands for ``NEIGHBOURHOOD[b]``, and the first
six bits are the face directions in DESIGN order. Offsets with every coordinate in [-2, 2] are
encoded as ``(dx + 2) * 25 + (dy + 2) * 5 + (dz + 2)``.
"""

from __future__ import annotations

import itertools

import numpy as np

from reconfig.core import lattice

NORMALS = lattice.FACE_NORMALS.astype(np.int32)
FACE_DIRECTION = lattice.FACE_DIRECTION.astype(np.int32)  # (24, 6): world direction of body face
OPPOSITE = lattice.OPPOSITE_FACE.astype(np.int32)
ROLL = lattice.ROLL.astype(np.int32)  # (6, 4, 24)
POSES = lattice.POSES.astype(np.int32)  # (24, 6)
BODY_FACE = lattice.BODY_FACE.astype(np.int32)  # (24, 6): body face along world direction

NEIGHBOURHOOD = np.array(
    list(NORMALS)
    + sorted(
        {tuple(a + b) for a, b in itertools.product(NORMALS, NORMALS) if np.abs(a + b).sum() == 2}
    ),
    dtype=np.int32,
)
assert NEIGHBOURHOOD.shape == (24, 3)
CODE_CENTRE = 62  # code of offset (0, 0, 0)


def _offset_of_code(code: int) -> np.ndarray:
    return np.array([code // 25 - 2, (code // 5) % 5 - 2, code % 5 - 2], dtype=np.int32)


def _offset_table() -> np.ndarray:
    """``OFFSET_BITS[code]``: bits 0..23 the neighbourhood bit of the offset (0 if it is farther
    than 2 or zero); bits 24..29 the world directions d for which the offset is face-adjacent to
    the cell ``n[d]`` (so a module there is next to the target across direction d)."""
    index = {tuple(o): b for b, o in enumerate(NEIGHBOURHOOD)}
    table = np.zeros(125, dtype=np.int64)
    for code in range(125):
        o = _offset_of_code(code)
        word = 0
        if tuple(o) in index:
            word |= 1 << index[tuple(o)]
        for d, n in enumerate(NORMALS):
            if np.abs(o - n).sum() == 1:
                word |= 1 << (24 + d)
        table[code] = word
    return table.astype(np.int32)


OFFSET_BITS = _offset_table()
NEIGHBOURHOOD_MASK = (1 << 24) - 1
FACE_MASK = 63
#: ``FREE_MASK[d]``: neighbourhood bits of the five cells next to ``n[d]`` other than the origin.
FREE_MASK = np.array(
    [
        sum(1 << b for b, o in enumerate(NEIGHBOURHOOD) if np.abs(o - n).sum() == 1)
        for n in NORMALS
    ],
    dtype=np.int32,
)
assert all(bin(int(m)).count("1") == 5 for m in FREE_MASK)
