"""The whole reconfiguration as a sequence of frames, shared by the video and the HTML viewer.

A ``Frame`` holds the world transform of every module, the arm's joint points (when a motion
is given) and a caption. Without a motion each move is animated without the arm: the module
moves out of its cell along a free direction, across, and docks along the docking axis
(DESIGN "The assembly arm"). With a motion the structure follows the motion's states, the arm
follows ``q`` from its foothold, and a carried module rides on the tool from grasp to release.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from reconfig.arm import kinematics
from reconfig.arm.motion import PHASES, Motion, span_index, structure_timeline
from reconfig.core import lattice, rules
from reconfig.core.task import Plan, Task

#: Sixteen distinguishable colours (RGB 0..1), assigned to types in the task's type order.
PALETTE = np.array([
    [0.90, 0.30, 0.24], [0.20, 0.60, 0.86], [0.18, 0.80, 0.44], [0.95, 0.77, 0.06],
    [0.61, 0.35, 0.71], [0.90, 0.49, 0.13], [0.10, 0.74, 0.61], [0.93, 0.44, 0.66],
    [0.56, 0.27, 0.10], [0.58, 0.65, 0.65], [0.33, 0.42, 0.95], [0.70, 0.85, 0.25],
    [0.99, 0.60, 0.50], [0.40, 0.25, 0.55], [0.00, 0.50, 0.50], [0.85, 0.85, 0.85],
])


def type_colours(task: Task) -> dict[str, np.ndarray]:
    """RGB colour of each type, in the task's type order."""
    return {t: PALETTE[n % len(PALETTE)] for n, t in enumerate(task.types)}


@dataclasses.dataclass(frozen=True)
class Frame:
    """One picture of the process.

    ``transforms`` (N, 4, 4): module world transforms; ``state``: index of the structure state
    (0 = start, M = after the last move) whose unsatisfied goal cells are drawn as ghosts;
    ``arm`` (K, 3) joint points from the base end to the tool end, or None; ``move``: plan
    step shown (-1 outside moves); ``caption``: one line of text.
    """

    transforms: np.ndarray
    state: int
    move: int
    phase: str
    carried: int
    arm: np.ndarray | None
    caption: str


def transform(position, rotation) -> np.ndarray:
    """4x4 world transform of a rotation matrix and a position."""
    t = np.eye(4)
    t[:3, :3] = rotation
    t[:3, 3] = position
    return t


def joint_frames(q) -> np.ndarray:
    """Frames (5, 4, 4) in the base frame of the base, J2, J3, J4 and the tool interface."""
    frames = [np.eye(4), kinematics.rot_z(q[0]) @ kinematics.trans_z(kinematics.L1)]
    for joint, length in zip((1, 2, 3), kinematics.LINKS[1:]):
        frames.append(frames[-1] @ kinematics.rot_y(q[joint]) @ kinematics.trans_z(float(length)))
    frames[-1] = frames[-1] @ kinematics.rot_z(q[4])
    return np.stack(frames)


def _smooth(u: float) -> float:
    return u * u * (3.0 - 2.0 * u)


