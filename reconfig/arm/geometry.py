"""Frames of the walking arm: foothold and latch poses on faces of the surface map, module
poses on the lattice, and changes between world and arm-base coordinates."""

from __future__ import annotations

import numpy as np

from reconfig.arm import kinematics as kin
from reconfig.arm import surface
from reconfig.core import lattice


def unit(d: int) -> np.ndarray:
    return lattice.FACE_NORMALS[d].astype(np.float64)


def canonical_x(direction: int) -> int:
    """World direction of the base frame x axis at a face with outward normal ``direction``:
    the first of +x, +y, +z perpendicular to it."""
    return next(d for d in (0, 1, 4) if lattice.FACE_NORMALS[d] @ lattice.FACE_NORMALS[direction] == 0)


def frame(origin, z, x) -> np.ndarray:
    """Homogeneous transform with the given origin and z and x axes (world)."""
    z, x = np.asarray(z, dtype=np.float64), np.asarray(x, dtype=np.float64)
    out = np.eye(4)
    out[:3, 0], out[:3, 1], out[:3, 2], out[:3, 3] = x, np.cross(z, x), z, origin
    return out


def foothold_frame(surf: surface.SurfaceMap, face: int) -> np.ndarray:
    """World base frame of the arm latched to ``face``: origin at its centre, z its normal."""
    d = surf.direction[face]
    return frame(surf.centre[face], unit(d), unit(canonical_x(d)))


def latch_pose(surf: surface.SurfaceMap, face: int, lift: float = 0.0) -> np.ndarray:
    """World tool pose that latches onto ``face`` (``lift`` off it along its normal): the
    tool frame of an arm end whose base frame would be ``foothold_frame``, turned about x."""
    f = foothold_frame(surf, face) @ kin.rot_x_pi()
    f[:3, 3] += lift * unit(surf.direction[face])
    return f


def module_pose(cell, rotation: int) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = lattice.ROTATIONS[rotation]
    out[:3, 3] = cell
    return out


def swap_ends(q: np.ndarray) -> np.ndarray:
    """Joint angles seen from the other end of the symmetric arm (base and tool swapped)."""
    return np.asarray(q, dtype=np.float64)[::-1].copy()


def shifted(pose: np.ndarray, offset: np.ndarray) -> np.ndarray:
    out = pose.copy()
    out[:3, 3] += offset
    return out


def to_local(arm_frame: np.ndarray, world_pose: np.ndarray) -> np.ndarray:
    return np.linalg.solve(arm_frame, world_pose)
