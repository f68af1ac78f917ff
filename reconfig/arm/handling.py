"""Executing moves with the walking arm (paper Section IV.B, Fig. 11) and whole plans.

One transfer, from one foothold: approach the grasp face of module ``i`` and latch (tool z
against the face normal ``d``), pull the module straight out along ``d`` to ``P1``, carry it
to ``P2`` one cell off the target cell along the approach direction ``e`` (a quintic in joint
space; when the module would hit the structure, through the free cells of the A* face path of
the surface map without ``i``), push it straight in along ``-e``, release and lift off.

A move is one transfer when a single foothold reaches both ends; otherwise a relay: the
module is first put down on a free cell along the A* path (a legal move of its own), the arm
walks, regrasps and finishes. Walking goes end over end along the A* face path, latching the
free end on the farthest face of the path within reach, then swapping base and tool.

Checked here: every sample within the joint limits and the speed and acceleration limits;
every pose solved by the closed-form IK; the carried module, sampled every ``CARRY_STEP`` of
joint travel, never overlaps a module of the structure (separating-axis test, touching is
fine); the links L2..L4, capsules of radius ``mjmodel.ARM_RADIUS`` as in the physics model,
never enter the structure deeper than ``verdict.PENETRATION_TOL``. A free-arm joint move that
would hit goes by way of the arm standing straight up from its base.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from reconfig.arm import kinematics as kin
from reconfig.arm import surface
from reconfig.arm import trajectory as traj
from reconfig.arm.motion import PHASES, Motion
from reconfig.core import lattice, rules
from reconfig.core.successors import MoveModel
from reconfig.core.task import Task
from reconfig.physics.mjmodel import ARM_RADIUS
from reconfig.physics.verdict import PENETRATION_TOL

#: Distance (module edges) the tool approaches and lifts off a face before and after latching.
LATCH_CLEARANCE = 0.3
#: Distance the carried module moves straight out of its cell and into the target cell.
PULL_DISTANCE = 1.0
#: Seconds the arm holds still while a docking interface latches or unlatches.
LATCH_TIME = 0.5
#: Largest joint change between two collision checks of the carried module (rad).
CARRY_STEP = 0.02
#: Overlap below this depth counts as touching, not collision (module edges).
CONTACT_TOLERANCE = 1e-6


class HandlingError(ValueError):
    """The arm cannot execute a move; the message is the reason reported for it."""


# ---------------------------------------------------------------------------------------------
# Frames


def _unit(d: int) -> np.ndarray:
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
    return frame(surf.centre[face], _unit(d), _unit(canonical_x(d)))


def latch_pose(surf: surface.SurfaceMap, face: int, lift: float = 0.0) -> np.ndarray:
    """World tool pose that latches onto ``face`` (``lift`` off it along its normal): the
    tool frame of an arm end whose base frame would be ``foothold_frame``, turned about x."""
    f = foothold_frame(surf, face) @ kin.rot_x_pi()
    f[:3, 3] += lift * _unit(surf.direction[face])
    return f


def module_pose(cell, rotation: int) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = lattice.ROTATIONS[rotation]
    out[:3, 3] = cell
    return out


def swap_ends(q: np.ndarray) -> np.ndarray:
    """Joint angles seen from the other end of the symmetric arm (base and tool swapped)."""
    return np.asarray(q, dtype=np.float64)[::-1].copy()


# ---------------------------------------------------------------------------------------------
# Collision of the carried module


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


def _interpolate(q0, q1) -> np.ndarray:
    q0, q1 = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
    n = max(2, int(np.ceil(np.max(np.abs(q1 - q0)) / CARRY_STEP)) + 1)
    return q0 + np.linspace(0.0, 1.0, n)[:, None] * (q1 - q0)


def _carry_clear(base: np.ndarray, grip: np.ndarray, q0, q1, cells: np.ndarray) -> bool:
    qs = _interpolate(q0, q1)
    return not module_hits(base @ kin.forward_kinematics(qs) @ grip, cells) and not arm_hits(base, qs, cells)


def free_move(base: np.ndarray, q0, q1, cells: np.ndarray, dt: float) -> np.ndarray:
    """Samples of the empty arm from ``q0`` to ``q1``: one quintic if its links stay out of the
    structure, else up to standing straight (pitch joints at zero), turn, and down; or
    HandlingError."""
    q0, q1 = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
    if not arm_hits(base, _interpolate(q0, q1), cells):
        return traj.joint_segment(q0, q1, dt)
    up0, up1 = q0 * [1, 0, 0, 0, 1], q1 * [1, 0, 0, 0, 1]
    via = [q0, up0, up1, q1]
    if any(arm_hits(base, _interpolate(a, b), cells) for a, b in zip(via, via[1:])):
        raise HandlingError("arm blocked: its links would hit the structure on the way")
    return np.vstack([traj.joint_segment(a, b, dt) for a, b in zip(via, via[1:]) if np.any(a != b)])


def _line(start, end, q_start, dt: float, where: str, base, cells) -> np.ndarray:
    """A Cartesian segment whose links stay out of ``cells``, or SegmentError."""
    q = traj.cartesian_segment(start, end, q_start, dt, where)
    if arm_hits(base, q, cells):
        raise traj.SegmentError(f"{where}: the arm's links would hit the structure")
    return q


# ---------------------------------------------------------------------------------------------
# Recording


@dataclasses.dataclass
class ArmState:
    """Where the arm is: the face its base is latched to, that base frame, its joint angles."""

    face: int
    frame: np.ndarray
    q: np.ndarray


class Recorder:
    """Accumulates samples and events of a motion; ``mark``/``rollback`` undo a failed move."""

    def __init__(self, dt: float):
        self.dt = dt
        self.q: list[np.ndarray] = []
        self.foothold: list[int] = []
        self.carried: list[int] = []
        self.move: list[int] = []
        self.phase: list[int] = []
        self.footholds: list[tuple[int, int]] = []
        self.frames: list[np.ndarray] = []
        self.events: list[dict] = []

    @property
    def n(self) -> int:
        return len(self.q)

    def foothold_index(self, face: int, base: np.ndarray) -> int:
        key = (*surface.split_face_id(face),)
        for idx, (f, fr) in enumerate(zip(self.footholds, self.frames)):
            if f == key and np.allclose(fr, base):
                return idx
        self.footholds.append(key)
        self.frames.append(base.copy())
        return len(self.footholds) - 1

    def add(self, samples: np.ndarray, phase: str, arm: ArmState, carried: int, move: int) -> None:
        idx = self.foothold_index(arm.face, arm.frame)
        code = PHASES.index(phase)
        for q in np.atleast_2d(samples):
            self.q.append(np.array(q))
            self.foothold.append(idx)
            self.carried.append(carried)
            self.move.append(move)
            self.phase.append(code)

    def hold(self, arm: ArmState, phase: str, carried: int, move: int) -> None:
        steps = max(1, int(round(LATCH_TIME / self.dt)))
        self.add(np.repeat(arm.q[None], steps, axis=0), phase, arm, carried, move)

    def event(self, kind: str, move: int, module: int, **extra) -> None:
        self.events.append({"sample": self.n, "kind": kind, "move": move, "module": module, **extra})

    def mark(self) -> tuple[int, int, int]:
        return (self.n, len(self.events), len(self.footholds))

    def rollback(self, mark: tuple[int, int, int]) -> None:
        n, e, f = mark
        for name in ("q", "foothold", "carried", "move", "phase"):
            del getattr(self, name)[n:]
        del self.events[e:]
        del self.footholds[f:]
        del self.frames[f:]


# ---------------------------------------------------------------------------------------------
# Walking


def _local(arm_frame: np.ndarray, world_pose: np.ndarray) -> np.ndarray:
    return np.linalg.solve(arm_frame, world_pose)


def walk(arm: ArmState, surf: surface.SurfaceMap, cells: np.ndarray, goal: int, rec: Recorder,
         move: int) -> tuple[ArmState, int]:
    """Walk end over end to foothold ``goal`` along the A* face path on the structure at
    ``cells`` (whose map is ``surf``); returns the new arm state and the number of steps. Each
    step latches on the farthest path face the arm reaches without hitting the structure."""
    if arm.face == goal:
        return arm, 0
    path = surface.shortest_path(surf, arm.face, goal)
    if path is None:
        raise HandlingError(f"walking: no surface path from face {arm.face} to face {goal}")
    at, steps = 0, 0
    while path[at] != goal:
        step = None
        for nxt in range(len(path) - 1, at, -1):
            step = _try_step(arm, surf, cells, path[nxt], rec.dt)
            if step is not None:
                at = nxt
                break
        if step is None:
            raise HandlingError(f"walking: no face of the path beyond face {path[at]} is within reach")
        to_pre, latch, swapped, lift = step
        rec.add(to_pre, "walk", arm, -1, move)
        rec.add(latch, "walk", arm, -1, move)
        rec.event("walk", move, -1, **{"from": arm.face, "to": path[at]})
        rec.hold(dataclasses.replace(arm, q=latch[-1]), "walk", -1, move)  # the free end latches
        rec.hold(swapped, "walk", -1, move)  # the old base unlatches: the ends have swapped
        rec.add(lift, "walk", swapped, -1, move)
        arm = dataclasses.replace(swapped, q=lift[-1])
        steps += 1
    return arm, steps


def _try_step(arm: ArmState, surf, cells, face: int, dt: float):
    """One walking step onto ``face``: the samples to above it, the latching line, the arm
    with its ends swapped, and the old base end's lift-off line; None if it cannot."""
    pre = _local(arm.frame, latch_pose(surf, face, LATCH_CLEARANCE))
    pre_q, _ = kin.nearest_solution(pre, arm.q)
    if pre_q is None:
        return None
    try:
        latch = _line(pre, _local(arm.frame, latch_pose(surf, face)), pre_q, dt, "latch", arm.frame, cells)
        swapped = ArmState(face, foothold_frame(surf, face), swap_ends(latch[-1]))
        here = kin.forward_kinematics(swapped.q)
        lift = _local(swapped.frame, latch_pose(surf, arm.face, LATCH_CLEARANCE))
        lift = _line(here, lift, swapped.q, dt, "walking lift-off", swapped.frame, cells)
        to_pre = free_move(arm.frame, arm.q, pre_q, cells, dt)
    except (traj.SegmentError, HandlingError):
        return None
    return to_pre, latch, swapped, lift


