"""Arm trajectories sampled at a fixed time step: quintic joint segments (paper eq. 6) and
straight-line Cartesian segments solved by IK at every sample.

A segment's samples are at ``t = dt, 2 dt, ..., T`` (its start is the previous segment's last
sample), so segments concatenate without repeats; ``T`` is a whole number of steps, long
enough that no joint exceeds ``MAX_JOINT_SPEED`` or ``MAX_JOINT_ACCEL``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from reconfig.arm import kinematics as kin

#: Peak speed and acceleration of a rest-to-rest quintic over unit distance and unit time.
QUINTIC_PEAK_SPEED = 15.0 / 8.0
QUINTIC_PEAK_ACCEL = 10.0 / np.sqrt(3.0)
#: A straight line on which some joint turns more than this (rad) runs too near a singularity.
MAX_LINE_JOINT_TRAVEL = np.pi / 2
#: A straight line that the joint limits let the arm follow only this slowly (s) is refused:
#: some joint reverses sharply on it (it passes near a singularity).
MAX_LINE_DURATION = 60.0


class SegmentError(ValueError):
    """The arm cannot follow a segment; the message says where and why."""


def quintic(q0, q1, duration: float, t):
    """Rest-to-rest quintic from ``q0`` to ``q1``: positions, velocities, accelerations at ``t``.

    Zero velocity and acceleration at both ends; ``t`` (M,) gives arrays (M, D).
    """
    q0, q1 = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
    tau = np.clip(np.asarray(t, dtype=np.float64) / duration, 0.0, 1.0)[:, None]
    delta = (q1 - q0)[None, :]
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration
    dds = (60 * tau - 180 * tau**2 + 120 * tau**3) / duration**2
    return q0 + s * delta, ds * delta, dds * delta


def quintic_duration(q0, q1, max_speed=kin.MAX_JOINT_SPEED, max_accel=kin.MAX_JOINT_ACCEL) -> float:
    """Shortest duration of a quintic from ``q0`` to ``q1`` within the speed and accel limits."""
    delta = np.abs(np.asarray(q1, dtype=np.float64) - np.asarray(q0, dtype=np.float64))
    by_speed = QUINTIC_PEAK_SPEED * delta / max_speed
    by_accel = np.sqrt(QUINTIC_PEAK_ACCEL * delta / max_accel)
    return float(np.max(np.maximum(by_speed, by_accel), initial=0.0))


def _steps(duration: float, dt: float) -> int:
    return max(1, int(np.ceil(duration / dt - 1e-9)))


def joint_segment(q0, q1, dt: float) -> np.ndarray:
    """Samples (n, 5) of the quintic from ``q0`` to ``q1``, timed by the joint limits."""
    if not (kin.within_limits(q0) and kin.within_limits(q1)):
        raise SegmentError("joint segment: an end point is outside the joint limits")
    n = _steps(quintic_duration(q0, q1), dt)
    q, _, _ = quintic(q0, q1, n * dt, dt * np.arange(1, n + 1))
    return q


def _line_poses(start: np.ndarray, end: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Poses (M, 4, 4) along the straight line from ``start`` to ``end`` at fractions ``s``."""
    s = np.clip(s, 0.0, 1.0)  # the quintic time scaling may overshoot 1 by a rounding error
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([start[:3, :3], end[:3, :3]])))
    poses = np.tile(np.eye(4), (len(s), 1, 1))
    poses[:, :3, :3] = slerp(s).as_matrix()
    poses[:, :3, 3] = start[:3, 3] + s[:, None] * (end[:3, 3] - start[:3, 3])
    return poses


def _solve_along(poses: np.ndarray, q_start: np.ndarray, where: str) -> np.ndarray:
    q, reason, m = kin.solve_path(poses, q_start)
    if q is None:
        raise SegmentError(f"{where}: {reason} at {m}/{len(poses) - 1} of the line")
    return q


def cartesian_segment(start, end, q_start, dt: float, where: str = "line") -> np.ndarray:
    """Samples (n, 5) moving the tool on the straight line from pose ``start`` to ``end``
    (base frame, orientation by slerp) with a quintic time scaling; IK at every sample, on
    the branch nearest the previous sample, starting from ``q_start``.

    The duration grows until the sampled joint speeds and accelerations are within limits;
    SegmentError if a sample is unreachable, some joint turns more than
    ``MAX_LINE_JOINT_TRAVEL`` or the line would take longer than ``MAX_LINE_DURATION`` (it
    passes near a singularity or the branch jumps).
    """
    start, end = np.asarray(start, dtype=np.float64), np.asarray(end, dtype=np.float64)
    if kin.pose_error(kin.forward_kinematics(q_start), start) > 1e-6:
        raise SegmentError(f"{where}: q_start is not at the start pose")
    fine = np.linspace(0.0, 1.0, 129)
    path = _solve_along(_line_poses(start, end, fine), q_start, where)
    travel = np.abs(np.diff(path, axis=0)).sum(axis=0)
    if travel.max() > MAX_LINE_JOINT_TRAVEL:
        raise SegmentError(f"{where}: the line passes near a singularity (a joint turns {travel.max():.2f} rad)")
    dq = np.max(np.abs(np.diff(path, axis=0)), axis=0) * (len(fine) - 1)
    ddq = np.max(np.abs(np.diff(path, 2, axis=0)), axis=0) * (len(fine) - 1) ** 2
    # q' = dq/ds, q'' = d2q/ds2: speed |q'| sdot, acceleration |q''| sdot^2 + |q'| sddot.
    by_speed = QUINTIC_PEAK_SPEED * dq / kin.MAX_JOINT_SPEED
    by_accel = np.sqrt((ddq * QUINTIC_PEAK_SPEED**2 + dq * QUINTIC_PEAK_ACCEL) / kin.MAX_JOINT_ACCEL)
    duration = float(np.max(np.maximum(by_speed, by_accel)))
    for _attempt in range(3):
        if duration > MAX_LINE_DURATION:
            raise SegmentError(f"{where}: the line passes near a singularity (it would take {duration:.0f} s)")
        n = _steps(duration, dt)
        s, _, _ = quintic([0.0], [1.0], n * dt, dt * np.arange(1, n + 1))
        q = _solve_along(_line_poses(start, end, s[:, 0]), q_start, where)
        full = np.vstack([q_start, q])
        speed = np.max(np.abs(np.diff(full, axis=0)) / dt / kin.MAX_JOINT_SPEED)
        accel = np.max(np.abs(np.diff(full, 2, axis=0)) / dt**2 / kin.MAX_JOINT_ACCEL, initial=0.0)
        ratio = max(speed, np.sqrt(accel))
        if ratio <= 1.0 + 1e-9:
            return q
        duration = n * dt * ratio * 1.05
    raise SegmentError(f"{where}: cannot time the line within the joint speed limits")


def sample_velocities(q: np.ndarray, dt: float) -> np.ndarray:
    """Finite-difference joint speeds (T-1, 5) of a sampled trajectory."""
    return np.diff(np.asarray(q), axis=0) / dt
