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


def joint_positions(q) -> np.ndarray:
    """Positions (..., 5, 3) in the base frame of the base, J2, J3, J4 (the wrist) and the tool
    interface, for joint angles (..., 5): the link L_k runs from point k-1 to point k."""
    q = np.asarray(q, dtype=np.float64)
    pitch = np.cumsum(q[..., 1:4], axis=-1)  # absolute angle of L2, L3, L4 from the base z axis
    radial = np.concatenate([np.zeros(q.shape[:-1] + (2,)), np.cumsum(LINKS[1:] * np.sin(pitch), axis=-1)], -1)
    height = np.concatenate([np.zeros(q.shape[:-1] + (1,)), L1 + np.concatenate(
        [np.zeros(q.shape[:-1] + (1,)), np.cumsum(LINKS[1:] * np.cos(pitch), axis=-1)], -1)], -1)
    c, s = np.cos(q[..., :1]), np.sin(q[..., :1])
    return np.stack([radial * c, radial * s, height], axis=-1)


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


def _wrap(angle):
    return np.pi - np.mod(np.pi - angle, 2 * np.pi)


REASONS = (
    None,
    "orientation: the tool axis is not in the arm's plane",
    "out of reach: the wrist is too far from or too near the shoulder",
    "joint limits: every branch exceeds a joint limit",
)


def inverse_kinematics_batch(targets, q1_hint=0.0, plane_tol: float = 1e-7):
    """Closed-form inverse for tool poses (M, 4, 4): all branches at once.

    Returns ``solutions`` (M, 4, 5) in ``BRANCHES`` order (roll angles in (-pi, pi]),
    ``valid`` (M, 4) (the branch reproduces the pose and respects the limits) and ``reason``
    (M,) indices into ``REASONS`` (0 when some branch is valid). ``q1_hint`` (scalar or (M,))
    fixes J1 where wrist and tool axis both lie on the base z axis (then only q1 + q5 matters).
    """
    targets = np.asarray(targets, dtype=np.float64)
    m = targets.shape[0]
    axis, rot = targets[:, :3, 2], targets[:, :3, :3]
    wrist = targets[:, :3, 3] - L4 * axis
    horizontal = np.hypot(wrist[:, 0], wrist[:, 1])
    q1_front = np.where(
        horizontal > 1e-9,
        np.arctan2(wrist[:, 1], wrist[:, 0]),
        np.where(np.hypot(axis[:, 0], axis[:, 1]) > 1e-9, np.arctan2(axis[:, 1], axis[:, 0]), q1_hint),
    )
    c, s = np.cos(q1_front), np.sin(q1_front)
    in_plane = (np.abs(c * axis[:, 1] - s * axis[:, 0]) <= plane_tol) & (np.abs(c * wrist[:, 1] - s * wrist[:, 0]) <= plane_tol)
    v = wrist[:, 2] - L1
    cos_elbow = (horizontal**2 + v**2 - L2**2 - L3**2) / (2 * L2 * L3)
    in_reach = np.abs(cos_elbow) <= 1 + 1e-12
    elbow = np.arccos(np.clip(cos_elbow, -1.0, 1.0))
    solutions = np.empty((m, 4, 5))
    for b, (shoulder, elbow_name) in enumerate(BRANCHES):
        sign = 1.0 if shoulder == "front" else -1.0
        c1, s1 = sign * c, sign * s
        u = c1 * wrist[:, 0] + s1 * wrist[:, 1]
        q3 = elbow if elbow_name == "up" else -elbow
        q2 = np.arctan2(u, v) - np.arctan2(L3 * np.sin(q3), L2 + L3 * np.cos(q3))
        phi = np.arctan2(c1 * axis[:, 0] + s1 * axis[:, 1], axis[:, 2])
        # Rz(q5) = Ry(-phi) Rz(-q1) R: its first column is (cos q5, sin q5, 0).
        x0 = np.cos(phi) * (c1 * rot[:, 0, 0] + s1 * rot[:, 1, 0]) - np.sin(phi) * rot[:, 2, 0]
        x1 = -s1 * rot[:, 0, 0] + c1 * rot[:, 1, 0]
        q = np.stack([q1_front + (0.0 if sign > 0 else np.pi), q2, q3, phi - q2 - q3, np.arctan2(x1, x0)], axis=-1)
        q[:, [0, 1, 3, 4]] = _wrap(q[:, [0, 1, 3, 4]])
        solutions[:, b] = q
    # A branch must reproduce the pose: it fails only in a singular stretch of the pitch joints.
    error = np.abs(forward_kinematics(solutions) - targets[:, None]).max(axis=(2, 3))
    valid = (in_plane & in_reach)[:, None] & (error <= _POSE_TOL) & within_limits(solutions)
    reason = np.where(~in_plane, 1, np.where(~in_reach, 2, np.where(valid.any(axis=1), 0, 3)))
    return solutions, valid, reason


def inverse_kinematics(target, q1_hint: float = 0.0, plane_tol: float = 1e-7) -> IKResult:
    """Closed-form inverse of ``forward_kinematics`` for one tool pose (4, 4) in the base frame:
    the distinct valid branches of ``inverse_kinematics_batch``."""
    return inverse_kinematics_each(np.asarray(target)[None], q1_hint, plane_tol)[0]


