"""Pass or fail of a simulated arm trajectory, shared by the C MuJoCo and MJX back ends.

Per simulated step both back ends produce the same per-step metrics (``step_metrics``, written
for NumPy or ``jax.numpy`` as ``xp``); ``reduce_metrics`` folds them over time, and
``verdicts`` turns the folded numbers into a ``Verdict`` per trajectory with the first reason
it fails, checked in this order: unstable simulation (a non-finite joint state or reference, or
a rollout MuJoCo stopped after a warning: its time no longer advances), joint limit, torque
limit, collision, tracking.

Intended contacts (tool on a face at grasp, the carried module face to face with its new or
old neighbours at dock and pick) sit at zero nominal distance, so only penetrations deeper
than ``PENETRATION_TOL`` count as collisions (arm links and carried module alike). Clearance
is the smallest distance between the arm's links and the structure over the samples where it
counts (the carry transit), measured up to ``ENVELOPE`` (ENVELOPE means "at least that"); the
carried module is left out of it since it slides face to face along its neighbours by design.
The carried module's envelope is a box grown by ENVELOPE, not a rounded box, so its depth is
exact against a face and over-read by up to ENVELOPE * (sqrt(3) - 1) at its edges and corners
(conservative); capsule envelopes are exact. Where it reads a penetration deeper than
``PENETRATION_TOL``, the carried module is checked again as what it is, a unit cube at its
simulated pose against the structure's unit cubes (``payload_gap``: the separating-axis test on
the 15 axes, exact for a penetration), and the smaller depth of the two counts: heldout-n64
task 2, move 6 read 0.034 at a module turned 31.6 degrees whose true cubes were apart.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from reconfig.arm.collision import separating_axes
from reconfig.arm.constants import PENETRATION_TOL
from reconfig.arm.kinematics import JOINT_LIMITS
from reconfig.physics import mjmodel

#: Largest joint tracking error (rad) a passing trajectory may show.
TRACKING_TOL = 0.02
#: Joint angles (simulated or commanded) may exceed their limits by this much (rad).
JOINT_TOL = 1e-3
#: Servo torque demand may reach this fraction of the joint torque limit.
TORQUE_TOL = 1.0
#: The two back ends agree within these absolute differences (tested).
AGREEMENT = {"max_error": 2e-3, "rms_error": 1e-3, "torque_ratio": 0.02, "penetration": 5e-3, "clearance": 5e-3}

STEP_METRICS = ("error", "sq_error", "joint_excess", "torque_ratio", "penetration", "deepest", "clearance",
                "non_finite", "stalled")
#: What each contact sensor probes, in sensor order (``Verdict.collider`` indexes it): the
#: envelopes against the structure, then the arm's parts against each other.
COLLIDERS = (*mjmodel.PROBED_LINKS, "carried module", "link1", "tool plate",
             *(f"{part} (self-collision)" for part in ("link1", "link2", "link3", "link4", "tool plate", "carried module")))
#: Added to a sensor's contact distance to give the true geometry's gap (envelopes are inflated).
_SENSOR_OFFSET = np.array([
    mjmodel.ENVELOPE if name in mjmodel.ENVELOPE_GEOMS and name not in mjmodel.MARGIN_PROBES else 0.0
    for name in mjmodel.SENSOR_GEOMS
])
_SELF = len(mjmodel.ENVELOPE_GEOMS)
#: The carried module's sensor (``COLLIDERS`` index).
PAYLOAD = mjmodel.SENSOR_GEOMS.index("payload_envelope")


def contact_gaps(xp, sensordata):
    """(..., G) gap of the true geometry of each probed part (``COLLIDERS`` order) from the
    sensors' (found, dist) pairs (..., 2G); ``mjmodel.ENVELOPE`` where a sensor found nothing."""
    found = sensordata[..., 0::2] > 0
    dist = sensordata[..., 1::2]
    return xp.where(found, xp.asarray(_SENSOR_OFFSET) + dist, mjmodel.ENVELOPE)


