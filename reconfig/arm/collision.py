"""Collision tests of the arm, the same parts and pairs as the physics model's, and the
free-arm and straight-line moves that respect them: the carried module, sampled every
``CARRY_STEP`` of joint travel, never overlaps a module of the structure (separating-axis test,
touching is fine); the links L1..L4 (capsules of radius ``ARM_RADIUS``) never enter the structure
deeper than ``PENETRATION_TOL``, the tool plate (a disc) never deeper than half of it (its
points are sampled more sparsely); no two parts of ``SELF_COLLIDING`` (links that are not chain
neighbours, the plate and the held module against L1..L3) meet deeper than ``PENETRATION_TOL``.
A free-arm joint move that would hit goes by way of the arm standing straight up from its base."""

from __future__ import annotations

import numpy as np

from reconfig.arm import kinematics as kin
from reconfig.arm import trajectory as traj
from reconfig.arm.constants import (
    ARM_RADIUS,
    CARRY_STEP,
    CONTACT_TOLERANCE,
    PENETRATION_TOL,
    PLATE_HALF,
    PLATE_RADIUS,
    SELF_COLLIDING,
)

_LINKS = ("link1", "link2", "link3", "link4")
#: ``SELF_COLLIDING`` as link indices (0 = L1): link pairs, links against the plate, links
#: against the held module.
SELF_LINK_PAIRS = tuple((_LINKS.index(a), _LINKS.index(b)) for a, b in SELF_COLLIDING if b in _LINKS)
PLATE_LINKS = tuple(_LINKS.index(a) for a, b in SELF_COLLIDING if b == "tool")
MODULE_LINKS = tuple(_LINKS.index(a) for a, b in SELF_COLLIDING if b == "module")


def _plate_points() -> np.ndarray:
    """Points (P, 3) of the tool plate in the tool frame: rings on both faces and the middle."""
    out = []
    for z in (0.0, -PLATE_HALF, -2 * PLATE_HALF):
        out.append([0.0, 0.0, z])
        for radius, n in ((PLATE_RADIUS / 3, 8), (2 * PLATE_RADIUS / 3, 12), (PLATE_RADIUS, 24)):
            a = 2 * np.pi * np.arange(n) / n
            out.extend(np.stack([radius * np.cos(a), radius * np.sin(a), np.full(n, z)], 1))
    return np.array(out)


PLATE_POINTS = _plate_points()


class HandlingError(ValueError):
    """The arm cannot execute a move; the message is the reason reported for it."""