# ---------------------------------------------------------------------------------------------
# One transfer


@dataclasses.dataclass(frozen=True)
class Transfer:
    """The world tool poses of one grasp-carry-release of module ``module`` and what it needs."""

    module: int
    grasp_dir: int
    poses: dict  # name -> world tool pose (4, 4)
    grip: np.ndarray  # module pose in the tool frame
    keep_clear: tuple  # cells a foothold must not look into


def _transfer_options(before: rules.State, after: rules.State, i: int, axis: int) -> list[Transfer]:
    occupied = {tuple(int(x) for x in p) for m, p in enumerate(before.positions) if m != i}
    src = before.positions[i]
    dst = after.positions[i]
    out = []
    for d in range(6):
        if tuple(int(x) for x in src + lattice.FACE_NORMALS[d]) in occupied:
            continue
        body = lattice.POSES[before.rotations[i]][d]
        d_after = int(lattice.FACE_DIRECTION[after.rotations[i], body])
        if tuple(int(x) for x in dst + lattice.FACE_NORMALS[d_after]) in occupied:
            continue
        dock_dirs = [axis, d_after] + list(range(6))
        for e in dict.fromkeys(dock_dirs):
            if e == lattice.OPPOSITE_FACE[d_after]:
                continue
            if tuple(int(x) for x in dst + lattice.FACE_NORMALS[e]) in occupied:
                continue
            x = _unit(canonical_x(d))
            grasp = frame(src + 0.5 * _unit(d), -_unit(d), x)
            roll = lattice.ROTATIONS[after.rotations[i]] @ lattice.ROTATIONS[before.rotations[i]].T
            dock = frame(dst + 0.5 * _unit(d_after), -_unit(d_after), roll @ x)
            poses = {
                "pre_grasp": _shifted(grasp, LATCH_CLEARANCE * _unit(d)),
                "grasp": grasp,
                "p1": _shifted(grasp, PULL_DISTANCE * _unit(d)),
                "p2": _shifted(dock, PULL_DISTANCE * _unit(e)),
                "dock": dock,
                "post_dock": _shifted(dock, LATCH_CLEARANCE * _unit(d_after)),
            }
            grip = np.linalg.solve(grasp, module_pose(src, before.rotations[i]))
            keep = tuple(
                tuple(int(x) for x in c)
                for c in (src + lattice.FACE_NORMALS[d], dst, dst + lattice.FACE_NORMALS[e],
                          dst + lattice.FACE_NORMALS[d_after])
            )
            out.append(Transfer(i, d, poses, grip, keep))
    return out


