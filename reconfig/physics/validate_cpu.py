"""C MuJoCo back end of physics validation: ``mujoco.rollout`` over a thread pool.

Trajectory data that MuJoCo keeps outside the physics state (mocap poses of the structure
slots, the weld's activity) travels in the rollout's control vector next to the
servo commands; it is constant along each trajectory. Batches are simulated in chunks so that
the recorded states stay small.

Free-space pre-pass: collision detection is most of the cost of a step, and most stretches
never come near the structure. A geometric lower bound (``envelope_gaps``) on the distance
between every collision envelope and every structure box is taken over the commanded motion;
stretches that stay ``ROUTE_MARGIN`` clear are simulated on a small model without collision
detection (one parked slot, contacts disabled, otherwise the same options). The bound is then
taken again over the simulated states; a stretch whose simulated motion came within reach of a
contact is simulated again on the full model. A stretch that passes the second check would have
produced no contact on the full model either, so its states, sensors and verdict are those of
the full model (tested).
"""

from __future__ import annotations

import dataclasses
import os

import mujoco
import numpy as np
from mujoco import rollout

from reconfig.arm import kinematics
from reconfig.arm.collision import MODULE_LINKS, PLATE_LINKS, SELF_LINK_PAIRS, segment_distance
from reconfig.arm.constants import PLATE_HALF, PLATE_RADIUS
from reconfig.physics import mjmodel, verdict
from reconfig.physics.batch import Batch

_CONTROL_SPEC = int(
    mujoco.mjtState.mjSTATE_CTRL.value
    | mujoco.mjtState.mjSTATE_EQ_ACTIVE.value
    | mujoco.mjtState.mjSTATE_MOCAP_POS.value
    | mujoco.mjtState.mjSTATE_MOCAP_QUAT.value
)
_PHYSICS = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
_TIMED = ("q_ref", "qd_ref", "valid", "clearance_mask")
#: Clearance (module edges) the commanded motion must keep from every structure box for a
#: stretch to be simulated without collision detection (the simulated motion is checked again).
ROUTE_MARGIN = 0.05
_ENVELOPE_RADIUS = mjmodel.ARM_RADIUS + mjmodel.ENVELOPE
_ENVELOPE_HALF = 0.5 + mjmodel.ENVELOPE
_SPHERE = np.sqrt(3.0) / 2.0  # a structure box lies in this ball around its centre
#: Most simulated steps per valid step in a chunk of ``Simulator.reduce`` (padding to its longest).
PADDING = 1.25
#: Samples per block of the gap bound (one bound per block).
GAP_BLOCK = 8
_CHAIN = np.array([5.0, 4.0, 2.5, 1.0, 0.0])  # distance along the chain from J1..J5 to the tool
#: Farthest point of the link envelopes from the axes of J1..J5 (module edges): a joint that
#: turns by x rad moves no envelope point further than x times this.
_LINK_REACH = _CHAIN + _ENVELOPE_RADIUS * np.array([1, 1, 1, 1, 0])
#: Box halves (tool frame) around the tool plate's envelope and the plate itself, and the
#: farthest point of that envelope from the tool frame's origin.
_PLATE_ENVELOPE = np.array([PLATE_RADIUS, PLATE_RADIUS, PLATE_HALF]) + mjmodel.ENVELOPE
_PLATE = np.array([PLATE_RADIUS, PLATE_RADIUS, PLATE_HALF])
_PLATE_REACH = _CHAIN + float(np.linalg.norm(_PLATE_ENVELOPE + [0, 0, PLATE_HALF]))
#: Farthest point of the carried module's envelope from its frame's origin (the tool frame).
_MODULE_RADIUS = float(np.sqrt(2 * _ENVELOPE_HALF**2 + (0.5 + _ENVELOPE_HALF) ** 2))
#: Farthest point of that envelope from the axes of J1..J5, the module held in the tool frame.
_MODULE_REACH = _CHAIN + _MODULE_RADIUS


def _blocks(x: np.ndarray, every: int) -> np.ndarray:
    """(B, T, ...) -> (B, K, every, ...): consecutive blocks of ``every`` samples, the last
    block padded with the last sample."""
    pad = -x.shape[1] % every
    if pad:
        x = np.concatenate([x, np.repeat(x[:, -1:], pad, axis=1)], axis=1)
    return x.reshape(x.shape[0], -1, every, *x.shape[2:])


