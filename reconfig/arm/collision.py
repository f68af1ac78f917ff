"""Collision tests of the arm against the structure, and the free-arm and straight-line moves
that respect them: the carried module, sampled every ``CARRY_STEP`` of joint travel, never
overlaps a module of the structure (separating-axis test, touching is fine); the links L2..L4,
capsules of radius ``ARM_RADIUS`` as in the physics model, never enter the structure deeper
than ``PENETRATION_TOL``. A free-arm joint move that would hit goes by way of the arm standing
straight up from its base."""

from __future__ import annotations

import numpy as np

from reconfig.arm import kinematics as kin
from reconfig.arm import trajectory as traj
from reconfig.arm.constants import ARM_RADIUS, CARRY_STEP, CONTACT_TOLERANCE, PENETRATION_TOL


class HandlingError(ValueError):
    """The arm cannot execute a move; the message is the reason reported for it."""


def module_hits(poses: np.ndarray, cells: np.ndarray) -> bool:
    """Whether a unit cube at any of ``poses`` (S, 4, 4) overlaps any unit cube at ``cells``
    (K, 3) deeper than ``CONTACT_TOLERANCE`` (separating-axis test on the 15 axes)."""
    poses = np.asarray(poses, dtype=np.float64)
    if len(cells) == 0 or len(poses) == 0:
        return False
    rot = poses[:, :3, :3]
    delta = np.asarray(cells, dtype=np.float64)[None] - poses[:, None, :3, 3]  # (S, K, 3)
    near = np.max(np.abs(delta), axis=2) < 1.0 + np.sqrt(3) / 2
    if not near.any():
        return False
    world = np.broadcast_to(np.eye(3), rot.shape)
    body = np.swapaxes(rot, 1, 2)  # rows: the cube's axes in the world
    crosses = np.cross(world[:, :, None, :], body[:, None, :, :]).reshape(-1, 9, 3)
    axes = np.concatenate([world, body, crosses], axis=1)  # (S, 15, 3)
    norms = np.linalg.norm(axes, axis=2, keepdims=True)
    axes = np.where(norms > 1e-9, axes / np.maximum(norms, 1e-12), [1.0, 0.0, 0.0])  # parallel pairs: repeat x
    radii = 0.5 * (np.abs(axes).sum(2) + np.abs(axes @ rot).sum(2))  # (S, 15)
    proj = np.abs(np.einsum("skd,sad->ska", delta, axes))  # (S, K, 15)
    overlap = np.all(proj < radii[:, None, :] - CONTACT_TOLERANCE, axis=2) & near
    return bool(overlap.any())


def arm_hits(base: np.ndarray, q: np.ndarray, cells: np.ndarray, spacing: float = 0.05) -> bool:
    """Whether links L2..L4 (capsules of radius ``ARM_RADIUS`` spanning each link, as in the
    physics model) enter any unit cube at ``cells`` deeper than ``PENETRATION_TOL`` at any of
    the joint configurations ``q`` (S, 5) of an arm based at ``base``; points every ``spacing``."""
    if len(cells) == 0 or len(q) == 0:
        return False
    joints = kin.joint_positions(np.atleast_2d(q)) @ base[:3, :3].T + base[:3, 3]  # (S, 5, 3)
    points = []
    for k in (1, 2, 3):
        a, b = joints[:, k], joints[:, k + 1]
        length = float(kin.LINKS[k])
        u = (ARM_RADIUS + np.linspace(0.0, 1.0, int(np.ceil(length / spacing)) + 1) * (length - 2 * ARM_RADIUS)) / length
        points.append(a[:, None] + u[None, :, None] * (b - a)[:, None])
    points = np.concatenate(points, axis=1).reshape(-1, 3)
    cells = np.asarray(cells, dtype=np.float64)
    for chunk in range(0, len(points), 4096):
        gap = np.maximum(np.abs(points[chunk:chunk + 4096, None] - cells[None]) - 0.5, 0.0)
        if np.any(np.linalg.norm(gap, axis=2) < ARM_RADIUS - PENETRATION_TOL):
            return True
    return False


def interpolate(q0, q1) -> np.ndarray:
    q0, q1 = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
    n = max(2, int(np.ceil(np.max(np.abs(q1 - q0)) / CARRY_STEP)) + 1)
    return q0 + np.linspace(0.0, 1.0, n)[:, None] * (q1 - q0)


def carry_clear(base: np.ndarray, grip: np.ndarray, q0, q1, cells: np.ndarray) -> bool:
    qs = interpolate(q0, q1)
    return not module_hits(base @ kin.forward_kinematics(qs) @ grip, cells) and not arm_hits(base, qs, cells)


def free_move(base: np.ndarray, q0, q1, cells: np.ndarray, dt: float) -> np.ndarray:
    """Samples of the empty arm from ``q0`` to ``q1``: one quintic if its links stay out of the
    structure, else up to standing straight (pitch joints at zero), turn, and down; or
    HandlingError."""
    q0, q1 = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
    if not arm_hits(base, interpolate(q0, q1), cells):
        return traj.joint_segment(q0, q1, dt)
    up0, up1 = q0 * [1, 0, 0, 0, 1], q1 * [1, 0, 0, 0, 1]
    via = [q0, up0, up1, q1]
    if any(arm_hits(base, interpolate(a, b), cells) for a, b in zip(via, via[1:])):
        raise HandlingError("arm blocked: its links would hit the structure on the way")
    return np.vstack([traj.joint_segment(a, b, dt) for a, b in zip(via, via[1:]) if np.any(a != b)])


def clear_line(start, end, q_start, dt: float, where: str, base, cells) -> np.ndarray:
    """A Cartesian segment whose links stay out of ``cells``, or SegmentError."""
    q = traj.cartesian_segment(start, end, q_start, dt, where)
    if arm_hits(base, q, cells):
        raise traj.SegmentError(f"{where}: the arm's links would hit the structure")
    return q
