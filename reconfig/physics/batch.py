"""Batches of arm trajectories for physics validation, the input of both back ends.

A ``Trajectory`` is one stretch of motion with a fixed foothold, a fixed structure and a fixed
carried state: reference angles ``q`` sampled at ``mjmodel.TIMESTEP``, the base frame, the
occupied cells (world lattice) and whether a module is held. The simulation runs in the base
frame (see ``reconfig.physics.mjmodel``): ``make_batch`` moves the cells there and pads the
stretches into arrays. ``trajectories_from_motion`` cuts a motion file into such stretches (at
every walk, grasp, release and move boundary) and resamples it. The arm starts on its
reference at rest.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from reconfig.arm.kinematics import forward_kinematics
from reconfig.arm.motion import PHASES, Motion, span_index, structure_timeline
from reconfig.physics import mjmodel

#: Phases whose clearance counts: the transit between leaving a cell and docking.
CLEARANCE_PHASES = ("carry",)


@dataclasses.dataclass(frozen=True, eq=False)
class Trajectory:
    """One reference stretch; ``clearance_mask`` (T,) marks samples whose clearance counts
    (all of them when None); ``label`` is free metadata (move, sample range)."""

    q: np.ndarray
    base_frame: np.ndarray
    cells: np.ndarray
    carried: bool
    clearance_mask: np.ndarray | None = None
    label: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True, eq=False)
class Batch:
    """Padded arrays of B trajectories of T steps over ``n_slots`` structure slots."""

    q_ref: np.ndarray  # (B, T, 5)
    qd_ref: np.ndarray  # (B, T, 5)
    valid: np.ndarray  # (B, T) bool
    clearance_mask: np.ndarray  # (B, T) bool
    slot_pos: np.ndarray  # (B, S, 3) module centres in the base frame
    slot_quat: np.ndarray  # (B, 4) orientation of the lattice in the base frame
    carried: np.ndarray  # (B,) bool
    payload_qpos: np.ndarray  # (B, 7)

    @property
    def size(self) -> int:
        return int(self.q_ref.shape[0])

    @property
    def n_steps(self) -> int:
        return int(self.q_ref.shape[1])

    @property
    def n_slots(self) -> int:
        return int(self.slot_pos.shape[1])

    def take(self, index) -> Batch:
        """The sub-batch of trajectories ``index`` (slice or index array)."""
        return Batch(**{f.name: getattr(self, f.name)[index] for f in dataclasses.fields(self)})


def _quat(rot: np.ndarray) -> np.ndarray:
    out = np.zeros(4)
    mujoco.mju_mat2Quat(out, np.ascontiguousarray(rot, dtype=np.float64).ravel())
    return out


def payload_pose(q0) -> np.ndarray:
    """Free-joint qpos (7,) of a module held by the tool at joint angles ``q0``: the tool frame."""
    tool = forward_kinematics(q0)
    return np.concatenate([tool[:3, 3], _quat(tool[:3, :3])])


def make_batch(trajectories: list[Trajectory], n_slots: int | None = None, n_steps: int | None = None) -> Batch:
    """Pad trajectories to ``n_steps`` (default: the longest) over ``n_slots`` slots (default:
    the most cells); unused slots and the idle payload are parked."""
    if not trajectories:
        raise ValueError("no trajectories to validate")
    n_slots = max(1, max(len(t.cells) for t in trajectories)) if n_slots is None else n_slots
    n_steps = max(len(t.q) for t in trajectories) if n_steps is None else n_steps
    b = len(trajectories)
    q_ref = np.zeros((b, n_steps, 5))
    qd_ref = np.zeros((b, n_steps, 5))
    valid = np.zeros((b, n_steps), dtype=bool)
    cmask = np.zeros((b, n_steps), dtype=bool)
    slot_pos = np.array([mjmodel.park_position(m) for m in range(n_slots)], dtype=np.float64)[None].repeat(b, 0)
    slot_quat = np.zeros((b, 4))
    payload = np.zeros((b, 7))
    carried = np.zeros(b, dtype=bool)
    for i, t in enumerate(trajectories):
        q = np.asarray(t.q, dtype=np.float64)
        n = len(q)
        if n < 1 or n > n_steps:
            raise ValueError(f"trajectory {i}: {n} samples, expected 1..{n_steps}")
        if len(t.cells) > n_slots:
            raise ValueError(f"trajectory {i}: {len(t.cells)} modules for {n_slots} slots")
        q_ref[i, :n], q_ref[i, n:] = q, q[-1]
        qd_ref[i, :n] = np.gradient(q, mjmodel.TIMESTEP, axis=0) if n > 1 else 0.0
        valid[i, :n] = True
        cmask[i, :n] = True if t.clearance_mask is None else np.asarray(t.clearance_mask, dtype=bool)
        world_to_base = np.linalg.inv(np.asarray(t.base_frame, dtype=np.float64))
        cells = np.asarray(t.cells, dtype=np.float64).reshape(-1, 3)
        slot_pos[i, : len(cells)] = cells @ world_to_base[:3, :3].T + world_to_base[:3, 3]
        slot_quat[i] = _quat(world_to_base[:3, :3])
        carried[i] = bool(t.carried)
        if t.carried:
            payload[i] = payload_pose(q[0])
        else:
            payload[i] = [*mjmodel.park_position(n_slots), 1, 0, 0, 0]
    return Batch(q_ref, qd_ref, valid, cmask, slot_pos, slot_quat, carried, payload)


def resample(q: np.ndarray, dt: float, new_dt: float) -> np.ndarray:
    """Linear resampling of samples ``q`` (T, D) from step ``dt`` to step ``new_dt``."""
    t_old = dt * np.arange(len(q))
    t_new = np.arange(0.0, t_old[-1] + 1e-12, new_dt)
    return np.stack([np.interp(t_new, t_old, q[:, j]) for j in range(q.shape[1])], axis=1)


def trajectories_from_motion(motion: Motion) -> list[Trajectory]:
    """Cut a motion into stretches of constant foothold, structure, carried module and move,
    resampled to ``mjmodel.TIMESTEP``; each label holds ``move``, ``start``, ``stop`` samples."""
    if motion.n_samples == 0:
        return []
    spans = structure_timeline(motion)
    structure = span_index(spans, motion.n_samples)
    keys = np.stack([motion.foothold, structure, motion.carried, motion.move], axis=1)
    cuts = [0, *(np.nonzero(np.any(keys[1:] != keys[:-1], axis=1))[0] + 1), motion.n_samples]
    carry_phase = np.isin(motion.phase, [PHASES.index(p) for p in CLEARANCE_PHASES])
    out = []
    for start, stop in zip(cuts[:-1], cuts[1:]):
        # a stretch starts where the previous one ended so that no step is lost, unless the
        # base changed there (a walking swap measures the angles from the other end)
        same_base = start > 0 and motion.foothold[start - 1] == motion.foothold[start]
        first = start - 1 if same_base else start
        q = resample(motion.q[first:stop], motion.dt, mjmodel.TIMESTEP)
        mask = resample(carry_phase[first:stop, None].astype(float), motion.dt, mjmodel.TIMESTEP)[:, 0] > 0.5
        carried = int(motion.carried[start])
        cells = spans[structure[start]].cells
        if carried >= 0:
            cells = np.delete(cells, carried, axis=0)
        out.append(
            Trajectory(
                q=q,
                base_frame=motion.foothold_frames[motion.foothold[start]],
                cells=cells,
                carried=carried >= 0,
                clearance_mask=mask,
                label={"move": int(motion.move[start]), "start": int(start), "stop": int(stop), "carried": carried},
            )
        )
    return out