def _segment_box_gap(a, b, centre, rot, half) -> np.ndarray:
    """Lower bound of the distance between segment a-b (..., 3) and the box ``centre`` (..., 3),
    axes ``rot`` (..., 3, 3) as columns, half sizes ``half`` (3,): the larger of the segment's
    separation from the box along the box's axes and its distance to the centre less the
    box's circumscribed radius."""
    a_box = np.einsum("...i,...ij->...j", a - centre, rot)
    b_box = np.einsum("...i,...ij->...j", b - centre, rot)
    axis = np.max(np.maximum(np.minimum(a_box, b_box) - half, -half - np.maximum(a_box, b_box)), axis=-1)
    d = b - a
    s = np.clip(np.sum((centre - a) * d, -1) / np.maximum(np.sum(d * d, -1), 1e-12), 0.0, 1.0)
    sphere = np.linalg.norm(a + s[..., None] * d - centre, axis=-1) - float(np.linalg.norm(half))
    return np.maximum(axis, sphere)


def _box_gaps(centre, rot, half, centres) -> np.ndarray:
    """Separating-axis lower bounds (..., S) of the distance between a box (``centre`` (..., 3)
    and axes ``rot`` (..., 3, 3) in the lattice frame, half sizes ``half`` (3,)) and the unit
    boxes ``centres`` (..., S, 3), along the lattice's and the box's axes."""
    delta = centres - centre[..., None, :]  # (..., S, 3)
    lattice = np.abs(delta) - 0.5 - (np.abs(rot) @ half)[..., None, :]
    own = np.abs(delta @ rot) - half - 0.5 * np.sum(np.abs(rot), -2)[..., None, :]
    return np.maximum(lattice.max(-1), own.max(-1))


def _disc_gaps(centre, axis, centres) -> np.ndarray:
    """Separating-axis lower bounds (..., S) of the distance between the tool plate's probe (a
    disc of ``PLATE_RADIUS``, ``PLATE_HALF`` thick either side of ``centre`` (..., 3) across
    ``axis`` (..., 3), lattice frame, grown by the ``ENVELOPE`` margin) and unit boxes
    ``centres`` (..., S, 3), along the lattice axes and the disc's axis."""
    delta = centres - centre[..., None, :]  # (..., S, 3)
    reach = (PLATE_RADIUS * np.sqrt(np.maximum(1.0 - axis**2, 0.0)) + PLATE_HALF * np.abs(axis)
             + mjmodel.ENVELOPE)
    lattice = np.abs(delta) - 0.5 - reach[..., None, :]
    own = np.abs(np.sum(delta * axis[..., None, :], -1)) - PLATE_HALF - mjmodel.ENVELOPE \
        - 0.5 * np.sum(np.abs(axis), -1)[..., None]
    return np.maximum(lattice.max(-1), own)


def _module_pose(payload: np.ndarray | None, q_mid, tool, turned, held, every: int):
    """Frame (position, axes) of the carried module at the block middles, and how far its
    envelope may move within each block."""
    if payload is None:
        return tool[held][..., :3, 3], tool[held][..., :3, :3], turned[held] @ _MODULE_REACH
    blocks = _blocks(payload[held], every)
    mid = every // 2
    pos, quat = blocks[:, :, mid, :3], blocks[:, :, mid, 3:]
    shift = np.linalg.norm(blocks[..., :3] - pos[:, :, None], axis=-1).max(axis=2)
    cos = np.abs(np.sum(blocks[..., 3:] * quat[:, :, None], axis=-1)).min(axis=2)
    return pos, verdict.quat_matrix(np, quat), shift + _MODULE_RADIUS * 2.0 * np.arccos(np.clip(cos, -1.0, 1.0))


