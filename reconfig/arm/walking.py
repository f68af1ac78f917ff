"""Walking end over end along the A* face path of the surface map, latching the free end on
the farthest face of the path within reach, then swapping base and tool. Where no face of the
path beyond the current one can be latched, the arm steps off the path to another face within
reach, nearest the goal on the surface map first (a farther foothold), and walks on from there
along a new path, at most ``MAX_DETOURS`` times. Where that fails too (the arm can be cornered:
every face near the path out of reach from where it stands), a breadth-first search over
walking steps (``StepSearch``: fewest steps first, any face within reach) finds a way if one
exists."""

from __future__ import annotations

import collections
import dataclasses

import numpy as np

from reconfig.arm import kinematics as kin
from reconfig.arm import surface
from reconfig.arm import trajectory as traj
from reconfig.arm.collision import HandlingError, clear_line, free_move
from reconfig.arm.constants import LATCH_CLEARANCE
from reconfig.arm.geometry import foothold_frame, latch_pose, swap_ends, to_local
from reconfig.arm.recorder import ArmState, Recorder

#: Steps off the face path (to a farther foothold within reach) a walk may take.
MAX_DETOURS = 3
#: Faces tried for one such step, nearest the goal first.
DETOUR_FACES = 8


def walk(arm: ArmState, surf: surface.SurfaceMap, cells: np.ndarray, goal: int, rec: Recorder,
         move: int, max_detours: int = MAX_DETOURS, search: StepSearch | None = None,
         breadth_first: bool = True) -> tuple[ArmState, int]:
    """Walk end over end to foothold ``goal`` along the A* face path on the structure at
    ``cells`` (whose map is ``surf``); returns the new arm state and the number of steps. Each
    step latches on the farthest path face the arm reaches without hitting the structure; where
    there is none, on another face within reach nearer the goal (``max_detours`` times). Where
    that fails (and ``breadth_first``), the steps of a ``StepSearch`` from ``arm`` (``search``,
    kept by the caller for other goals from the same arm state, or a new one) reach the goal if
    any sequence does. ``plan_walk`` finds the steps, ``record_walk`` records them."""
    steps = plan_walk(arm, surf, cells, goal, rec.dt, max_detours, search, breadth_first)
    return record_walk(arm, steps, rec, move), len(steps)


def plan_walk(arm: ArmState, surf: surface.SurfaceMap, cells: np.ndarray, goal: int, dt: float,
              max_detours: int = MAX_DETOURS, search: StepSearch | None = None,
              breadth_first: bool = True) -> list:
    """The steps of ``walk`` without recording them: ``[(arm before, face, step), ...]``, or
    HandlingError. A function of its arguments (``search`` only saves work), so a caller may keep
    the answer for the same arm state, structure and goal."""
    if arm.face == goal:
        return []
    try:
        return _walk_path(arm, surf, cells, goal, dt, max_detours)
    except HandlingError as err:
        if not breadth_first:
            raise
        search = StepSearch(arm, surf, cells, dt) if search is None else search
        steps = search.steps_to(goal)
        if steps is None:
            raise HandlingError(f"{err}; no sequence of steps reaches it ({len(search.reached)} faces reachable, "
                                f"{search.tests} steps tried)") from None
    return steps


def record_walk(arm: ArmState, steps: list, rec: Recorder, move: int) -> ArmState:
    """Record the steps of ``plan_walk`` from ``arm``; the arm standing at the end."""
    for here, face, step in steps:
        arm = _record_step(here, face, step, rec, move)
    return arm


def walked(arm: ArmState, steps: list) -> ArmState:
    """The arm standing at the end of the steps of ``plan_walk`` from ``arm``."""
    return _stepped(steps[-1][2]) if steps else arm


def _walk_path(arm: ArmState, surf, cells, goal: int, dt: float, max_detours: int) -> list:
    """``plan_walk`` along the face path and its detours only."""
    path = surface.shortest_path(surf, arm.face, goal)
    if path is None:
        raise HandlingError(f"walking: no surface path from face {arm.face} to face {goal}")
    at, steps, detours, visited = 0, [], 0, {arm.face}
    to_goal = None
    while path[at] != goal:
        step = None
        for nxt in range(len(path) - 1, at, -1):
            step = _try_step(arm, surf, cells, path[nxt], dt)
            if step is not None:
                at = nxt
                break
        if step is None:
            if detours == max_detours:
                raise HandlingError(f"walking: no face of the path beyond face {path[at]} is within reach "
                                    f"({detours} steps off the path taken)")
            to_goal = surface.hop_distances(surf, goal) if to_goal is None else to_goal
            face, step = _detour(arm, surf, cells, path[at], to_goal, visited, dt)
            if step is None:
                raise HandlingError(f"walking: no face of the path beyond face {path[at]} is within reach, "
                                    f"nor another face nearer face {goal} ({detours} steps off the path taken)")
            detours += 1
            path, at = surface.shortest_path(surf, face, goal), 0
        visited.add(path[at])
        steps.append((arm, path[at], step))
        arm = _stepped(step)
    return steps