class Occupancy:
    """The lattice cells ``cells`` (K, 3) (integer coordinates) as a dense grid over their
    bounding box (and the same grid grown by one cell), to find the occupied cells near points
    without looking at every cell."""

    _CORNERS = np.stack(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij"), axis=-1).reshape(1, 8, 3).astype(bool)

    def __init__(self, cells: np.ndarray):
        cells = np.asarray(cells, dtype=np.float64).reshape(-1, 3)
        lattice_cells = np.rint(cells).astype(np.int64)
        if np.any(lattice_cells != cells):
            raise ValueError("cells: not on the lattice (integer coordinates)")
        self.low = lattice_cells.min(axis=0) - 2  # two empty layers around the cells
        self.grid = np.zeros(tuple(lattice_cells.max(axis=0) - self.low + 3), dtype=bool)
        self.grid[tuple((lattice_cells - self.low).T)] = True
        grown = self.grid.copy()
        for axis in range(3):  # a cell next to (or diagonally next to) an occupied one
            grown = grown | np.roll(grown, 1, axis) | np.roll(grown, -1, axis)
        self.grown = grown  # (the empty layers keep np.roll from wrapping occupied cells round)

    def lookup(self, grid: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """(...,) ``grid`` at integer ``cells`` (..., 3), False off the grid."""
        local = cells - self.low
        inside = np.all((local >= 0) & (local < grid.shape), axis=-1)
        out = np.zeros(inside.shape, dtype=bool)
        out[inside] = grid[tuple(local[inside].T)]
        return out

    def in_nearest(self, points: np.ndarray) -> np.ndarray:
        """(P,): the point's nearest cell is occupied."""
        return self.lookup(self.grid, np.rint(points).astype(np.int64))

    def across_faces(self, points: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
        """For points (P, 3) whose nearest cell is free, the pairs (point index, cell centre) of
        points and the occupied cells (next to the nearest one) whose cube grown by ``margin``
        (< 0.5) on every side holds the point: index (M,), centres (M, 3)."""
        nearest = np.rint(points).astype(np.int64)
        offset = points - nearest
        step = np.where(np.abs(offset) > 0.5 - margin - 1e-9, np.sign(offset), 0).astype(np.int64)
        some = np.flatnonzero(step.any(axis=1) & self.lookup(self.grown, nearest))
        cells = nearest[some, None, :] + self._CORNERS * step[some, None, :]  # (P', 8, 3)
        index, which = np.nonzero(self.lookup(self.grid, cells))
        return some[index], cells[index, which].astype(np.float64)


def separating_axes(xp, a, b, parallel: float):
    """``(axes (..., 15, 3), radii (..., 15))``: the separating axes of two unit cubes whose axes
    are the rows of ``a`` and ``b`` (..., 3, 3), both sets and their cross products (a cross of
    norm below ``parallel``, of two parallel edges, adds no axis and is ``a``'s first again), and
    the cubes' summed half-extents along each. Cubes whose centres differ by ``delta`` overlap
    where ``|delta . axis| < radius`` on all 15; ``max(|delta . axis| - radius)`` is minus the
    overlap depth there (exact), else a lower bound of their distance. ``xp``: NumPy or
    ``jax.numpy``."""
    cross = xp.cross(a[..., :, None, :], b[..., None, :, :])
    cross = cross.reshape(cross.shape[:-3] + (9, 3))
    norm = xp.linalg.norm(cross, axis=-1, keepdims=True)
    cross = xp.where(norm > parallel, cross / xp.maximum(norm, 1e-12), a[..., :1, :])
    axes = xp.concatenate([a, b, cross], axis=-2)
    radii = 0.5 * (xp.sum(xp.abs(axes @ xp.swapaxes(a, -1, -2)), axis=-1)
                   + xp.sum(xp.abs(axes @ xp.swapaxes(b, -1, -2)), axis=-1))
    return axes, radii


def module_hits(poses: np.ndarray, cells: np.ndarray) -> bool:
    """Whether a unit cube at any of ``poses`` (S, 4, 4) overlaps any unit cube at ``cells``
    (K, 3) deeper than ``CONTACT_TOLERANCE`` (separating-axis test on the 15 axes)."""
    poses = np.asarray(poses, dtype=np.float64)
    if len(cells) == 0 or len(poses) == 0:
        return False
    # only cells within reach of the poses' bounding box can overlap (centres < 1 + sqrt(3)/2 apart)
    cells = np.asarray(cells, dtype=np.float64)
    reach = 1.0 + np.sqrt(3) / 2
    box = (cells >= poses[:, :3, 3].min(axis=0) - reach) & (cells <= poses[:, :3, 3].max(axis=0) + reach)
    cells = cells[np.all(box, axis=1)]
    if len(cells) == 0:
        return False
    delta = np.asarray(cells, dtype=np.float64)[None] - poses[:, None, :3, 3]  # (S, K, 3)
    pose_index, cell_index = np.nonzero(np.max(np.abs(delta), axis=2) < 1.0 + np.sqrt(3) / 2)
    if len(pose_index) == 0:
        return False
    # the axes of the poses with a near cell only (each pose's are its own)
    near, pose_index = np.unique(pose_index, return_inverse=True)
    delta, poses = delta[near], poses[near]
    rot = poses[:, :3, :3]
    world = np.broadcast_to(np.eye(3), rot.shape)
    axes, radii = separating_axes(np, world, np.swapaxes(rot, 1, 2), parallel=1e-9)  # (S, 15, 3), (S, 15)
    # the separating-axis test on the near (pose, cell) pairs only (M of them)
    proj = np.abs(np.einsum("md,mad->ma", delta[pose_index, cell_index], axes[pose_index]))  # (M, 15)
    radii = radii[pose_index]
    return bool(np.all(proj < radii - CONTACT_TOLERANCE, axis=1).any())


def link_points(base: np.ndarray, q: np.ndarray, spacing: float = 0.05, links=(0, 1, 2, 3)) -> np.ndarray:
    """Points (S, n, 3) every ``spacing`` along the axes of ``links`` (0 = L1) between their end
    caps' centres, for joint angles ``q`` (S, 5) of an arm based at ``base``."""
    joints = kin.joint_positions(np.atleast_2d(q)) @ base[:3, :3].T + base[:3, 3]  # (S, 5, 3)
    points = []
    for k in links:
        a, b = joints[:, k], joints[:, k + 1]
        length = float(kin.LINKS[k])
        u = (ARM_RADIUS + np.linspace(0.0, 1.0, int(np.ceil(length / spacing)) + 1) * (length - 2 * ARM_RADIUS)) / length
        points.append(a[:, None] + u[None, :, None] * (b - a)[:, None])
    return np.concatenate(points, axis=1)


def arm_hits(base: np.ndarray, q: np.ndarray, cells: np.ndarray, spacing: float = 0.05,
             self_check: bool = True) -> bool:
    """Whether, at any of the joint configurations ``q`` (S, 5) of an arm based at ``base``, the
    links L1..L4 (capsules of radius ``ARM_RADIUS``, points every ``spacing``) enter a unit cube
    at ``cells`` (K, 3) deeper than ``PENETRATION_TOL``, the tool plate deeper than half of it,
    or (``self_check``) the arm's parts meet each other (``self_hits``)."""
    q = np.atleast_2d(q)
    if len(q) == 0:
        return False
    if self_check and self_hits(q, spacing=spacing):
        return True
    cells = np.asarray(cells, dtype=np.float64).reshape(-1, 3)
    if len(cells) == 0:
        return False
    occupancy = Occupancy(cells)
    points = link_points(base, q, spacing).reshape(-1, 3)
    for chunk in range(0, len(points), 4096):
        part = points[chunk:chunk + 4096]
        if occupancy.in_nearest(part).any():  # a point inside a cube
            return True
        index, centres = occupancy.across_faces(part, ARM_RADIUS)  # a point deeper in a cube lies within this
        gap = np.maximum(np.abs(part[index] - centres) - 0.5, 0.0)
        if np.any(np.linalg.norm(gap, axis=1) < ARM_RADIUS - PENETRATION_TOL):
            return True
    tools = base @ kin.forward_kinematics(q)  # (S, 4, 4)
    # the plate lies within 0.31 of the tool frame's origin: it can reach into a cube only from a
    # sample whose origin's nearest cell is next to an occupied one; a plate point deeper in a
    # cube than PENETRATION_TOL / 2 is in its nearest cell
    tools = tools[occupancy.lookup(occupancy.grown, np.rint(tools[:, :3, 3]).astype(np.int64))]
    plate = (np.einsum("sij,pj->spi", tools[:, :3, :3], PLATE_POINTS) + tools[:, None, :3, 3]).reshape(-1, 3)
    for chunk in range(0, len(plate), 4096):
        part = plate[chunk:chunk + 4096]
        part = part[occupancy.in_nearest(part)]
        if np.any(0.5 - np.max(np.abs(part - np.rint(part)), axis=1) > PENETRATION_TOL / 2):
            return True
    return False


def point_segment_distance(p, a, b) -> np.ndarray:
    """Distance from the points p to the segments a-b (..., 3), of non-zero length."""
    d = b - a
    t = np.clip(np.sum((p - a) * d, -1) / np.sum(d * d, -1), 0.0, 1.0)
    return np.linalg.norm(a + t[..., None] * d - p, axis=-1)


def segment_distance(p1, q1, p2, q2) -> np.ndarray:
    """Distance between the segments p1-q1 and p2-q2 (..., 3), both of non-zero length."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e = np.sum(d1 * d1, -1), np.sum(d2 * d2, -1)
    b, c, f = np.sum(d1 * d2, -1), np.sum(d1 * r, -1), np.sum(d2 * r, -1)
    denom = a * e - b * b
    s = np.where(denom > 1e-12, np.clip((b * f - c * e) / np.maximum(denom, 1e-12), 0.0, 1.0), 0.0)
    t = (b * s + f) / e
    s = np.where(t < 0.0, np.clip(-c / a, 0.0, 1.0), np.where(t > 1.0, np.clip((b - c) / a, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(p1 + s[..., None] * d1 - p2 - t[..., None] * d2, axis=-1)


def self_hits(q: np.ndarray, grip: np.ndarray | None = None, spacing: float = 0.05) -> bool:
    """Whether, at any of the joint configurations ``q`` (S, 5), two parts of ``SELF_COLLIDING``
    meet deeper than ``PENETRATION_TOL``: links that are not chain neighbours (capsules), the
    tool plate (a disc) and, with ``grip`` (the held module's pose in the tool frame), the held
    module (a unit cube) against the links they may reach."""
    q = np.atleast_2d(q)
    joints = kin.joint_positions(q)
    shrink = ARM_RADIUS / kin.LINKS[:, None]  # the capsules' axes end at their caps' centres
    cores = [(joints[:, k] + shrink[k] * (joints[:, k + 1] - joints[:, k]),
              joints[:, k + 1] - shrink[k] * (joints[:, k + 1] - joints[:, k])) for k in range(4)]
    for i, j in SELF_LINK_PAIRS:
        if np.any(segment_distance(*cores[i], *cores[j]) < 2 * ARM_RADIUS - PENETRATION_TOL):
            return True
    tools = kin.forward_kinematics(q)
    links = sorted(set(PLATE_LINKS) | (set(MODULE_LINKS) if grip is not None else set()))
    # a link point near the plate lies within 0.41 of the tool frame's origin, near the held
    # module within 0.97 of its centre: only the samples whose link axis comes that near count
    reach = {k: point_segment_distance(tools[:, :3, 3], *cores[k]) < 0.45 for k in PLATE_LINKS}
    if grip is not None:
        centre = (tools @ grip)[:, :3, 3]
        for k in MODULE_LINKS:
            reach[k] = reach.get(k, False) | (point_segment_distance(centre, *cores[k]) < 1.0)
    points = {k: link_points(np.eye(4), q[reach[k]], spacing, (k,)) for k in links}
    tool_frame = {k: np.einsum("sji,snj->sni", tools[reach[k], :3, :3], p - tools[reach[k], None, :3, 3])
                  for k, p in points.items()}
    for k in PLATE_LINKS:
        local = tool_frame[k]
        radial = np.maximum(np.linalg.norm(local[..., :2], axis=-1) - PLATE_RADIUS, 0.0)
        axial = np.maximum(np.abs(local[..., 2] + PLATE_HALF) - PLATE_HALF, 0.0)
        if np.any(np.hypot(radial, axial) < ARM_RADIUS - PENETRATION_TOL):
            return True
    if grip is not None:
        for k in MODULE_LINKS:
            cube = (tool_frame[k] - grip[:3, 3]) @ grip[:3, :3]
            if np.any(np.linalg.norm(np.maximum(np.abs(cube) - 0.5, 0.0), axis=-1) < ARM_RADIUS - PENETRATION_TOL):
                return True
    return False


def interpolate(q0, q1) -> np.ndarray:
    q0, q1 = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
    n = max(2, int(np.ceil(np.max(np.abs(q1 - q0)) / CARRY_STEP)) + 1)
    return q0 + np.linspace(0.0, 1.0, n)[:, None] * (q1 - q0)


def carry_clear(base: np.ndarray, grip: np.ndarray, q0, q1, cells: np.ndarray) -> bool:
    """Whether the joint move ``q0`` -> ``q1`` holding a module at ``grip`` (its pose in the tool
    frame) keeps the module and the arm out of ``cells`` and the module off the arm's links."""
    qs = interpolate(q0, q1)
    return (not module_hits(base @ kin.forward_kinematics(qs) @ grip, cells)
            and not arm_hits(base, qs, cells, self_check=False) and not self_hits(qs, grip))


def free_move(base: np.ndarray, q0, q1, cells: np.ndarray, dt: float) -> np.ndarray:
    """Samples of the empty arm from ``q0`` to ``q1``: one quintic if its links stay out of the
    structure, else up to standing straight (pitch joints at zero), turn, and down, else by the
    rest posture (every joint at zero: the rolls turn while the arm rises, which clears where
    rising at fixed rolls hits; heldout-n64 task 7, after a relay); or HandlingError."""
    q0, q1 = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
    if not arm_hits(base, interpolate(q0, q1), cells):
        return traj.joint_segment(q0, q1, dt)
    up0, up1 = q0 * [1, 0, 0, 0, 1], q1 * [1, 0, 0, 0, 1]
    for via in ([q0, up0, up1, q1], [q0, np.zeros(5), q1]):
        if not any(arm_hits(base, interpolate(a, b), cells) for a, b in zip(via, via[1:])):
            return np.vstack([traj.joint_segment(a, b, dt) for a, b in zip(via, via[1:]) if np.any(a != b)])
    raise HandlingError("arm blocked: its links would hit the structure on the way")


def clear_line(start, end, q_start, dt: float, where: str, base, cells) -> np.ndarray:
    """A Cartesian segment whose links stay out of ``cells``, or SegmentError."""
    q = traj.cartesian_segment(start, end, q_start, dt, where)
    if arm_hits(base, q, cells):
        raise traj.SegmentError(f"{where}: the arm's links would hit the structure")
    return q