def _shifted(pose: np.ndarray, offset: np.ndarray) -> np.ndarray:
    out = pose.copy()
    out[:3, 3] += offset
    return out


def _reaches(base: np.ndarray, pose: np.ndarray) -> bool:
    local = _local(base, pose)
    if np.linalg.norm(local[:3, 3]) > kin.REACH + 1e-9:
        return False
    return kin.inverse_kinematics(local).reachable


def _plan_transfer(base, t: Transfer, world: dict, carry_cells: list, dt: float):
    """Joint samples of each phase of transfer ``t`` from the foothold frame ``base``, or
    raise HandlingError. ``world`` holds the occupied cells ``before``, ``without`` (the
    carried module) and ``after``; ``carry_cells`` are the A* waypoint cells of a blocked carry."""
    cells = world["without"]
    local = {name: _local(base, pose) for name, pose in t.poses.items()}
    first = kin.inverse_kinematics(local["pre_grasp"])
    if not first.reachable:
        raise HandlingError(f"grasp unreachable: {first.reason}")
    last_error = "no IK branch"
    for q_pre in first.solutions:
        try:
            approach = _line(local["pre_grasp"], local["grasp"], q_pre, dt, "approach", base, world["before"])
            retreat = _line(local["grasp"], local["p1"], approach[-1], dt, "pull-out", base, cells)
            carry = _plan_carry(base, t, local, retreat[-1], cells, carry_cells, dt)
            dock = _line(local["p2"], local["dock"], carry[-1][-1], dt, "dock", base, cells)
            lift = _line(local["dock"], local["post_dock"], dock[-1], dt, "lift-off", base, world["after"])
            return q_pre, approach, retreat, carry, dock, lift
        except (traj.SegmentError, HandlingError) as err:
            last_error = str(err)
    raise HandlingError(last_error)


