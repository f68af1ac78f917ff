"""MJX back end of physics validation: ``jax.vmap`` over trajectories, ``lax.scan`` over time.

The compiled model is the one of ``reconfig.physics.mjmodel``; each trajectory only sets data fields
(arm and payload ``qpos``, slot ``mocap_pos``/``mocap_quat``, the weld's ``eq_active``). Per-step metrics come out of the scan and are folded on the device, so only
(B,) numbers leave it. The carried module's exact gap (``verdict.payload_gap``) is taken at
every step (the C back end takes it only where its envelope reads a penetration). Works in float32, as MJX does by default.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from reconfig.core import sharding
from reconfig.physics import mjmodel, verdict
from reconfig.physics.batch import Batch


def device_batch(batch: Batch) -> dict:
    """The batch as the float32 arrays ``make_validator``'s function takes."""
    f32 = np.float32
    return {
        "q_ref": batch.q_ref.astype(f32),
        "qd_ref": batch.qd_ref.astype(f32),
        "valid": batch.valid,
        "clearance_mask": batch.clearance_mask,
        "slot_quat": batch.slot_quat.astype(f32),
        "slot_pos": batch.slot_pos.astype(f32),
        "carried": batch.carried,
        "payload_qpos": batch.payload_qpos.astype(f32),
    }


def make_validator(n_slots: int, model=None):
    """A jitted function of a device batch (``device_batch`` arrays) returning folded metrics (B,);
    ``model`` replaces ``mjmodel.structure_model(n_slots)`` (e.g. with other solver options)."""
    model = mjmodel.for_mjx(mjmodel.structure_model(n_slots) if model is None else model)
    lay = mjmodel.layout(model)
    mx = mjx.put_model(model)
    d0 = mjx.make_data(mx)
    arm = jnp.asarray(lay.arm_qpos)
    pay = lay.payload_qpos + jnp.arange(7)

    def one(q_ref, qd_ref, slot_pos, slot_quat, carried, payload_qpos):
        d = d0.replace(
            qpos=d0.qpos.at[arm].set(q_ref[0]).at[pay].set(payload_qpos),
            mocap_pos=d0.mocap_pos.at[lay.slot_mocap].set(slot_pos),
            mocap_quat=d0.mocap_quat.at[lay.slot_mocap].set(slot_quat),
            eq_active=d0.eq_active.at[lay.carry_eq].set(carried),
        )

        def step(d, ref):
            q, qd = ref
            prev_q, prev_qd = d.qpos[arm], d.qvel[arm]
            d = mjx.step(mx, d.replace(ctrl=jnp.concatenate([q, qd])))
            payload = verdict.payload_gap(jnp, d.qpos[pay], slot_pos, slot_quat)
            m = verdict.step_metrics(jnp, d.qpos[arm], d.qvel[arm], q, qd, prev_q, prev_qd, d.sensordata,
                                     payload=payload)
            return d, m

        _, metrics = jax.lax.scan(step, d, (q_ref, qd_ref))
        return metrics

    @jax.jit
    def run(b: dict) -> dict:
        metrics = jax.vmap(one)(
            b["q_ref"], b["qd_ref"], b["slot_pos"], b["slot_quat"], b["carried"], b["payload_qpos"]
        )
        return verdict.reduce_metrics(jnp, metrics, b["valid"], b["clearance_mask"])

    return run


@functools.lru_cache(maxsize=4)
def cached_validator(n_slots: int):
    """``make_validator`` compiled once per slot count (jit then caches per batch shape)."""
    return make_validator(n_slots)


def reduce(batch: Batch, mesh=None) -> dict:
    """Folded metrics (B,) as NumPy arrays. With a ``reconfig.core.sharding.data_mesh`` the batch is
    split over its devices (padded to a multiple of their number), one program for all."""
    arrays = device_batch(batch)
    size = batch.q_ref.shape[0]
    if mesh is not None:
        padded, size = sharding.pad_batch(arrays, mesh.devices.size)
        arrays = sharding.shard_batch(padded, mesh)
    out = cached_validator(batch.n_slots)(arrays)
    return {k: np.asarray(v)[:size] for k, v in jax.device_get(out).items()}


def validate(batch: Batch, mesh=None) -> list[verdict.Verdict]:
    """Verdicts of every trajectory of ``batch`` simulated with MJX (sharded over ``mesh``)."""
    return verdict.verdicts(reduce(batch, mesh))
