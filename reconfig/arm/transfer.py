"""One transfer of a module from a single foothold (paper Section IV.B, Fig. 11): approach the
grasp face of module ``i`` and latch (tool z against the face normal ``d``), pull the module
straight out along ``d`` to ``P1``, carry it to ``P2`` one cell off the target cell along the
approach direction ``e`` (a quintic in joint space; when the module would hit the structure,
through the free cells of the A* face path of the surface map without ``i``), push it straight
in along ``-e``, release and lift off. Every sample is within the joint, speed and acceleration
limits and every pose solved by the closed-form IK."""

from __future__ import annotations

import dataclasses
import functools
from collections import Counter

import numpy as np

from reconfig.arm import kinematics as kin
from reconfig.arm import surface
from reconfig.arm import trajectory as traj
from reconfig.arm.collision import HandlingError, carry_clear, clear_line, free_move
from reconfig.arm.constants import LATCH_CLEARANCE, PULL_DISTANCE
from reconfig.arm.geometry import canonical_x, foothold_frame, frame, module_pose, shifted, to_local, unit
from reconfig.arm.reach import StateReach
from reconfig.arm.recorder import ArmState, MoveReport, Recorder
from reconfig.arm.walking import StepSearch, plan_walk, record_walk, walked
from reconfig.core import lattice, rules
from reconfig.core.task import Task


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
            x = unit(canonical_x(d))
            grasp = frame(src + 0.5 * unit(d), -unit(d), x)
            roll = lattice.ROTATIONS[after.rotations[i]] @ lattice.ROTATIONS[before.rotations[i]].T
            dock = frame(dst + 0.5 * unit(d_after), -unit(d_after), roll @ x)
            poses = {
                "pre_grasp": shifted(grasp, LATCH_CLEARANCE * unit(d)),
                "grasp": grasp,
                "p1": shifted(grasp, PULL_DISTANCE * unit(d)),
                "p2": shifted(dock, PULL_DISTANCE * unit(e)),
                "dock": dock,
                "post_dock": shifted(dock, LATCH_CLEARANCE * unit(d_after)),
            }
            grip = np.linalg.solve(grasp, module_pose(src, before.rotations[i]))
            keep = tuple(
                tuple(int(x) for x in c)
                for c in (src + lattice.FACE_NORMALS[d], dst, dst + lattice.FACE_NORMALS[e],
                          dst + lattice.FACE_NORMALS[d_after])
            )
            out.append(Transfer(i, d, poses, grip, keep))
    return out


def _reaches(bases: np.ndarray, poses: list[np.ndarray]) -> np.ndarray:
    """(F,) whether the closed-form IK reaches every one of the world tool ``poses`` from each
    foothold frame of ``bases`` (F, 4, 4), all in one IK batch (each pose's answer is its own:
    the batch changes none)."""
    local = np.linalg.solve(bases[:, None], np.stack(poses)[None])  # (F, P, 4, 4), as to_local
    near = np.all(np.linalg.norm(local[..., :3, 3], axis=-1) <= kin.REACH + 1e-9, axis=1)
    out = np.zeros(len(bases), dtype=bool)
    if near.any():
        reason = kin.inverse_kinematics_batch(local[near].reshape(-1, 4, 4))[2].reshape(-1, len(poses))
        out[near] = ~reason.any(axis=1)
    return out


def _grasp_lines(base, t: Transfer, local: dict, world: dict, dt: float) -> list:
    """Per IK branch of the pre-grasp pose from ``base``: ``(q_pre, approach, retreat)``, or the
    reason (str) it fails; HandlingError when the pre-grasp pose is out of reach. It depends on
    the grasp face only, so ``transfer_move`` asks once per foothold and grasp face."""
    first = kin.inverse_kinematics(local["pre_grasp"])
    if not first.reachable:
        raise HandlingError(f"grasp unreachable: {first.reason}")
    out = []
    for q_pre in first.solutions:
        try:
            approach = clear_line(local["pre_grasp"], local["grasp"], q_pre, dt, "approach", base, world["before"])
            retreat = clear_line(local["grasp"], local["p1"], approach[-1], dt, "pull-out", base, world["without"])
            out.append((q_pre, approach, retreat))
        except (traj.SegmentError, HandlingError) as err:
            out.append(str(err))
    return out