def quat_matrix(xp, quat):
    """Rotation matrices (..., 3, 3) of MuJoCo quaternions (w, x, y, z) (..., 4), normalised
    first; ``xp``: NumPy or ``jax.numpy``."""
    quat = quat / xp.linalg.norm(quat, axis=-1, keepdims=True)
    w, x, y, z = (quat[..., k] for k in range(4))
    rows = ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))
    return xp.stack([xp.stack(row, axis=-1) for row in rows], axis=-2)


def payload_gap(xp, payload_qpos, slot_pos, slot_quat):
    """(...,) signed gap of the carried module, a unit cube at its simulated pose
    (``payload_qpos`` (..., 7): the frame at the grasped face's centre, the cube 0.5 along its
    z), from the nearest structure cube (``slot_pos`` (..., S, 3), ``slot_quat`` (..., 4): the
    lattice's orientation), by the separating-axis test on the 15 axes (both cubes' axes and
    their cross products): minus the depth where they overlap (exact), else a lower bound of the
    distance."""
    rot = quat_matrix(xp, payload_qpos[..., 3:])
    centre = payload_qpos[..., :3] + 0.5 * rot[..., :, 2]
    own = xp.swapaxes(rot, -1, -2)  # rows: the cube's axes
    lattice = xp.swapaxes(quat_matrix(xp, slot_quat), -1, -2)  # rows: the structure's axes
    # float32 under MJX: crosses below 1e-6 are parallel edges (a lattice axis again)
    axes, radii = separating_axes(xp, lattice, own, parallel=1e-6)  # (..., 15, 3), (..., 15)
    delta = slot_pos - centre[..., None, :]  # (..., S, 3)
    proj = xp.abs(xp.einsum("...sd,...ad->...sa", delta, axes))  # (..., S, 15)
    return xp.min(xp.max(proj - radii[..., None, :], axis=-1), axis=-1)


def step_metrics(xp, qpos, qvel, q_ref, qd_ref, qpos_prev, qvel_prev, sensordata, stalled=None,
                 payload=None) -> dict:
    """Metrics of one step (any leading shape): joint arrays (..., 5), contact sensors (..., 2G).

    ``qpos_prev``/``qvel_prev`` is the state the servos saw when they applied ``q_ref``/``qd_ref``;
    ``sensordata`` holds (found, dist) of each envelope's deepest contact; ``stalled`` (...)
    marks steps at which the simulation did not advance (C MuJoCo's rollout after a warning);
    ``payload`` (...) the carried module's ``payload_gap``, needed only where its envelope
    reads a penetration deeper than ``PENETRATION_TOL`` (there the smaller depth counts).
    """
    lo, hi = xp.asarray(JOINT_LIMITS[:, 0]), xp.asarray(JOINT_LIMITS[:, 1])
    error = xp.abs(qpos - q_ref)
    beyond = xp.maximum(xp.maximum(lo - qpos, qpos - hi), xp.maximum(lo - q_ref, q_ref - hi))
    demand = mjmodel.KP * (q_ref - qpos_prev) + mjmodel.KV * (qd_ref - qvel_prev)
    gap = contact_gaps(xp, sensordata)
    if payload is not None:
        read = gap[..., PAYLOAD]
        exact = xp.where(read < -PENETRATION_TOL, xp.maximum(read, payload), read)
        gap = xp.concatenate([gap[..., :PAYLOAD], exact[..., None], gap[..., PAYLOAD + 1:]], axis=-1)
    arm_gap = gap[..., : len(mjmodel.PROBED_LINKS)]
    return {
        "error": xp.max(error, axis=-1),
        "sq_error": xp.sum(error**2, axis=-1),
        "joint_excess": xp.maximum(xp.max(beyond, axis=-1), 0.0),
        "torque_ratio": xp.max(xp.abs(demand) / xp.asarray(mjmodel.TORQUE_LIMITS), axis=-1),
        "penetration": xp.maximum(-xp.min(gap, axis=-1), 0.0),
        "deepest": xp.argmin(gap, axis=-1),
        "clearance": xp.maximum(xp.min(arm_gap, axis=-1), 0.0),
        "non_finite": 1.0 - xp.all(xp.isfinite(xp.concatenate([qpos, qvel, q_ref, qd_ref], axis=-1)), axis=-1),
        "stalled": xp.zeros_like(error[..., 0]) if stalled is None else xp.asarray(stalled, dtype=error.dtype),
    }