def _record_step(arm: ArmState, face: int, step, rec: Recorder, move: int) -> ArmState:
    """Record one step of ``_try_step`` from ``arm`` onto ``face``; the arm standing there."""
    to_pre, latch, swapped, lift = step
    rec.add(to_pre, "walk", arm, -1, move)
    rec.add(latch, "walk", arm, -1, move)
    rec.event("walk", move, -1, **{"from": arm.face, "to": face})
    rec.hold(dataclasses.replace(arm, q=latch[-1]), "walk", -1, move)  # the free end latches
    rec.hold(swapped, "walk", -1, move)  # the old base unlatches: the ends have swapped
    rec.add(lift, "walk", swapped, -1, move)
    return _stepped(step)


def _stepped(step) -> ArmState:
    """The arm standing on the new face after a step of ``_try_step``."""
    return dataclasses.replace(step[2], q=step[3][-1])


class StepSearch:
    """Breadth-first search over walking steps from one arm state on one structure: each face
    within reach of a face stood on, nearest first, that ``_try_step`` can latch is reached in
    one more step. ``steps_to`` searches only as far as a goal needs and keeps what it found,
    so one search serves every foothold that a transfer tries from the same arm state."""

    def __init__(self, arm: ArmState, surf: surface.SurfaceMap, cells: np.ndarray, dt: float):
        self.surf, self.cells, self.dt = surf, cells, dt
        self.reached = {arm.face: (arm, None)}  # face -> (arm standing there, (previous face, step))
        self.frontier = collections.deque([arm.face])
        self.tests = 0

    def steps_to(self, goal: int) -> list | None:
        """``[(arm before, face, step), ...]`` from the start to ``goal``, fewest steps; None if
        no sequence of steps reaches it."""
        while goal not in self.reached and self.frontier:
            self._expand(self.frontier.popleft())
        if goal not in self.reached:
            return None
        out, face = [], goal
        while self.reached[face][1] is not None:
            previous, step = self.reached[face][1]
            out.append((self.reached[previous][0], face, step))
            face = previous
        return out[::-1]

    def reaches(self, count: int) -> bool:
        """Whether at least ``count`` faces (the start included) can be stood on by walking:
        searches only until it knows."""
        while len(self.reached) < count and self.frontier:
            self._expand(self.frontier.popleft())
        return len(self.reached) >= count

    def _expand(self, face: int) -> None:
        arm = self.reached[face][0]
        here = arm.frame[:3, 3]
        near = [(float(np.linalg.norm(self.surf.centre[f] - here)), f) for f in self.surf.nodes
                if f not in self.reached]
        for distance, f in sorted(near):
            if distance > kin.REACH:
                break
            self.tests += 1
            step = _try_step(arm, self.surf, self.cells, f, self.dt)
            if step is not None:
                self.reached[f] = (_stepped(step), (face, step))
                self.frontier.append(f)


def _detour(arm: ArmState, surf, cells, stuck: int, to_goal: dict, visited: set, dt: float):
    """A step from the arm's base onto a face off the path: the faces within reach not yet
    stood on, fewer hops from the goal than ``stuck`` first (then the nearest to it in space),
    at most ``DETOUR_FACES`` tried; ``(face, step)`` or ``(None, None)``."""
    here = arm.frame[:3, 3]
    faces = [f for f in surf.nodes if f not in visited and f in to_goal and f != stuck
             and np.linalg.norm(surf.centre[f] - here) <= kin.REACH]
    faces.sort(key=lambda f: (to_goal[f], float(np.linalg.norm(surf.centre[f] - here)), f))
    for face in faces[:DETOUR_FACES]:
        step = _try_step(arm, surf, cells, face, dt)
        if step is not None:
            return face, step
    return None, None


def _try_step(arm: ArmState, surf, cells, face: int, dt: float):
    """One walking step onto ``face``: the samples to above it, the latching line, the arm
    with its ends swapped, and the old base end's lift-off line; None if it cannot."""
    pre = to_local(arm.frame, latch_pose(surf, face, LATCH_CLEARANCE))
    pre_q, _ = kin.nearest_solution(pre, arm.q)
    if pre_q is None:
        return None
    try:
        latch = clear_line(pre, to_local(arm.frame, latch_pose(surf, face)), pre_q, dt, "latch", arm.frame, cells)
        swapped = ArmState(face, foothold_frame(surf, face), swap_ends(latch[-1]))
        here = kin.forward_kinematics(swapped.q)
        lift = to_local(swapped.frame, latch_pose(surf, arm.face, LATCH_CLEARANCE))
        lift = clear_line(here, lift, swapped.q, dt, "walking lift-off", swapped.frame, cells)
        to_pre = free_move(arm.frame, arm.q, pre_q, cells, dt)
    except (traj.SegmentError, HandlingError):
        return None
    return to_pre, latch, swapped, lift
