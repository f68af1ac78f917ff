"""The C back end's free-space pre-pass (``validate_cpu``): its distance bound never exceeds the
true distance, and routing trajectories to smaller models changes no verdict and no number,
planted collisions included, also when the bound on the commanded motion is wrong and only the
check of the simulated motion is left to catch it."""

import mujoco
import numpy as np
import pytest
from test_physics_collision_model import SELF_CASES
from test_physics_validate import BASE, CELLS, ZERO, quintic

from reconfig.arm import handling
from reconfig.core import generate
from reconfig.physics import batch as physics_batch
from reconfig.physics import mjmodel, validate_cpu, verdict

COLUMN = np.array([[0, 0, 0]] + [[1, 0, z] for z in range(8)])


def cases() -> list[physics_batch.Trajectory]:
    """Free-space motions next to each planted collision of ``test_physics_validate``."""
    rolled = np.tile([0, 0, 0, 0, np.pi / 4], (20, 1))
    swing = quintic(ZERO, np.array([0.0, 1.2, 0.0, 0.0, 0.0]))
    return [
        physics_batch.Trajectory(quintic(ZERO, np.array([0.5, -1.2, -0.6, -0.3, 0.4])), BASE, CELLS, False),  # free
        physics_batch.Trajectory(swing, BASE, CELLS, False),  # link2 into the column
        physics_batch.Trajectory(swing, BASE, CELLS[:2], False),  # the same swing, no column
        physics_batch.Trajectory(np.zeros((20, 5)), BASE, COLUMN, True),  # module face to face: passes
        physics_batch.Trajectory(rolled, BASE, COLUMN, True),  # module rolled into the column
        physics_batch.Trajectory(quintic(np.array([0.0, -0.6, -0.6, -0.3, 0.0]), np.array([1.0, -0.9, -0.4, -0.5, 0.3])),
                       BASE, CELLS, True),  # carrying in free space
        *(physics_batch.Trajectory(np.tile(case.values[0], (20, 1)), BASE, CELLS[:1], case.values[1]) for case in SELF_CASES),
    ]


def same(a: list[verdict.Verdict], b: list[verdict.Verdict]) -> None:
    for x, y in zip(a, b, strict=True):
        assert (x.passed, x.reason, x.collider, x.first_failure) == (y.passed, y.reason, y.collider, y.first_failure)
        for key in ("max_error", "rms_error", "joint_excess", "torque_ratio", "penetration", "clearance"):
            assert getattr(x, key) == pytest.approx(getattr(y, key), rel=1e-12, abs=1e-15), key


def run(batch, **options):
    sim = validate_cpu.Simulator(batch.n_slots, nthread=2, **options)
    return verdict.verdicts(sim.reduce(batch)), sim.stats


def test_pre_pass_changes_no_verdict_and_routes_free_motion_off_the_full_model():
    batch = physics_batch.make_batch(cases())
    with_pass, stats = run(batch)
    without, _ = run(batch, free_space=False)
    same(with_pass, without)
    assert [v.passed for v in with_pass] == [True, False, True, True, False, True, False, False, False]
    assert with_pass[1].reason.startswith("collision: link2")
    assert with_pass[4].reason.startswith("collision: carried module")
    assert all("(self-collision)" in v.reason for v in with_pass[6:])
    assert stats["slots"].get(0, 0) >= 2 and stats["reruns"] == 0
    assert sum(n for size, n in stats["slots"].items() if 0 < size < batch.n_slots) >= 1


def test_check_of_the_simulated_motion_catches_what_a_wrong_bound_lets_through(monkeypatch):
    # every trajectory routed without collision detection: the planted collisions must come back
    monkeypatch.setattr(validate_cpu, "ROUTE_MARGIN", -1e9)
    batch = physics_batch.make_batch(cases())
    routed, stats = run(batch)
    monkeypatch.undo()
    without, _ = run(batch, free_space=False)
    same(routed, without)
    assert stats["slots"] == {0: batch.size} and stats["reruns"] >= 3


def test_pre_pass_keeps_the_verdicts_of_a_real_motion():
    entry = generate.scrambled_task(0, 6, 3)
    stretches = physics_batch.trajectories_from_motion(handling.execute_plan(entry.task, entry.reference_plan, dt=0.05))
    batch = physics_batch.make_batch(stretches)
    with_pass, stats = run(batch)
    same(with_pass, run(batch, free_space=False)[0])
    assert sum(stats["slots"].values()) == batch.size


def test_gap_bounds_never_exceed_the_true_distances():
    model = mjmodel.structure_model(len(COLUMN))
    lay = mjmodel.layout(model)
    data = mujoco.MjData(model)
    geom = model.geom
    probes = [(geom(name).id, mjmodel.ENVELOPE if name in mjmodel.MARGIN_PROBES else 0.0)
              for name in mjmodel.ENVELOPE_GEOMS]
    allowed = {frozenset(pair) for pair in mjmodel.ALLOWED_SELF_PAIRS}
    parts = [geom(name).id for name in mjmodel.SELF_GEOMS]
    pairs = [(a, b) for i, a in enumerate(parts) for b in parts[i + 1:]
             if frozenset((model.body(model.geom_bodyid[a]).name, model.body(model.geom_bodyid[b]).name)) not in allowed]
    rng = np.random.default_rng(3)
    q = rng.uniform(-2.5, 2.5, (60, 1, 5))
    batch = physics_batch.make_batch([physics_batch.Trajectory(qi, BASE, COLUMN, True) for qi in q])
    bound, self_bound = validate_cpu.envelope_gaps(batch, batch.q_ref, every=1)  # (B, S), (B,)
    touching = self_touching = 0
    for b in range(len(q)):
        data.qpos[lay.arm_qpos] = q[b, 0]
        data.qpos[lay.payload_qpos : lay.payload_qpos + 7] = batch.payload_qpos[b]
        data.mocap_pos[lay.slot_mocap] = batch.slot_pos[b]
        data.mocap_quat[lay.slot_mocap] = batch.slot_quat[b]
        mujoco.mj_kinematics(model, data)
        for s, slot in enumerate(lay.slot_geoms):
            true = min(mujoco.mj_geomDistance(model, data, g, slot, 10.0, None) - margin for g, margin in probes)
            assert bound[b, s] <= true + 1e-9, (b, s, bound[b, s], true)
            touching += true < 0
        true = min(mujoco.mj_geomDistance(model, data, g1, g2, 10.0, None) for g1, g2 in pairs)
        assert self_bound[b] <= true + 1e-9, (b, self_bound[b], true)
        self_touching += true < 0
    assert touching > 0 and self_touching > 0  # the random poses do reach into the column and fold
