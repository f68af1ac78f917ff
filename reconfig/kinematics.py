"""Kinematics of the symmetric walking 5-DOF assembly arm of DESIGN "The assembly arm".

Tool pose in the base frame (paper eq. 4)::

    T(q) = Rz(q1) Tz(L1) Ry(q2) Tz(L2) Ry(q3) Tz(L3) Ry(q4) Tz(L4) Rz(q5)

The inverse (paper eq. 5, here in closed form) exists only when the tool axis lies in the
arm's plane, the vertical plane through the base z axis that J1 turns: a 5-DOF arm cannot
reach every orientation. Up to four branches: shoulder ``front``/``back`` (q1 or q1 + pi)
times elbow ``up``/``down`` (sign of q3). Roll joints J1 and J5 span more than one turn, so
``nearest_solution`` also picks the 2*pi shift of each roll angle nearest the previous
configuration.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np

#: Link lengths L1..L4 in module edges.
LINKS = np.array([1.0, 1.5, 1.5, 1.0])
L1, L2, L3, L4 = (float(x) for x in LINKS)
#: Longest reach of the tool from the base frame origin (arm straight).
REACH = float(LINKS.sum())
#: Joint limits (5, 2) in radians: roll joints J1, J5 two turns, pitch joints J2..J4 +-150 deg.
JOINT_LIMITS = np.array(
    [[-2 * np.pi, 2 * np.pi]] + [[-5 * np.pi / 6, 5 * np.pi / 6]] * 3 + [[-2 * np.pi, 2 * np.pi]]
)
#: Joint velocity (rad/s) and acceleration (rad/s^2) limits used to time trajectories.
MAX_JOINT_SPEED = np.full(5, 0.3)
MAX_JOINT_ACCEL = np.full(5, 0.6)
ROLL_JOINTS = (0, 4)
BRANCHES = tuple(itertools.product(("front", "back"), ("up", "down")))

_POSE_TOL = 1e-6
_LIMITS = JOINT_LIMITS.tolist()


def rot_z(angle) -> np.ndarray:
    """Homogeneous rotations about z, shape (..., 4, 4)."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(np.shape(angle) + (4, 4))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = c, -s, s, c
    out[..., 2, 2] = out[..., 3, 3] = 1.0
    return out