class Playback:
    """Frames of a plan, optionally executed by a motion; ``len`` and indexing give frames.

    Without a motion each move takes ``frames_per_move`` frames; with one, motion samples are
    taken every ``ceil(T / max_frames)`` samples. ``hold`` frames show the start and the end.
    """

    def __init__(self, task: Task, plan: Plan, motion: Motion | None = None, *,
                 frames_per_move: int = 16, max_frames: int = 900, hold: int = 8):
        check = rules.check_plan(task, plan.actions)
        if check.bad_step is not None:
            raise ValueError(f"plan does not replay: {check.message}")
        self.task, self.plan, self.motion = task, plan, motion
        self.actions = [tuple(int(x) for x in a) for a in plan.actions]
        if motion is None:
            states = [rules.State.of(task)]
            for a in self.actions:
                states.append(rules.apply(task, states[-1], a))
        else:
            if motion.task and motion.task != task.name:
                raise ValueError(f"the motion is of task {motion.task!r}, not {task.name!r}")
            if motion.positions.shape[0] != len(self.actions) + 1:
                raise ValueError(f"motion has {motion.positions.shape[0] - 1} moves, plan has {len(self.actions)}")
            if not np.array_equal(motion.positions[0], task.positions):
                raise ValueError("the motion does not start from the task's configuration")
            states = [rules.State(p, r) for p, r in zip(motion.positions, motion.rotations)]
        self.states = states
        #: satisfied[s][g]: goal entry g holds in state s
        self.satisfied = [[rules.entry_satisfied(task, s, g) for g in range(len(task.goal))] for s in states]
        self.distances = [len(sat) - sum(sat) for sat in self.satisfied]
        if motion is None:
            self._index = [(-1, 0.0)] * hold + [
                (m, f / frames_per_move) for m in range(len(self.actions)) for f in range(frames_per_move)
            ] + [(len(self.actions), 0.0)] * hold
        else:
            step = max(1, -(-motion.n_samples // max_frames))
            samples = list(range(0, motion.n_samples, step))
            if motion.n_samples and samples[-1] != motion.n_samples - 1:
                samples.append(motion.n_samples - 1)
            self._index = [samples[0]] * hold + samples + [samples[-1]] * hold if samples else []
            self._motion_track = _MotionTrack(self)

    def __len__(self) -> int:
        return len(self._index)

    def __getitem__(self, k: int) -> Frame:
        if self.motion is None:
            return self._plan_frame(*self._index[k])
        return self._motion_track.frame(self._index[k])

    def __iter__(self):
        return (self[k] for k in range(len(self)))

    @property
    def n_moves(self) -> int:
        return len(self.actions)

    def extent(self, margin: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Corners of the box around every structure state and goal cell, plus ``margin``; a
        carried module and the arm may swing out of it."""
        goal = np.array([g.pos for g in self.task.goal], dtype=float)
        cells = np.concatenate([goal, *(s.positions.astype(float) for s in self.states)])
        return cells.min(axis=0) - 0.5 - margin, cells.max(axis=0) + 0.5 + margin

    def state_transforms(self, s: int) -> np.ndarray:
        st = self.states[s]
        return np.stack([transform(p, lattice.ROTATIONS[q]) for p, q in zip(st.positions, st.rotations)])

    def caption(self, move: int, state: int, phase: str = "", note: str = "") -> str:
        """The caption line: move number, module, from, to and distance to goal (``note`` overrides
        the text between moves)."""
        if move < 0 or move >= self.n_moves:
            where = note or ("start" if state == 0 else "end" if state == self.n_moves else f"after move {state}")
            return f"{self.task.name}: {where}, {self.n_moves} moves, distance to goal {self.distances[state]}"
        i = self.actions[move][0]
        src = self.states[move].positions[i].tolist()
        dst = self.states[move + 1].positions[i].tolist()
        extra = f"  [{phase}]" if phase else ""
        return (f"move {move + 1}/{self.n_moves}  module {i} ({self.task.module_types[i]})  "
                f"{src} -> {dst}  distance to goal {self.distances[state]}{extra}")

    def _plan_frame(self, move: int, u: float) -> Frame:
        if move < 0 or move >= self.n_moves:
            state = 0 if move < 0 else self.n_moves
            return Frame(self.state_transforms(state), state, -1, "idle", -1, None, self.caption(-1, state))
        before = self.states[move]
        i, j, k, _r = self.actions[move]
        tf = self.state_transforms(move)
        tf[i] = self._plan_pose(before, self.states[move + 1], i, j, k, u)
        return Frame(tf, move, move, "carry", i, None, self.caption(move, move))

    def _plan_pose(self, before: rules.State, after: rules.State, i, j, k, u: float) -> np.ndarray:
        src = before.positions[i].astype(float)
        dst = after.positions[i].astype(float)
        a = int(rules.docking_direction(before, j, k))
        occupied = {tuple(p) for p in before.positions.tolist()}
        free = [d for d in (a, *range(6)) if tuple((src + lattice.FACE_NORMALS[d]).astype(int)) not in occupied]
        out = src + lattice.FACE_NORMALS[free[0]] if free else src
        way = [src, out, dst + lattice.FACE_NORMALS[a], dst]
        times = (0.0, 0.25, 0.75, 1.0)
        seg = min(2, int(np.searchsorted(times, u, side="right")) - 1)
        v = _smooth((u - times[seg]) / (times[seg + 1] - times[seg]))
        pos = way[seg] + v * (way[seg + 1] - way[seg])
        rots = Rotation.from_matrix(np.stack([lattice.ROTATIONS[before.rotations[i]],
                                              lattice.ROTATIONS[after.rotations[i]]]).astype(float))
        turn = 0.0 if seg == 0 else 1.0 if seg == 2 else v
        return transform(pos, Slerp([0.0, 1.0], rots)(turn).as_matrix())


class _MotionTrack:
    """Per-sample structure state and carried-module poses of a motion, computed once."""

    def __init__(self, pb: Playback):
        self.pb = pb
        m = pb.motion
        #: tool[s]: world transform of the tool interface at sample s
        self.tool = m.foothold_frames[m.foothold] @ kinematics.forward_kinematics(m.q)
        # structure state per sample: move m is done at the release of its module in its target
        # cell (a relay puts it down on the way first); a move the arm cannot execute never is
        spans = structure_timeline(m)
        done = np.array([sp.moves_done for sp in spans], dtype=np.int64)
        self.state = done[span_index(spans, m.n_samples)]
        self.notes = [""] * m.n_samples
        for ev in m.events:
            move, s = int(ev.get("move", -1)), min(int(ev["sample"]), m.n_samples)
            if ev.get("kind") == "unexecutable":
                note = f"move {move + 1} not executable: {ev.get('reason', '')}".rstrip(": ")
                self.notes[s:] = [note] * (m.n_samples - s)
        # modules off their cells: carried by the tool, or set down between two grasps (relay)
        self.override: list[dict[int, np.ndarray]] = []
        offset, held, loose = None, -1, {}
        for s in range(m.n_samples):
            c = int(m.carried[s])
            if s and self.state[s] != self.state[s - 1]:
                loose = {}
            if c >= 0 and c != held:
                start = loose.pop(c, pb.state_transforms(int(self.state[s]))[c])
                offset = np.linalg.inv(self.tool[s]) @ start
            if c < 0 and held >= 0 and self.state[s] == self.state[s - 1] and s:
                loose[held] = self.tool[s - 1] @ offset
            held = c
            pose = dict(loose)
            if c >= 0:
                pose[c] = self.tool[s] @ offset
            self.override.append(pose)

    def frame(self, s: int) -> Frame:
        pb, m = self.pb, self.pb.motion
        state = int(self.state[s])
        tf = pb.state_transforms(state)
        for module, pose in self.override[s].items():
            tf[module] = pose
        base = m.foothold_frames[m.foothold[s]]
        arm = (base @ joint_frames(m.q[s]))[:, :3, 3]
        move = int(m.move[s])
        phase = PHASES[int(m.phase[s])]
        return Frame(tf, state, move, phase, int(m.carried[s]), arm, pb.caption(move, state, phase, self.notes[s]))