def inverse_kinematics_each(targets, q1_hint: float = 0.0, plane_tol: float = 1e-7) -> list[IKResult]:
    """``inverse_kinematics`` of each tool pose (M, 4, 4), in one ``inverse_kinematics_batch``."""
    solutions, valid, reason = inverse_kinematics_batch(targets, q1_hint, plane_tol)
    out = []
    for m in range(len(solutions)):
        if reason[m]:
            out.append(IKResult(np.zeros((0, 5)), (), REASONS[reason[m]]))
            continue
        unique, names = [], []
        for q, b in zip(solutions[m][valid[m]], np.array(BRANCHES)[valid[m]]):
            if not any(float(np.max(np.abs(q - u))) < 1e-12 for u in unique):
                unique.append(q)
                names.append(tuple(str(x) for x in b))
        out.append(IKResult(np.stack(unique), tuple(names), None))
    return out


def solve_path(targets, q_start) -> tuple[np.ndarray | None, str | None, int]:
    """Joint angles (M, 5) along tool poses (M, 4, 4), each on the branch (and whole roll
    turns) nearest the previous sample, starting from ``q_start``.

    Returns ``(q, None, M)`` or ``(None, reason, m)`` for the first sample ``m`` with no branch.
    The choice at a sample depends on the one before, but only through which branch and which
    roll turns it takes, so it is found over all samples at once (``_settle``) and equals the
    sample-by-sample choice exactly.
    """
    q_start = np.asarray(q_start, dtype=np.float64)
    solutions, valid, reason = inverse_kinematics_batch(targets, q1_hint=float(q_start[0]))
    bad = np.flatnonzero(reason)
    if len(bad):
        return None, REASONS[reason[bad[0]]], int(bad[0])
    return _settle(solutions, valid, q_start), None, len(solutions)


def _nearest(solutions, valid, prev) -> tuple[np.ndarray, np.ndarray]:
    """Per sample (K,): the valid branch of ``solutions`` (K, 4, 5), rolls shifted by whole turns
    within the limits to lie nearest ``prev`` (K, 5), that is nearest ``prev`` (max joint
    difference; the first of equals), as ``shift_rolls`` and an argmin give it: (K, 5) and the
    branch indices (K,)."""
    q = solutions.copy()
    for a, low, high in _ROLL_LIMITS:
        q[..., a] = _within(q[..., a] + _TURN * np.round((prev[:, None, a] - q[..., a]) / _TURN), low, high)
    branch = np.argmin(np.where(valid, np.abs(q - prev[:, None]).max(axis=-1), np.inf), axis=1)
    return q[np.arange(len(q)), branch], branch


def _within(shifted, low: float, high: float):
    """Roll angles shifted by whole turns back within ``[low, high]`` where one turn too far."""
    return np.where(shifted > high, shifted - _TURN, np.where(shifted < low, shifted + _TURN, shifted))


def _settle(solutions, valid, q_start) -> np.ndarray:
    """The sample-by-sample choice of ``solve_path`` (every sample has a valid branch), in rounds
    over all samples at once. From the first sample ``s`` whose predecessor is known, a round
    guesses the rest of the path: ``s``'s nearest branch (``_nearest``), then the same branch on,
    its rolls unwrapped from sample to sample. It then chooses every later sample's nearest
    branch to its guessed predecessor. Up to the first choice that differs from its guess, the
    guesses are the sample-by-sample choices (each follows from the one before, the first from a
    known one), and that choice is one too (its predecessor is). A round costs a few array
    operations; a path takes one more round per change of branch or roll turn the guess missed
    (the lines are smooth: few)."""
    m = len(solutions)
    out = np.empty((m, 5))
    done, prev = 0, q_start
    while done < m:
        first, branch = _nearest(solutions[done:done + 1], valid[done:done + 1], prev[None])
        out[done] = first[0]
        rest = solutions[done:, branch[0]]
        guess = rest.copy()
        for a, low, high in _ROLL_LIMITS:
            turns = np.round((first[0, a] - rest[0, a]) / _TURN) + np.concatenate(
                [[0.0], np.cumsum(np.round((rest[:-1, a] - rest[1:, a]) / _TURN))])
            guess[:, a] = _within(rest[:, a] + _TURN * turns, low, high)
        guess[0] = first[0]
        chosen, _ = _nearest(solutions[done + 1:], valid[done + 1:], guess[:-1])
        differs = np.flatnonzero(np.any(chosen != guess[1:], axis=1))
        k = len(chosen) if not len(differs) else int(differs[0]) + 1
        out[done + 1:done + 1 + k] = chosen[:k]
        done += 1 + k
        prev = out[done - 1]
    return out


_TURN = 2 * np.pi
_ROLL_LIMITS = tuple((a, float(JOINT_LIMITS[a, 0]), float(JOINT_LIMITS[a, 1])) for a in ROLL_JOINTS)


def shift_rolls(q, q_ref) -> np.ndarray:
    """``q`` (..., 5) with J1 and J5 moved by whole turns to lie nearest ``q_ref`` (5,) within
    the limits."""
    q = np.array(q, dtype=np.float64)
    q_ref = np.asarray(q_ref, dtype=np.float64)
    roll = list(ROLL_JOINTS)
    lo, hi = JOINT_LIMITS[roll, 0], JOINT_LIMITS[roll, 1]
    shifted = q[..., roll] + 2 * np.pi * np.round((q_ref[roll] - q[..., roll]) / (2 * np.pi))
    q[..., roll] = np.where(shifted > hi, shifted - 2 * np.pi, np.where(shifted < lo, shifted + 2 * np.pi, shifted))
    return q


def nearest_solution(target, q_ref) -> tuple[np.ndarray | None, str | None]:
    """The branch of the inverse nearest ``q_ref`` (max joint difference), or (None, reason)."""
    q, reason, _m = solve_path(np.asarray(target)[None], q_ref)
    return (None, reason) if q is None else (q[0], None)