def _plan_carry(base, t: Transfer, local, q_p1, cells, carry_cells, dt) -> list[np.ndarray]:
    """Quintic joint segments from P1 to P2; through waypoint cells when the direct way hits."""
    p2 = kin.inverse_kinematics(local["p2"])
    if not p2.reachable:
        raise HandlingError(f"carry: P2 unreachable: {p2.reason}")
    targets = sorted((kin.shift_rolls(q, q_p1) for q in p2.solutions), key=lambda q: np.max(np.abs(q - q_p1)))
    for q_p2 in targets:
        if _carry_clear(base, t.grip, q_p1, q_p2, cells):
            return [traj.joint_segment(q_p1, q_p2, dt)]
    # Blocked: hop through the free cells of the surface path, farthest clear hop first.
    waypoints = [_waypoint_solutions(base, t, c, cells) for c in carry_cells]
    q, segments, at = np.asarray(q_p1), [], -1
    while True:
        for q_p2 in targets:
            if _carry_clear(base, t.grip, q, q_p2, cells):
                segments.append(traj.joint_segment(q, q_p2, dt))
                return segments
        hop = None
        for w in range(len(waypoints) - 1, at, -1):
            for q_w in sorted((kin.shift_rolls(s, q) for s in waypoints[w]), key=lambda s: np.max(np.abs(s - q))):
                if _carry_clear(base, t.grip, q, q_w, cells):
                    hop = (w, q_w)
                    break
            if hop:
                break
        if hop is None:
            raise HandlingError("carry blocked: the module would hit the structure on every way to P2")
        at, q_w = hop
        segments.append(traj.joint_segment(q, q_w, dt))
        q = q_w


def _waypoint_solutions(base, t: Transfer, cell, cells) -> list[np.ndarray]:
    """IK solutions holding the module at ``cell`` in any lattice orientation with the tool
    on a side whose neighbouring cell is free."""
    occupied = {tuple(int(x) for x in c) for c in cells}
    out = []
    release = np.linalg.inv(t.grip)
    for rotation in range(len(lattice.ROTATIONS)):
        tool = module_pose(cell, rotation) @ release
        tool_side = np.rint(2 * (tool[:3, 3] - cell)).astype(np.int64)
        if tuple(int(x) for x in np.asarray(cell) + tool_side) in occupied:
            continue
        result = kin.inverse_kinematics(_local(base, tool))
        out.extend(result.solutions)
    return out


# ---------------------------------------------------------------------------------------------
# Moves and plans