def _plan_transfer(base, t: Transfer, world: dict, carry_cells: list, scene: Scene):
    """Joint samples of each phase of transfer ``t`` from the foothold frame ``base``, or
    raise HandlingError. ``world`` holds the occupied cells ``before``, ``without`` (the
    carried module) and ``after``; ``carry_cells`` are the A* waypoint cells of a blocked carry;
    ``scene`` keeps ``_grasp_lines`` per module, foothold and grasp face (``Scene.grasps``) and
    the carry, dock and lift-off checks (``Scene.kept``)."""
    cells, dt, grasps, kept = world["without"], scene.dt, scene.grasps, scene.kept
    local = {name: to_local(base, pose) for name, pose in t.poses.items()}
    key = (t.module, base.tobytes(), t.grasp_dir)
    if key not in grasps:
        try:
            grasps[key] = _grasp_lines(base, t, local, world, dt)
        except HandlingError as err:
            grasps[key] = err
    if isinstance(grasps[key], HandlingError):
        raise grasps[key]
    last_error = "no IK branch"
    for branch in grasps[key]:
        if isinstance(branch, str):
            last_error = branch
            continue
        q_pre, approach, retreat = branch
        try:
            carry = _plan_carry(base, t, local, retreat[-1], cells, carry_cells, dt, kept)
            dock = kept(clear_line, local["p2"], local["dock"], carry[-1][-1], dt, "dock", base, cells)
            lift = kept(clear_line, local["dock"], local["post_dock"], dock[-1], dt, "lift-off", base, world["after"])
            return q_pre, approach, retreat, carry, dock, lift
        except (traj.SegmentError, HandlingError) as err:
            last_error = str(err)
    raise HandlingError(last_error)


def _plan_carry(base, t: Transfer, local, q_p1, cells, carry_cells, dt, kept) -> list[np.ndarray]:
    """Quintic joint segments from P1 to P2; through waypoint cells when the direct way hits.
    ``kept(fn, *args)`` answers ``fn(*args)`` (``Scene.kept``: the same carry checks come again
    for the approach directions of one grasp face)."""
    p2 = kin.inverse_kinematics(local["p2"])
    if not p2.reachable:
        raise HandlingError(f"carry: P2 unreachable: {p2.reason}")
    targets = sorted((kin.shift_rolls(q, q_p1) for q in p2.solutions), key=lambda q: np.max(np.abs(q - q_p1)))
    for q_p2 in targets:
        if kept(carry_clear, base, t.grip, q_p1, q_p2, cells):
            return [traj.joint_segment(q_p1, q_p2, dt)]
    # Blocked: hop through the free cells of the surface path, farthest clear hop first.
    waypoints = [kept(_waypoint_solutions, base, t.grip, c, cells) for c in carry_cells]
    q, segments, at = np.asarray(q_p1), [], -1
    while True:
        for q_p2 in targets:
            if kept(carry_clear, base, t.grip, q, q_p2, cells):
                segments.append(traj.joint_segment(q, q_p2, dt))
                return segments
        hop = None
        for w in range(len(waypoints) - 1, at, -1):
            for q_w in sorted((kin.shift_rolls(s, q) for s in waypoints[w]), key=lambda s: np.max(np.abs(s - q))):
                if kept(carry_clear, base, t.grip, q, q_w, cells):
                    hop = (w, q_w)
                    break
            if hop:
                break
        if hop is None:
            raise HandlingError("carry blocked: the module would hit the structure on every way to P2")
        at, q_w = hop
        segments.append(traj.joint_segment(q, q_w, dt))
        q = q_w


def _waypoint_solutions(base, grip, cell, cells) -> list[np.ndarray]:
    """IK solutions holding the module (``grip``: its pose in the tool frame) at ``cell`` in any
    lattice orientation with the tool on a side whose neighbouring cell is free."""
    occupied = {tuple(int(x) for x in c) for c in cells}
    release = np.linalg.inv(grip)
    tools = []
    for rotation in range(len(lattice.ROTATIONS)):
        tool = module_pose(cell, rotation) @ release
        tool_side = np.rint(2 * (tool[:3, 3] - cell)).astype(np.int64)
        if tuple(int(x) for x in np.asarray(cell) + tool_side) not in occupied:
            tools.append(to_local(base, tool))
    if not tools:
        return []
    return [q for result in kin.inverse_kinematics_each(np.stack(tools)) for q in result.solutions]