def _failing(xp, m: dict):
    return (
        (m["non_finite"] > 0)
        | (m["stalled"] > 0)
        | (m["joint_excess"] > JOINT_TOL)
        | (m["torque_ratio"] > TORQUE_TOL)
        | (m["penetration"] > PENETRATION_TOL)
        | (m["error"] > TRACKING_TOL)
    )


def reduce_metrics(xp, m: dict, valid, clearance_mask) -> dict:
    """Fold per-step metrics (B, T) over time; ``valid`` masks padding, ``clearance_mask`` the
    samples whose clearance counts. Returns arrays (B,)."""
    valid = valid.astype(bool)
    zero = xp.zeros_like(m["error"])
    count = xp.maximum(xp.sum(valid, axis=-1), 1)
    fail = _failing(xp, m) & valid
    t = xp.arange(m["error"].shape[-1])
    first = xp.min(xp.where(fail, t, m["error"].shape[-1]), axis=-1)
    penetration = xp.where(valid, m["penetration"], zero)
    worst = xp.argmax(penetration, axis=-1)
    return {
        "max_error": xp.max(xp.where(valid, m["error"], zero), axis=-1),
        "rms_error": xp.sqrt(xp.sum(xp.where(valid, m["sq_error"], zero), axis=-1) / (5 * count)),
        "joint_excess": xp.max(xp.where(valid, m["joint_excess"], zero), axis=-1),
        "torque_ratio": xp.max(xp.where(valid, m["torque_ratio"], zero), axis=-1),
        "penetration": xp.max(penetration, axis=-1),
        "collider": xp.take_along_axis(m["deepest"], worst[..., None], axis=-1)[..., 0],
        "clearance": xp.min(xp.where(valid & clearance_mask.astype(bool), m["clearance"], mjmodel.ENVELOPE), axis=-1),
        "first_failure": xp.where(first < m["error"].shape[-1], first, -1),
        "non_finite": xp.max(xp.where(valid, m["non_finite"], zero), axis=-1),
        "stalled": xp.max(xp.where(valid, m["stalled"], zero), axis=-1),
    }


@dataclasses.dataclass(frozen=True)
class Verdict:
    """Outcome of one trajectory; ``reason`` is None when it passes, ``first_failure`` the first
    failing sample (-1 if none), ``collider`` indexes ``COLLIDERS`` (the part that penetrates
    deepest). Angles in rad, lengths in module edges."""

    passed: bool
    reason: str | None
    max_error: float
    rms_error: float
    joint_excess: float
    torque_ratio: float
    penetration: float
    clearance: float
    collider: int
    first_failure: int
    non_finite: float = 0.0
    stalled: float = 0.0

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _reason(r: dict) -> str | None:
    if r["non_finite"] > 0:
        return "unstable simulation: non-finite joint angles or velocities (simulated or commanded)"
    if r["stalled"] > 0:
        return "unstable simulation: MuJoCo warned (NaN, Inf or huge value) and stopped the simulation"
    if r["joint_excess"] > JOINT_TOL:
        return f"joint limit: exceeded by {r['joint_excess']:.3f} rad"
    if r["torque_ratio"] > TORQUE_TOL:
        return f"torque limit: servo demand {r['torque_ratio']:.2f} x the limit"
    if r["penetration"] > PENETRATION_TOL:
        what = "the arm's own parts" if r["collider"] >= _SELF else "the structure"
        return f"collision: {COLLIDERS[r['collider']]} penetrates {what} by {r['penetration']:.3f}"
    if r["max_error"] > TRACKING_TOL:
        return f"tracking: error {r['max_error']:.3f} rad above {TRACKING_TOL} rad"
    return None


def verdicts(reduced: dict) -> list[Verdict]:
    """One ``Verdict`` per trajectory from ``reduce_metrics`` output (NumPy or JAX arrays)."""
    arrays = {k: np.asarray(v) for k, v in reduced.items()}
    out = []
    for b in range(arrays["max_error"].shape[0]):
        r = {k: (int(v[b]) if k in ("first_failure", "collider") else float(v[b])) for k, v in arrays.items()}
        reason = _reason(r)
        out.append(Verdict(passed=reason is None, reason=reason, **r))
    return out