def rot_y(angle) -> np.ndarray:
    """Homogeneous rotations about y, shape (..., 4, 4)."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(np.shape(angle) + (4, 4))
    out[..., 0, 0], out[..., 0, 2], out[..., 2, 0], out[..., 2, 2] = c, s, -s, c
    out[..., 1, 1] = out[..., 3, 3] = 1.0
    return out


def trans_z(length: float) -> np.ndarray:
    out = np.eye(4)
    out[2, 3] = length
    return out


def rot_x_pi() -> np.ndarray:
    """Half turn about x: flips z and y (the base frame of a swapped arm end)."""
    return np.diag([1.0, -1.0, -1.0, 1.0])


def forward_kinematics(q) -> np.ndarray:
    """Tool pose (4, 4) in the base frame for joint angles ``q`` (5,); batched over (..., 5)."""
    q = np.asarray(q, dtype=np.float64)
    t = rot_z(q[..., 0]) @ trans_z(L1)
    for joint, length in zip((1, 2, 3), (L2, L3, L4)):
        t = t @ rot_y(q[..., joint]) @ trans_z(length)
    return t @ rot_z(q[..., 4])


def within_limits(q, tol: float = 1e-9) -> np.ndarray:
    """Whether joint angles (..., 5) respect ``JOINT_LIMITS``."""
    q = np.asarray(q)
    return np.all((q >= JOINT_LIMITS[:, 0] - tol) & (q <= JOINT_LIMITS[:, 1] + tol), axis=-1)


def pose_error(a: np.ndarray, b: np.ndarray) -> float:
    """Largest absolute difference between two homogeneous transforms."""
    return float(np.abs(np.subtract(a, b)).max())


@dataclasses.dataclass(frozen=True)
class IKResult:
    """All branches of the inverse that respect the joint limits, or why there is none.

    ``solutions`` (B, 5) with roll angles in (-pi, pi]; ``branches[b]`` names branch b as
    (shoulder, elbow); ``reason`` is None when B > 0.
    """

    solutions: np.ndarray
    branches: tuple[tuple[str, str], ...]
    reason: str | None

    @property
    def reachable(self) -> bool:
        return self.reason is None


def _wrap(angle: float) -> float:
    return math.pi - (math.pi - angle) % (2 * math.pi)


def _tool_pose(q) -> np.ndarray:
    """``forward_kinematics`` of one configuration in closed form (planar chain in J1's plane)."""
    q1, q2, q3, q4, q5 = (float(x) for x in q)
    a2, a3, a4 = q2, q2 + q3, q2 + q3 + q4
    radial = L2 * math.sin(a2) + L3 * math.sin(a3) + L4 * math.sin(a4)
    height = L1 + L2 * math.cos(a2) + L3 * math.cos(a3) + L4 * math.cos(a4)
    c1, s1, c4, s4, c5, s5 = math.cos(q1), math.sin(q1), math.cos(a4), math.sin(a4), math.cos(q5), math.sin(q5)
    # Rz(q1) Ry(a4) Rz(q5)
    return np.array([
        [c1 * c4 * c5 - s1 * s5, -c1 * c4 * s5 - s1 * c5, c1 * s4, radial * c1],
        [s1 * c4 * c5 + c1 * s5, -s1 * c4 * s5 + c1 * c5, s1 * s4, radial * s1],
        [-s4 * c5, s4 * s5, c4, height],
        [0.0, 0.0, 0.0, 1.0],
    ])


def inverse_kinematics(target, q1_hint: float = 0.0, plane_tol: float = 1e-7) -> IKResult:
    """Closed-form inverse of ``forward_kinematics`` for a tool pose (4, 4) in the base frame.

    ``q1_hint`` fixes J1 in the degenerate case where wrist and tool axis both lie on the base
    z axis (J1 and J5 then turn the same way and only their sum matters).
    """
    target = np.asarray(target, dtype=np.float64)
    ax, ay, az = (float(x) for x in target[:3, 2])
    wx, wy, wz = (float(target[c, 3]) - L4 * a for c, a in zip(range(3), (ax, ay, az)))
    horizontal = math.hypot(wx, wy)
    if horizontal > 1e-9:
        q1_front = math.atan2(wy, wx)
    elif math.hypot(ax, ay) > 1e-9:
        q1_front = math.atan2(ay, ax)
    else:
        q1_front = float(q1_hint)
    c, s = math.cos(q1_front), math.sin(q1_front)
    if abs(c * ay - s * ax) > plane_tol or abs(c * wy - s * wx) > plane_tol:
        return IKResult(np.zeros((0, 5)), (), "orientation: the tool axis is not in the arm's plane")
    reach = math.hypot(horizontal, wz - L1)
    cos_elbow = (reach**2 - L2**2 - L3**2) / (2 * L2 * L3)
    if abs(cos_elbow) > 1 + 1e-12:
        return IKResult(np.zeros((0, 5)), (), f"out of reach: wrist {reach:.3f} from the shoulder")
    elbow = math.acos(min(1.0, max(-1.0, cos_elbow)))
    rot = target[:3, :3]
    solutions, branches = [], []
    for shoulder, elbow_name in BRANCHES:
        sign = 1.0 if shoulder == "front" else -1.0
        q1 = q1_front if shoulder == "front" else q1_front + math.pi
        u, v = sign * (c * wx + s * wy), wz - L1
        q3 = elbow if elbow_name == "up" else -elbow
        q2 = math.atan2(u, v) - math.atan2(L3 * math.sin(q3), L2 + L3 * math.cos(q3))
        phi = math.atan2(sign * (c * ax + s * ay), az)
        q4 = phi - q2 - q3
        # Rz(q5) = Ry(-phi) Rz(-q1) R: its first column is (cos q5, sin q5, 0).
        c1, s1 = sign * c, sign * s
        x_row0 = math.cos(phi) * (c1 * rot[0, 0] + s1 * rot[1, 0]) - math.sin(phi) * rot[2, 0]
        x_row1 = -s1 * rot[0, 0] + c1 * rot[1, 0]
        q5 = math.atan2(x_row1, x_row0)
        q = np.array([_wrap(q1), _wrap(q2), q3, _wrap(q4), _wrap(q5)])
        if pose_error(_tool_pose(q), target) > _POSE_TOL:
            continue  # only when the two pitch joints sit in a singular stretch
        if all(lo - 1e-9 <= x <= hi + 1e-9 for x, (lo, hi) in zip(q.tolist(), _LIMITS)):
            solutions.append(q)
            branches.append((shoulder, elbow_name))
    if not solutions:
        return IKResult(np.zeros((0, 5)), (), "joint limits: every branch exceeds a joint limit")
    unique, names = [], []
    for q, b in zip(solutions, branches):
        if not any(float(np.max(np.abs(q - u))) < 1e-12 for u in unique):
            unique.append(q)
            names.append(b)
    return IKResult(np.stack(unique), tuple(names), None)


def shift_rolls(q: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """``q`` with J1 and J5 moved by whole turns to lie nearest ``q_ref`` within the limits."""
    q = np.array(q, dtype=np.float64)
    for j in ROLL_JOINTS:
        lo, hi = (float(x) for x in JOINT_LIMITS[j])
        turns = round((float(q_ref[j]) - q[j]) / (2 * math.pi))
        best = None
        for n in (turns - 1, turns, turns + 1):
            cand = q[j] + 2 * math.pi * n
            if lo - 1e-12 <= cand <= hi + 1e-12 and (best is None or abs(cand - q_ref[j]) < abs(best - q_ref[j])):
                best = cand
        q[j] = best
    return q


def nearest_solution(target, q_ref) -> tuple[np.ndarray | None, str | None]:
    """The branch of the inverse nearest ``q_ref`` (max joint difference), or (None, reason)."""
    q_ref = np.asarray(q_ref, dtype=np.float64)
    result = inverse_kinematics(target, q1_hint=float(q_ref[0]))
    if not result.reachable:
        return None, result.reason
    shifted = [shift_rolls(q, q_ref) for q in result.solutions]
    best = min(shifted, key=lambda q: float(np.max(np.abs(q - q_ref))))
    return best, None