def _candidate_footholds(surf: surface.SurfaceMap, t: Transfer, dist: dict | None):
    """The faces a transfer ``t`` may start from: not on the module, not looking into a cell it
    needs free, within reach of its grasp, dock, P1 and P2 points and, with ``dist`` (hop
    distances on ``surf`` from where the arm stands), connected to the arm, nearest first."""
    keep = set(t.keep_clear)
    reach_points = [t.poses[n][:3, 3] for n in ("grasp", "dock", "p1", "p2")]
    out = []
    for f in surf.nodes:
        m, _ = surface.split_face_id(f)
        if m == t.module or surf.cell[f] in keep or (dist is not None and f not in dist):
            continue
        if any(np.linalg.norm(p - surf.centre[f]) > kin.REACH for p in reach_points):
            continue
        out.append(f)
    return sorted(out, key=lambda f: (dist[f], f)) if dist is not None else sorted(out)


def _arg_key(arg):
    """An argument of ``Scene.kept`` as part of a dict key: an array by dtype, shape and bytes."""
    return (arg.dtype.str, arg.shape, arg.tobytes()) if isinstance(arg, np.ndarray) else arg


class Scene:
    """What the transfers tried from one arm state on one structure share (``handle_move``: the
    move and its relays; ``handling.plans``: the move and the relays' own transfers): the surface
    map, occupied cells and ``StateReach``, per carried module the map and cells without it, the
    grasp lines (``_grasp_lines``), the carry, dock and lift-off checks (``kept``), the verdict of
    ``transfer_plans`` per action, one ``StepSearch`` and the walk to each foothold (its steps or
    why there are none). Each is a function of the structure and the arm state, so keeping it
    changes no answer."""

    def __init__(self, before: rules.State, arm: ArmState | None, dt: float):
        self.before, self.arm, self.dt = before, arm, dt
        self.grasps: dict = {}
        self.plans: dict = {}
        self._frames: dict = {}
        self._kept: dict = {}
        self._walks: dict = {}
        self._without: dict = {}

    def kept(self, fn, *args):
        """``fn(*args)`` of a pure function of the transfer planning (``carry_clear``,
        ``clear_line``, ``_waypoint_solutions``), kept per function and argument values (arrays
        by their bytes); an error it raised is raised again. The transfer options of one grasp
        face from one foothold (its approach directions) ask the same carry checks: on heldout-n64
        task 13, 7101 ``carry_clear`` calls of 8 ``handling.plans`` had 1813 distinct arguments."""
        key = (fn.__name__, *map(_arg_key, args))
        if key not in self._kept:
            try:
                self._kept[key] = (True, fn(*args))
            except (traj.SegmentError, HandlingError) as err:
                self._kept[key] = (False, err)
        ok, value = self._kept[key]
        if not ok:
            raise value
        return value

    def frame(self, face: int) -> np.ndarray:
        """``geometry.foothold_frame`` of ``face`` on ``surf`` (kept)."""
        if face not in self._frames:
            self._frames[face] = foothold_frame(self.surf, face)
        return self._frames[face]

    @functools.cached_property
    def reach(self) -> StateReach:
        return StateReach(self.before.positions, self.before.rotations)

    @functools.cached_property
    def surf(self) -> surface.SurfaceMap:
        return surface.build_surface_map(self.before.positions, self.before.rotations)

    @functools.cached_property
    def cells(self) -> np.ndarray:
        return self.before.positions.astype(np.float64)

    @functools.cached_property
    def search(self) -> StepSearch:
        """The step search from the arm, searched only where a walk along the path fails."""
        return StepSearch(self.arm, self.surf, self.cells, self.dt)

    def without(self, i: int) -> tuple[surface.SurfaceMap, np.ndarray]:
        """The surface map and the occupied cells of the structure without module ``i``."""
        if i not in self._without:
            positions, rotations = self.before.positions, self.before.rotations
            self._without[i] = (surface.build_surface_map(positions, rotations, removed=(i,)),
                                np.delete(positions, i, axis=0).astype(np.float64))
        return self._without[i]

    def failed_walk(self, goal: int) -> str | None:
        """Why ``walk(goal)`` fails if it has been asked and failed, else None."""
        steps = self._walks.get(goal)
        return steps if isinstance(steps, str) else None

    def walk(self, goal: int) -> list:
        """``walking.plan_walk`` from the arm to foothold ``goal`` (kept), or HandlingError."""
        if goal not in self._walks:
            try:
                self._walks[goal] = plan_walk(self.arm, self.surf, self.cells, goal, self.dt, search=self.search)
            except HandlingError as err:
                self._walks[goal] = str(err)
        steps = self._walks[goal]
        if isinstance(steps, str):
            raise HandlingError(steps)
        return steps


