"""C MuJoCo back end of physics validation: ``mujoco.rollout`` over a thread pool.

Trajectory data that MuJoCo keeps outside the physics state (mocap poses of the structure
slots, the weld's activity) travels in the rollout's control vector next to the
servo commands; it is constant along each trajectory. Batches are simulated in chunks so that
the recorded states stay small.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np
from mujoco import rollout

from reconfig import mjmodel, verdict
from reconfig.validate import Batch

_CONTROL_SPEC = int(
    mujoco.mjtState.mjSTATE_CTRL.value
    | mujoco.mjtState.mjSTATE_EQ_ACTIVE.value
    | mujoco.mjtState.mjSTATE_MOCAP_POS.value
    | mujoco.mjtState.mjSTATE_MOCAP_QUAT.value
)
_PHYSICS = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
_TIMED = ("q_ref", "qd_ref", "valid", "clearance_mask")


class Simulator:
    """A compiled model with one ``MjData`` per thread and a persistent rollout pool."""

    def __init__(self, n_slots: int, nthread: int | None = None, model: mujoco.MjModel | None = None):
        self.model = mjmodel.structure_model(n_slots) if model is None else model
        self.layout = mjmodel.layout(self.model)
        self.nthread = nthread or os.cpu_count() or 1
        self.data = [mujoco.MjData(self.model) for _ in range(self.nthread)]
        self._scratch = mujoco.MjData(self.model)
        self._rollout = rollout.Rollout(nthread=self.nthread)
        m = self.model
        size = mujoco.mj_stateSize
        self._qpos0 = size(m, mujoco.mjtState.mjSTATE_TIME.value)
        self._qvel0 = self._qpos0 + m.nq

    def initial(self, batch: Batch) -> tuple[np.ndarray, np.ndarray]:
        """Initial physics states (B, nstate) and the constant part of the controls (B, ncontrol)."""
        m, d, lay = self.model, self._scratch, self.layout
        states = np.empty((batch.size, mujoco.mj_stateSize(m, _PHYSICS)))
        controls = np.empty((batch.size, mujoco.mj_stateSize(m, _CONTROL_SPEC)))
        for b in range(batch.size):
            mujoco.mj_resetData(m, d)
            d.qpos[lay.arm_qpos] = batch.q_ref[b, 0]
            d.qpos[lay.payload_qpos : lay.payload_qpos + 7] = batch.payload_qpos[b]
            d.mocap_pos[lay.slot_mocap] = batch.slot_pos[b]
            d.mocap_quat[lay.slot_mocap] = batch.slot_quat[b]
            d.eq_active[lay.carry_eq] = batch.carried[b]
            mujoco.mj_getState(m, d, states[b], _PHYSICS)
            mujoco.mj_getState(m, d, controls[b], _CONTROL_SPEC)
        return states, controls

    def simulate(self, batch: Batch) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Roll out the batch; returns initial states, states (B, T, nstate), sensors (B, T, ns)."""
        states0, constant = self.initial(batch)
        control = np.repeat(constant[:, None, :], batch.n_steps, axis=1)
        control[..., :5] = batch.q_ref
        control[..., 5:10] = batch.qd_ref
        state, sensors = self._rollout.rollout(
            self.model, self.data, states0, control, control_spec=_CONTROL_SPEC
        )
        return states0, state, sensors

    def step_metrics(self, batch: Batch) -> dict:
        """Per-step verdict metrics (B, T) of one rollout of ``batch``."""
        states0, state, sensors = self.simulate(batch)
        arm = self.layout.arm_qpos
        qpos = state[..., self._qpos0 + arm]
        qvel = state[..., self._qvel0 + arm]
        prev_q = np.concatenate([states0[:, None, self._qpos0 + arm], qpos[:, :-1]], axis=1)
        prev_qd = np.concatenate([states0[:, None, self._qvel0 + arm], qvel[:, :-1]], axis=1)
        # after a warning (divergence, bad controls) the rollout repeats the state: time stops
        time = np.concatenate([states0[:, None, 0], state[..., 0]], axis=1)
        stalled = np.diff(time, axis=1) < 0.5 * self.model.opt.timestep
        return verdict.step_metrics(np, qpos, qvel, batch.q_ref, batch.qd_ref, prev_q, prev_qd, sensors, stalled)

    def reduce(self, batch: Batch, chunk: int = 64) -> dict:
        """Folded metrics (B,) of the whole batch, simulated ``chunk`` trajectories at a time,
        trajectories of similar length together, each chunk cut to its longest."""
        lengths = batch.valid.sum(axis=1)
        order = np.argsort(lengths, kind="stable")
        parts = []
        for start in range(0, batch.size, chunk):
            index = order[start : start + chunk]
            part = batch.take(index)
            steps = max(int(lengths[index].max()), 1)
            part = Batch(**{
                name: (value[:, :steps] if value.ndim >= 2 and value.shape[1] == batch.n_steps and name in _TIMED else value)
                for name, value in vars(part).items()
            })
            metrics = self.step_metrics(part)
            parts.append(verdict.reduce_metrics(np, metrics, part.valid, part.clearance_mask))
        merged = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        return {k: v[np.argsort(order)] for k, v in merged.items()}


def validate(batch: Batch, nthread: int | None = None, chunk: int = 64) -> list[verdict.Verdict]:
    """Verdicts of every trajectory of ``batch`` simulated with C MuJoCo."""
    return verdict.verdicts(Simulator(batch.n_slots, nthread).reduce(batch, chunk))
