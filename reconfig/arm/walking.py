"""Walking end over end along the A* face path of the surface map, latching the free end on
the farthest face of the path within reach, then swapping base and tool."""

from __future__ import annotations

import dataclasses

import numpy as np

from reconfig.arm import kinematics as kin
from reconfig.arm import surface
from reconfig.arm import trajectory as traj
from reconfig.arm.collision import HandlingError, clear_line, free_move
from reconfig.arm.constants import LATCH_CLEARANCE
from reconfig.arm.geometry import foothold_frame, latch_pose, swap_ends, to_local
from reconfig.arm.recorder import ArmState, Recorder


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