def _planned_transfers(task: Task, before: rules.State, action, scene: Scene, dist: dict | None, reasons: Counter):
    """The transfers of ``action`` that plan from a foothold, in the order ``transfer_move``
    tries them: ``(after, t, foothold, (q_pre, approach, retreat, carry, dock, lift))``, the
    footholds as ``_candidate_footholds`` with ``dist``; a foothold whose walk ``scene`` knows to
    fail is skipped. Each failure's reason is counted in ``reasons``."""
    i, j, k, _r = action
    after = rules.apply(task, before, action)
    axis = rules.docking_direction(before, j, k)
    surf_before = scene.surf
    surf_without, without = scene.without(i)
    world = {"before": scene.cells, "without": without, "after": after.positions.astype(np.float64)}
    carry_cells = carry_waypoints(surf_without, before, i, j, k)
    for t in _transfer_options(before, after, i, axis):
        footholds = _candidate_footholds(surf_before, t, dist)
        if not footholds:
            continue
        bases = np.stack([scene.frame(f) for f in footholds])
        reached = _reaches(bases, [t.poses[n] for n in ("pre_grasp", "grasp", "p1", "p2", "dock", "post_dock")])
        for f, base, reaches in zip(footholds, bases, reached):
            if not reaches:
                reasons["ends out of reach"] += 1
                continue
            failed_walk = scene.failed_walk(f)
            if failed_walk is not None:  # the walk there is known to fail: skip planning the transfer
                key = failed_walk.split(":")[0]
                reasons[key] += 1
                continue
            try:
                planned = _plan_transfer(base, t, world, carry_cells, scene)
            except HandlingError as err:
                key = str(err).split(":")[0]
                reasons[key] += 1
                continue
            yield after, t, f, planned


#: The sample period of the transfers ``transfer_plans`` plans (``handling.execute_plan``'s default).
PLANNING_DT = 0.05


def transfer_plans(task: Task, before: rules.State, action, scene: Scene | None = None) -> bool:
    """Whether some foothold plans the whole transfer of ``action`` (key poses, grasp lines,
    carry, dock, lift-off), wherever the arm stands: ``transfer_move`` without the walk there
    and the move to the pre-grasp pose, so a necessary condition of it that does not depend on
    the arm. ``scene``: a ``Scene`` of ``before`` (its arm unused) to share, or None; it keeps the
    verdict (``Scene.plans``)."""
    scene = Scene(before, None, PLANNING_DT) if scene is None else scene
    action = tuple(int(x) for x in action)
    if action not in scene.plans:
        scene.plans[action] = scene.reach.feasible(action) and \
            next(_planned_transfers(task, before, action, scene, None, Counter()), None) is not None
    return scene.plans[action]


class Scenes:
    """``Scene`` objects without an arm (``PLANNING_DT``, as ``transfer_plans`` makes) per structure, the
    last ``size`` asked kept: ``handling.plans`` asks the transfers of a move and of its relays
    from one structure, and a search asks several moves from one state
    (``feasibility.ArmAwareModel.confirmed``)."""

    def __init__(self, size: int = 32):
        self.size = size
        self._scenes: dict = {}

    def of(self, state: rules.State) -> Scene:
        key = (_arg_key(np.asarray(state.positions)), _arg_key(np.asarray(state.rotations)))
        scene = self._scenes.pop(key, None)
        if scene is None:
            scene = Scene(state, None, PLANNING_DT)
            if len(self._scenes) >= self.size:
                del self._scenes[next(iter(self._scenes))]
        self._scenes[key] = scene
        return scene