def envelope_gaps(batch: Batch, q: np.ndarray, payload: np.ndarray | None = None,
                  every: int = GAP_BLOCK) -> tuple[np.ndarray, np.ndarray]:
    """Lower bounds over time of the distance between the arm's collision geometry and the
    structure: (B, S) between any envelope (links L1..L4, tool plate, the carried module when
    held) and each structure box, and (B,) between any two parts of the arm that may collide
    (``mjmodel.ALLOWED_SELF_PAIRS`` aside) and between the carried module and the links; <= 0:
    they may touch.

    ``q`` (B, T, 5) joint angles in the base frame; ``payload`` (B, T, 7) the carried module's
    position and quaternion (its frame at the grasped face's centre), or None for a module held
    rigidly in the tool frame. Distances are bounded at the middle sample of each block of
    ``every`` samples, less how far any point can move within the block (joint deviations times
    the parts' reach from each joint axis, or the module's own displacement and turn). Links are
    capsules around their axis segments (L1's probe from ``mjmodel.L1_PROBE_START``), the plate
    a box around its disc, modules boxes.
    """
    mid = every // 2
    q_blocks = _blocks(q, every)  # (B, K, every, 5)
    q_mid = q_blocks[:, :, mid]
    turned = np.abs(q_blocks - q_mid[:, :, None]).max(axis=2)  # (B, K, 5)
    to_lattice = np.swapaxes(verdict.quat_matrix(np, batch.slot_quat), -1, -2)  # (B, 3, 3)
    centres = np.einsum("bij,bsj->bis", to_lattice, batch.slot_pos)  # (B, 3, S)
    joints = kinematics.joint_positions(q_mid)  # (B, K, 5, 3) base frame
    tool = kinematics.forward_kinematics(q_mid)  # (B, K, 4, 4)
    starts = joints[:, :, 0:4].copy()
    starts[:, :, 0, 2] = mjmodel.L1_PROBE_START
    lattice_joints = joints @ np.swapaxes(to_lattice, -1, -2)[:, None]
    lattice_starts = starts @ np.swapaxes(to_lattice, -1, -2)[:, None]
    middle = 0.5 * (lattice_starts + lattice_joints[:, :, 1:5])  # (B, K, 4, 3): L1..L4, lattice axes
    half = 0.5 * np.abs(lattice_joints[:, :, 1:5] - lattice_starts)
    separation = None
    for i in range(3):
        along = np.abs(middle[..., i, None] - centres[:, None, None, i]) - half[..., i, None]  # (B, K, 4, S)
        separation = along if separation is None else np.maximum(separation, along)
    link_moved = turned @ _LINK_REACH
    gap = (separation.min(axis=2) - link_moved[..., None]).min(axis=1) - 0.5 - _ENVELOPE_RADIUS  # (B, S)
    lattice = to_lattice[:, None]
    box_centres = np.swapaxes(centres, 1, 2)[:, None]  # (B, 1, S, 3)
    plate_rot = lattice @ tool[..., :3, :3]
    plate_centre = np.einsum("bkij,bkj->bki", lattice, tool[..., :3, 3]) - PLATE_HALF * plate_rot[..., 2]
    plate = _disc_gaps(plate_centre, plate_rot[..., 2], box_centres) - (turned @ _PLATE_REACH)[..., None]
    gap = np.minimum(gap, plate.min(axis=1))
    # the arm against itself: capsules of radius ARM_RADIUS around the whole links
    a, b = joints[:, :, 0:4], joints[:, :, 1:5]
    self_gap = np.min([
        segment_distance(a[:, :, i], b[:, :, i], a[:, :, j], b[:, :, j]) for i, j in SELF_LINK_PAIRS
    ], axis=0) - 2 * mjmodel.ARM_RADIUS - 2 * link_moved
    plate_centre = tool[..., :3, 3] - PLATE_HALF * tool[..., :3, 2]
    plate_self = np.min([
        _segment_box_gap(a[:, :, k], b[:, :, k], plate_centre, tool[..., :3, :3], _PLATE) for k in PLATE_LINKS
    ], axis=0) - mjmodel.ARM_RADIUS - link_moved - turned @ _PLATE_REACH
    self_gap = np.minimum(self_gap, plate_self).min(axis=1)  # (B,)
    held = np.nonzero(batch.carried)[0]
    if len(held):
        pos, rot, moved = _module_pose(payload, q_mid, tool, turned, held, every)
        centre = pos + 0.5 * rot[..., 2]
        lattice_rot = lattice[held] @ rot  # (H, K, 3, 3): the module's axes in the lattice frame
        lattice_centre = np.einsum("hkij,hkj->hki", lattice[held], centre)
        module = _box_gaps(lattice_centre, lattice_rot, np.full(3, _ENVELOPE_HALF), box_centres[held])
        gap[held] = np.minimum(gap[held], (module - moved[..., None]).min(axis=1))
        module_self = np.min([
            _segment_box_gap(a[held, :, k], b[held, :, k], centre, rot, np.full(3, 0.5)) for k in MODULE_LINKS
        ], axis=0) - mjmodel.ARM_RADIUS - link_moved[held] - moved
        self_gap[held] = np.minimum(self_gap[held], module_self.min(axis=1))
    return gap, self_gap