@dataclasses.dataclass
class MoveReport:
    """What executing one move took, or why it could not be executed."""

    move: int
    action: tuple[int, int, int, int]
    executable: bool
    reason: str | None = None
    footholds: list = dataclasses.field(default_factory=list)
    walking_steps: int = 0
    relays: int = 0
    path_length: float = 0.0
    duration: float = 0.0
    planning_time: float = 0.0

    def to_dict(self) -> dict:
        return dataclasses.asdict(self) | {"action": list(self.action)}


def _candidate_footholds(before: rules.State, surf: surface.SurfaceMap, arm: ArmState, t: Transfer):
    keep = set(t.keep_clear)
    reach_points = [t.poses[n][:3, 3] for n in ("grasp", "dock", "p1", "p2")]
    dist = surface.hop_distances(surf, arm.face)
    out = []
    for f in surf.nodes:
        m, _ = surface.split_face_id(f)
        if m == t.module or surf.cell[f] in keep or f not in dist:
            continue
        if any(np.linalg.norm(p - surf.centre[f]) > kin.REACH for p in reach_points):
            continue
        out.append(f)
    return sorted(out, key=lambda f: (dist[f], f))


def _transfer(task: Task, before: rules.State, action, arm: ArmState, rec: Recorder, move: int, report: MoveReport,
              release_phase: str = "release"):
    """Execute one grasp-carry-release of ``action`` from a single foothold, walking there first;
    the release is recorded as ``release_phase`` (``relay`` when the module is only put down)."""
    i, j, k, _r = action
    after = rules.apply(task, before, action)
    axis = rules.docking_direction(before, j, k)
    surf_before = surface.build_surface_map(before.positions, before.rotations)
    surf_without = surface.build_surface_map(before.positions, before.rotations, removed=(i,))
    world = {
        "before": before.positions.astype(np.float64),
        "without": np.delete(before.positions, i, axis=0).astype(np.float64),
        "after": after.positions.astype(np.float64),
    }
    carry_cells = _carry_waypoints(surf_without, before, i, j, k)
    reasons: dict[str, int] = {}
    for t in _transfer_options(before, after, i, axis):
        for f in _candidate_footholds(before, surf_before, arm, t):
            base = foothold_frame(surf_before, f)
            if not all(_reaches(base, t.poses[n]) for n in ("pre_grasp", "grasp", "p1", "p2", "dock", "post_dock")):
                reasons["ends out of reach"] = reasons.get("ends out of reach", 0) + 1
                continue
            try:
                q_pre, approach, retreat, carry, dock, lift = _plan_transfer(base, t, world, carry_cells, rec.dt)
            except HandlingError as err:
                key = str(err).split(":")[0]
                reasons[key] = reasons.get(key, 0) + 1
                continue
            mark = rec.mark()
            try:
                arm_there, steps = walk(arm, surf_before, world["before"], f, rec, move)
                to_pre = free_move(arm_there.frame, arm_there.q, q_pre, world["before"], rec.dt)
            except HandlingError as err:
                rec.rollback(mark)
                key = str(err).split(":")[0]
                reasons[key] = reasons.get(key, 0) + 1
                continue
            arm = arm_there
            report.walking_steps += steps
            report.footholds.append(f)
            rec.add(to_pre, "approach", arm, -1, move)
            rec.add(approach, "approach", arm, -1, move)
            rec.event("grasp", move, i, face=int(surface.face_id(i, lattice.POSES[before.rotations[i]][t.grasp_dir])))
            rec.hold(dataclasses.replace(arm, q=approach[-1]), "grasp", i, move)
            rec.add(retreat, "retreat", arm, i, move)
            for seg in carry:
                rec.add(seg, "carry", arm, i, move)
            rec.add(dock, "dock", arm, i, move)
            rec.event("release", move, i, cell=[int(x) for x in after.positions[i]])
            rec.hold(dataclasses.replace(arm, q=dock[-1]), release_phase, -1, move)
            rec.add(lift, release_phase, arm, -1, move)
            return dataclasses.replace(arm, q=lift[-1]), after
    tried = ", ".join(f"{k} {v}" for k, v in sorted(reasons.items())) or "no candidate foothold in reach"
    raise HandlingError(f"no single foothold reaches grasp and dock ({tried})")