#: Largest structure on which ``transfer_move`` takes the first foothold that plans, whatever
#: the arm can walk to from there afterwards; above it a foothold that strands the arm
#: (``strands``) is taken only where no other plans (heldout-n64 task 5: after its first move
#: the arm could walk to 9 faces of 214 and every later move failed).
KEEP_WALKABLE_ABOVE = 16
#: Faces (the foothold included) an arm must be able to walk to after a transfer not to be
#: stranded (task 5's pocket: 9; the other footholds of its first move reached 16 in at most
#: three breadth-first expansions, about 1 s).
MIN_WALKABLE_FACES = 16


def strands(arm: ArmState, after: rules.State, dt: float) -> bool:
    """Whether ``arm``, standing where a transfer left it on the structure ``after``, can walk
    to fewer than ``MIN_WALKABLE_FACES`` faces (``walking.StepSearch``, searched only that far)."""
    surf = surface.build_surface_map(after.positions, after.rotations)
    search = StepSearch(arm, surf, after.positions.astype(np.float64), dt)
    return not search.reaches(MIN_WALKABLE_FACES)


def transfer_move(task: Task, before: rules.State, action, arm: ArmState, rec: Recorder, move: int, report: MoveReport,
                  release_phase: str = "release", scene: Scene | None = None):
    """Execute one grasp-carry-release of ``action`` from a single foothold, walking there first;
    the release is recorded as ``release_phase`` (``relay`` when the module is only put down).
    The footholds are tried nearest first; above ``KEEP_WALKABLE_ABOVE`` modules one after which
    the arm ``strands`` (checked once per foothold face) is kept aside and taken only if no other
    works. ``scene``: the ``Scene`` of ``before`` and ``arm`` (with ``rec.dt``) kept by the caller
    for other transfers from there, or None for a new one."""
    if not StateReach(before.positions, before.rotations).feasible(action):  # a necessary condition
        raise HandlingError("no single foothold reaches grasp and dock (ends out of reach: no free face reaches "
                            "all six key poses)")
    scene = Scene(before, arm, rec.dt) if scene is None else scene
    reasons: Counter[str] = Counter()
    dist = surface.hop_distances(scene.surf, arm.face)
    keep_walkable = task.n_modules > KEEP_WALKABLE_ABOVE
    stranding: dict[int, bool] = {}
    aside = None
    for after, t, f, planned in _planned_transfers(task, before, action, scene, dist, reasons):
        try:
            steps = scene.walk(f)
            arm_there = walked(arm, steps)
            to_pre = free_move(arm_there.frame, arm_there.q, planned[0], scene.cells, rec.dt)
        except HandlingError as err:
            key = str(err).split(":")[0]
            reasons[key] += 1
            continue
        chosen = (after, t, f, planned, steps, to_pre)
        if keep_walkable:
            if f not in stranding:
                stranding[f] = strands(dataclasses.replace(arm_there, q=planned[5][-1]), after, rec.dt)
            if stranding[f]:
                aside = aside or chosen
                continue
        return _record_transfer(before, action, arm, rec, move, report, release_phase, *chosen)
    if aside is not None:
        return _record_transfer(before, action, arm, rec, move, report, release_phase, *aside)
    tried = ", ".join(f"{k} {v}" for k, v in sorted(reasons.items())) or "no candidate foothold in reach"
    raise HandlingError(f"no single foothold reaches grasp and dock ({tried})")


def _record_transfer(before: rules.State, action, arm: ArmState, rec: Recorder, move: int, report: MoveReport,
                     release_phase: str, after: rules.State, t: Transfer, f: int, planned: tuple, steps: list,
                     to_pre: np.ndarray):
    """Record the walk to foothold ``f`` and the transfer ``planned`` there (``transfer_move``);
    the arm standing there after the lift-off and the structure ``after``."""
    i = action[0]
    q_pre, approach, retreat, carry, dock, lift = planned
    arm = record_walk(arm, steps, rec, move)
    report.walking_steps += len(steps)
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


def carry_waypoints(surf_without, before: rules.State, i: int, j: int, k: int) -> list:
    """Free cells of the A* face path from a face that ``i`` touched to the target face."""
    starts = surf_without.faces_into(before.positions[i])
    goal = surface.face_id(j, k)
    if not starts or goal not in surf_without.direction:
        return []
    path = surface.shortest_path(surf_without, starts[0], goal)
    return [] if path is None else surface.path_cells(surf_without, path)[1:-1]