def payload_gaps(batch: Batch, payload: np.ndarray, sensors: np.ndarray, rows: int = 4096) -> np.ndarray:
    """(B, T) ``verdict.payload_gap`` of the carried module at its simulated poses ``payload``
    (B, T, 7) against the batch's slots, at the steps whose envelope reads a penetration deeper
    than ``PENETRATION_TOL`` (from ``sensors`` (B, T, ns)) only; -inf elsewhere (not needed
    there: ``verdict.step_metrics``)."""
    out = np.full(payload.shape[:2], -np.inf)
    b, t = np.nonzero(verdict.contact_gaps(np, sensors)[..., verdict.PAYLOAD] < -verdict.PENETRATION_TOL)
    for start in range(0, len(b), rows):  # bounded memory: (rows, S, 15) at a time
        bb, tt = b[start : start + rows], t[start : start + rows]
        out[bb, tt] = verdict.payload_gap(np, payload[bb, tt], batch.slot_pos[bb], batch.slot_quat[bb])
    return out


def _park(batch: Batch, keep: np.ndarray, n_slots: int) -> Batch:
    """``batch`` over ``n_slots`` slots holding, in order, the slots ``keep`` (B, S) marks; the
    rest parked (the payload's parking place is kept)."""
    parked = np.array([mjmodel.park_position(m) for m in range(n_slots)], dtype=np.float64)
    slot_pos = np.repeat(parked[None], batch.size, axis=0)
    for b in range(batch.size):
        kept = batch.slot_pos[b, keep[b]]
        slot_pos[b, : len(kept)] = kept
    return dataclasses.replace(batch, slot_pos=slot_pos)


def _model_size(near: int, full: int) -> int:
    """Slots of the model a trajectory near ``near`` slots runs on: 0, a power of two, or all."""
    if near == 0:
        return 0
    size = 1 << (near - 1).bit_length()
    return size if size < full else full