def _carry_waypoints(surf_without, before: rules.State, i: int, j: int, k: int) -> list:
    """Free cells of the A* face path from a face that ``i`` touched to the target face."""
    starts = surf_without.faces_into(before.positions[i])
    goal = surface.face_id(j, k)
    if not starts or goal not in surf_without.direction:
        return []
    path = surface.shortest_path(surf_without, starts[0], goal)
    return [] if path is None else surface.path_cells(surf_without, path)[1:-1]


def _relay_actions(task: Task, before: rules.State, action, carry_cells) -> list:
    """Legal moves that put module ``i`` down on a free cell of the A* path, farthest first."""
    i = action[0]
    out = []
    for cell in reversed(carry_cells):
        legal = [
            (i, j2, k2, 0)
            for j2 in range(task.n_modules)
            for k2 in range(6)
            if j2 != i and tuple(int(x) for x in rules.target_cell(before, j2, k2)) == tuple(cell)
            and rules.broken_rule(task, before, (i, j2, k2, 0)) is None
        ]
        out.extend(legal[:1])
    return out


def handle_move(task: Task, before: rules.State, action, arm: ArmState, rec: Recorder, move: int,
                max_relays: int = 2) -> tuple[ArmState, rules.State, MoveReport]:
    """Record the motion of one move (direct or relayed); HandlingError carries the reason."""
    action = tuple(int(x) for x in action)
    report = MoveReport(move, action, True)
    start = time.perf_counter()
    first = rec.n
    try:
        arm, after = _transfer(task, before, action, arm, rec, move, report)
    except HandlingError as direct:
        if max_relays == 0:
            raise
        i, j, k, _r = action
        surf_without = surface.build_surface_map(before.positions, before.rotations, removed=(i,))
        mark = rec.mark()
        for relay in _relay_actions(task, before, action, _carry_waypoints(surf_without, before, i, j, k)):
            try:
                saved = dataclasses.replace(report, footholds=list(report.footholds))
                arm1, mid = _transfer(task, before, relay, arm, rec, move, report, "relay")
                if rules.broken_rule(task, mid, action) is not None:
                    raise HandlingError("the move is not legal after the relay")
                rec.event("relay", move, i, cell=[int(x) for x in mid.positions[i]])
                arm, after, sub = handle_move(task, mid, action, arm1, rec, move, max_relays - 1)
            except HandlingError:
                rec.rollback(mark)
                report = saved
                continue
            report.footholds += sub.footholds
            report.walking_steps += sub.walking_steps
            report.relays += 1 + sub.relays
            break
        else:
            raise HandlingError(f"{direct}; no relay works") from None
    report.duration = (rec.n - first) * rec.dt
    report.path_length = _tool_path_length(rec, first)
    report.planning_time = time.perf_counter() - start
    return arm, after, report


def _tool_path_length(rec: Recorder, first: int) -> float:
    if rec.n - first < 2:
        return 0.0
    q = np.array(rec.q[first:])
    idx = np.array(rec.foothold[first:])
    frames = np.array(rec.frames)[idx]
    tips = (frames @ kin.forward_kinematics(q))[:, :3, 3]
    steps = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    return float(steps[idx[1:] == idx[:-1]].sum())


def initial_arm(state: rules.State) -> ArmState:
    """The arm at rest standing straight out of a free face, one of module 0's if its links
    are clear of the structure there (else the first such face of another module)."""
    surf = surface.build_surface_map(state.positions, state.rotations)
    cells = state.positions.astype(np.float64)
    faces = sorted(surf.nodes, key=lambda f: (surface.split_face_id(f)[0] != 0, f))
    for face in faces:
        arm = ArmState(face, foothold_frame(surf, face), np.zeros(5))
        if not arm_hits(arm.frame, arm.q[None], cells):
            return arm
    return ArmState(faces[0], foothold_frame(surf, faces[0]), np.zeros(5))


def move_edge(model: MoveModel, state: rules.State, action) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """A move as the pair of merged identities (``MoveModel.key``) before and after it: what
    replanning forbids once the arm could not execute the move."""
    cells = tuple(model.encode(p) for p in state.positions)
    rots = tuple(int(q) for q in state.rotations)
    return model.key(cells, rots), model.key(*model.apply(cells, rots, action))


def module_exit(model: MoveModel, state: rules.State, module: int) -> tuple[tuple[int, ...], int]:
    """Every move of ``module`` from ``state`` as one forbidden entry: the state's merged identity
    and the module's identity code (``MoveModel.element``); replanning forbids it once two moves
    of the module have failed there."""
    cells = tuple(model.encode(p) for p in state.positions)
    rots = tuple(int(q) for q in state.rotations)
    return model.key(cells, rots), model.element(module, cells[module], rots[module])


def execute_plan(task: Task, actions, dt: float = 0.05, max_relays: int = 2, progress=None,
                 replan=None, max_replans: int = 8) -> Motion:
    """Turn a legal plan into a Motion; moves run in order. When one cannot be executed it is
    reported to ``progress`` and recorded by an ``unexecutable`` event; then, without ``replan``,
    execution stops there and the rest is reported as not attempted. With ``replan(task_here,
    forbidden) -> PlanResult`` (a planner from the current structure: ``task_here`` starts
    there; ``forbidden`` holds the ``move_edge`` of every move found unexecutable so far), the
    new plan replaces the rest of the moves, a ``replan`` event records both, and execution goes
    on, at most ``max_replans`` times; after two failed moves of one module from one structure,
    every move of that module from there is forbidden (``module_exit``). ``report`` and ``positions`` follow the executed moves
    (and, after a stop, the failed one and the rest)."""
    check = rules.check_plan(task, actions)
    if check.bad_step is not None:
        raise ValueError(f"the plan is not legal: {check.message}")
    state = rules.State.of(task)
    states = [state]
    arm = initial_arm(state)
    rec = Recorder(dt)
    rec.add(arm.q[None], "idle", arm, -1, -1)
    reports: list[dict] = []
    pending = [tuple(int(x) for x in a) for a in actions]
    model = MoveModel(task) if replan is not None else None
    forbidden: set = set()
    failures: dict = {}
    replans = 0
    while pending:
        s, a = len(reports), pending[0]
        mark = rec.mark()
        start = time.perf_counter()
        try:
            arm, after, report = handle_move(task, state, a, arm, rec, s, max_relays)
        except HandlingError as err:
            rec.rollback(mark)
            rec.event("unexecutable", s, a[0], reason=str(err))
            report = MoveReport(s, a, False, str(err), planning_time=time.perf_counter() - start)
            if progress is not None:
                progress(report)
            if replan is None or replans >= max_replans:
                break
            replans += 1
            edge = move_edge(model, state, a)
            forbidden.add(edge)
            failures[(edge[0], a[0])] = failures.get((edge[0], a[0]), 0) + 1
            if failures[(edge[0], a[0])] >= 2:  # the module itself is out of the arm's way here
                forbidden.add(module_exit(model, state, a[0]))
            here = dataclasses.replace(task, positions=state.positions.copy(), rotations=state.rotations.copy())
            result = replan(here, forbidden)
            by = [list(x) for x in result.actions] if result.solved else None
            rec.event("replan", s, a[0], action=list(a), reason=str(err), replaced=[list(x) for x in pending],
                      by=by, status=result.status, planning_time=result.time_s)
            if by is None:
                break
            pending = [tuple(x) for x in by]
            continue
        reports.append(report.to_dict())
        if progress is not None:
            progress(report)
        pending.pop(0)
        state = after
        states.append(state)
    if pending:  # stopped at pending[0]
        reports.append(report.to_dict())
        for a in pending[1:]:
            reports.append(MoveReport(len(reports), a, False,
                                      f"not attempted: move {report.move} could not be executed").to_dict())
        for a in pending:
            states.append(rules.apply(task, states[-1], a))
    rec.add(arm.q[None], "idle", arm, -1, -1)
    q = np.array(rec.q)
    if not kin.within_limits(q).all():
        raise AssertionError("a joint limit is exceeded in the recorded motion")
    return Motion(
        dt=dt,
        q=q,
        foothold=np.array(rec.foothold, dtype=np.int32),
        footholds=np.array(rec.footholds, dtype=np.int32).reshape(-1, 2),
        foothold_frames=np.array(rec.frames).reshape(-1, 4, 4),
        carried=np.array(rec.carried, dtype=np.int32),
        move=np.array(rec.move, dtype=np.int32),
        phase=np.array(rec.phase, dtype=np.int8),
        positions=np.array([st.positions for st in states]),
        rotations=np.array([st.rotations for st in states]),
        events=rec.events,
        report=reports,
        task=task.name,
    )