class Simulator:
    """A compiled model with one ``MjData`` per thread and a persistent rollout pool.

    ``free_space`` turns the pre-pass on: each trajectory is simulated on the smallest model
    that holds the structure slots its commanded motion comes within ``ROUTE_MARGIN`` of (none:
    collision detection off), and again on the full model if its simulated motion came within
    reach of a slot left out. ``padding``: see ``chunks`` (infinite: chunks of ``chunk``
    trajectories whatever their lengths). ``stats`` counts trajectories by the slots simulated (``slots``:
    size -> count, 0 for no collision detection) and the ``reruns``.
    """

    def __init__(self, n_slots: int, nthread: int | None = None, model: mujoco.MjModel | None = None,
                 free_space: bool = True, padding: float = PADDING):
        self.model = mjmodel.structure_model(n_slots) if model is None else model
        self.layout = mjmodel.layout(self.model)
        self.nthread = nthread or os.cpu_count() or 1
        self._rollout = rollout.Rollout(nthread=self.nthread)
        self.free_space = free_space
        self.padding = padding
        self._models = {self.layout.n_slots: self._prepared(self.model)}
        m = self.model
        size = mujoco.mj_stateSize
        self._qpos0 = size(m, mujoco.mjtState.mjSTATE_TIME.value)
        self._qvel0 = self._qpos0 + m.nq
        self.stats = {"slots": {}, "reruns": 0}

    def _prepared(self, model: mujoco.MjModel) -> tuple:
        return model, [mujoco.MjData(model) for _ in range(self.nthread)], mujoco.MjData(model), mjmodel.layout(model)

    def _sized(self, n_slots: int) -> tuple:
        """Model, thread data, scratch data and layout with ``n_slots`` slots (0: no collisions)."""
        if n_slots not in self._models:
            self._models[n_slots] = self._prepared(mjmodel.reduced_model(self.model, n_slots))
        return self._models[n_slots]

    def initial(self, batch: Batch) -> tuple[np.ndarray, np.ndarray]:
        """Initial physics states (B, nstate) and the constant part of the controls (B, ncontrol)."""
        return self._initial(self._models[self.layout.n_slots], batch)

    @staticmethod
    def _initial(prepared, batch: Batch) -> tuple[np.ndarray, np.ndarray]:
        m, _, d, lay = prepared
        states = np.empty((batch.size, mujoco.mj_stateSize(m, _PHYSICS)))
        controls = np.empty((batch.size, mujoco.mj_stateSize(m, _CONTROL_SPEC)))
        for b in range(batch.size):
            mujoco.mj_resetData(m, d)
            d.qpos[lay.arm_qpos] = batch.q_ref[b, 0]
            d.qpos[lay.payload_qpos : lay.payload_qpos + 7] = batch.payload_qpos[b]
            d.mocap_pos[lay.slot_mocap] = batch.slot_pos[b, : lay.n_slots]
            d.mocap_quat[lay.slot_mocap] = batch.slot_quat[b]
            d.eq_active[lay.carry_eq] = batch.carried[b]
            mujoco.mj_getState(m, d, states[b], _PHYSICS)
            mujoco.mj_getState(m, d, controls[b], _CONTROL_SPEC)
        return states, controls

    def _roll(self, prepared, batch: Batch) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        model, data = prepared[:2]
        states0, constant = self._initial(prepared, batch)
        control = np.repeat(constant[:, None, :], batch.n_steps, axis=1)
        control[..., :5] = batch.q_ref
        control[..., 5:10] = batch.qd_ref
        return (states0, *self._rollout.rollout(model, data, states0, control, control_spec=_CONTROL_SPEC))

    def near(self, batch: Batch) -> np.ndarray:
        """Slots (B, S) the commanded motion comes within ``ROUTE_MARGIN`` of, and (B, S + 1)
        whether the arm comes that near itself."""
        rows = max(1, 200_000 // batch.n_steps)  # bounded memory
        parts = [envelope_gaps(part, part.q_ref)
                 for part in (batch.take(slice(start, start + rows)) for start in range(0, batch.size, rows))]
        structure = np.concatenate([p[0] for p in parts]) <= ROUTE_MARGIN
        arm = np.concatenate([p[1] for p in parts]) <= ROUTE_MARGIN
        return np.concatenate([structure, arm[:, None]], axis=1)

    def sizes(self, near: np.ndarray) -> np.ndarray:
        """Slots of the model each trajectory runs on, from ``near`` (at least one, with collision
        detection, where the arm comes near itself)."""
        counts = near[:, :-1].sum(axis=1)
        return np.array([_model_size(max(int(k), int(a)), self.layout.n_slots) for k, a in zip(counts, near[:, -1])],
                        dtype=int)

    def simulate(self, batch: Batch, near: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Roll out the batch; returns initial states, states (B, T, nstate), sensors (B, T, ns).
        ``near`` (B, S): the pre-pass's slots, computed here when None."""
        full = self.layout.n_slots
        if not self.free_space:
            self._count(full, batch.size)
            return self._roll(self._models[full], batch)
        near = self.near(batch) if near is None else near
        sizes = self.sizes(near)
        states0 = np.empty((batch.size, mujoco.mj_stateSize(self.model, _PHYSICS)))
        state = np.empty((batch.size, batch.n_steps, states0.shape[1]))
        sensors = np.empty((batch.size, batch.n_steps, self.model.nsensordata))
        rerun = np.zeros(batch.size, dtype=bool)
        for size in np.unique(sizes):
            index = np.nonzero(sizes == size)[0]
            part = batch.take(index)
            self._count(int(size), len(index))
            if size == full:
                states0[index], state[index], sensors[index] = self._roll(self._models[full], part)
                continue
            slots = near[index, :-1]
            s0, s, se = self._roll(self._sized(int(size)), _park(part, slots, max(int(size), 1)))
            states0[index], state[index], sensors[index] = s0, s, se
            structure, arm = self._simulated_gaps(_park(part, ~slots, part.n_slots), s0, s)
            rerun[index] = (structure.min(axis=1) <= 0.0) | ((arm <= 0.0) & (size == 0))
        if rerun.any():
            index = np.nonzero(rerun)[0]
            self.stats["reruns"] += len(index)
            states0[index], state[index], sensors[index] = self._roll(self._models[full], batch.take(index))
        return states0, state, sensors

    def _count(self, size: int, n: int) -> None:
        self.stats["slots"][size] = self.stats["slots"].get(size, 0) + n

    def _simulated_gaps(self, batch: Batch, states0: np.ndarray, state: np.ndarray) -> np.ndarray:
        """``envelope_gaps`` over the simulated states, the initial one included."""
        states = np.concatenate([states0[:, None], state], axis=1)
        lay = self.layout
        q = states[..., self._qpos0 + lay.arm_qpos]
        payload = states[..., self._qpos0 + lay.payload_qpos : self._qpos0 + lay.payload_qpos + 7]
        return envelope_gaps(batch, q, payload)

    def step_metrics(self, batch: Batch, near: np.ndarray | None = None) -> dict:
        """Per-step verdict metrics (B, T) of one rollout of ``batch`` (``near``: see ``simulate``)."""
        states0, state, sensors = self.simulate(batch, near)
        arm = self.layout.arm_qpos
        qpos = state[..., self._qpos0 + arm]
        qvel = state[..., self._qvel0 + arm]
        prev_q = np.concatenate([states0[:, None, self._qpos0 + arm], qpos[:, :-1]], axis=1)
        prev_qd = np.concatenate([states0[:, None, self._qvel0 + arm], qvel[:, :-1]], axis=1)
        # after a warning (divergence, bad controls) the rollout repeats the state: time stops
        time = np.concatenate([states0[:, None, 0], state[..., 0]], axis=1)
        stalled = np.diff(time, axis=1) < 0.5 * self.model.opt.timestep
        pay = self._qpos0 + self.layout.payload_qpos
        payload = payload_gaps(batch, state[..., pay : pay + 7], sensors)
        return verdict.step_metrics(np, qpos, qvel, batch.q_ref, batch.qd_ref, prev_q, prev_qd, sensors, stalled,
                                    payload)

    def reduce(self, batch: Batch, chunk: int = 64) -> dict:
        """Folded metrics (B,) of the whole batch, simulated at most ``chunk`` trajectories at a
        time, trajectories of one model size (see ``Simulator``) and similar length together,
        each chunk cut to its longest (``chunks``)."""
        lengths = np.maximum(batch.valid.sum(axis=1), 1)
        near = self.near(batch) if self.free_space else None
        sizes = np.zeros(batch.size, dtype=int) if near is None else self.sizes(near)
        order = np.lexsort((lengths, sizes))
        parts = []
        for index in self.chunks(order, lengths, sizes, chunk):
            part = batch.take(index)
            steps = int(lengths[index].max())
            part = Batch(**{
                name: (value[:, :steps] if value.ndim >= 2 and value.shape[1] == batch.n_steps and name in _TIMED else value)
                for name, value in vars(part).items()
            })
            metrics = self.step_metrics(part, None if near is None else near[index])
            parts.append(verdict.reduce_metrics(np, metrics, part.valid, part.clearance_mask))
        merged = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        return {k: v[np.argsort(order)] for k, v in merged.items()}

    def chunks(self, order: np.ndarray, lengths: np.ndarray, sizes: np.ndarray, chunk: int) -> list[np.ndarray]:
        """Split ``order`` (sorted by size, then length) into chunks of one size, at most ``chunk``
        long, a new chunk where padding to the next length would simulate more than
        ``padding`` times the chunk's own steps (once it has two trajectories per thread)."""
        out, start, steps = [], 0, 0
        for k, i in enumerate(order):
            n = k - start
            if n and (sizes[i] != sizes[order[start]] or n >= chunk
                      or (n >= 2 * self.nthread and lengths[i] * (n + 1) > self.padding * (steps + lengths[i]))):
                out.append(order[start:k])
                start, steps = k, 0
            steps += lengths[i]
        out.append(order[start:])
        return out


def validate(batch: Batch, nthread: int | None = None, chunk: int = 64) -> list[verdict.Verdict]:
    """Verdicts of every trajectory of ``batch`` simulated with C MuJoCo."""
    return verdict.verdicts(Simulator(batch.n_slots, nthread).reduce(batch, chunk))
