"""Physics validation on C MuJoCo: trajectories made from joint waypoints must pass or fail for
the right reason; motions are cut into stretches; the model follows DESIGN."""

import mujoco
import numpy as np
import pytest

from reconfig.arm import handling
from reconfig.arm import kinematics as kin
from reconfig.arm import trajectory as traj
from reconfig.core import generate
from reconfig.physics import batch as physics_batch
from reconfig.physics import mjmodel, verdict
from reconfig.physics import validate as val

# A column of modules beside the foothold (the +z face of module 0 at the origin).
CELLS = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 1], [1, 0, 2]])
BASE = np.eye(4)
BASE[2, 3] = 0.5
ZERO = np.zeros(5)


def quintic(q0, q1):
    """Rest-to-rest quintic sampled at the simulation step, timed by the arm's limits."""
    n = int(np.ceil(traj.quintic_duration(q0, q1) / mjmodel.TIMESTEP))
    return traj.quintic(q0, q1, n * mjmodel.TIMESTEP, mjmodel.TIMESTEP * np.arange(n + 1))[0]


def run(trajectories):
    return val.validate(physics_batch.make_batch(trajectories), "cpu")


def test_arm_model_follows_design_kinematics():
    model = mjmodel.structure_model(2)
    lay = mjmodel.layout(model)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    for q in rng.uniform(-2.5, 2.5, (5, 5)):
        data.qpos[lay.arm_qpos] = q
        mujoco.mj_kinematics(model, data)
        want = kin.forward_kinematics(q)
        np.testing.assert_allclose(data.site_xpos[lay.tool_site], want[:3, 3], atol=1e-9)
        np.testing.assert_allclose(data.site_xmat[lay.tool_site].reshape(3, 3), want[:3, :3], atol=1e-9)
    np.testing.assert_allclose(model.jnt_range[lay.arm_qpos], kin.JOINT_LIMITS)
    np.testing.assert_allclose(model.opt.gravity, 0.0)


def test_smooth_reaching_move_passes():
    (v,) = run([physics_batch.Trajectory(quintic(ZERO, np.array([0.5, -1.2, -0.6, -0.3, 0.4])), BASE, CELLS, False)])
    assert v.passed, v.reason
    assert 0 < v.max_error < verdict.TRACKING_TOL
    assert v.penetration == 0.0 and v.clearance == pytest.approx(mjmodel.ENVELOPE)


def test_swing_into_the_structure_fails_as_collision():
    (v,) = run([physics_batch.Trajectory(quintic(ZERO, np.array([0.0, 1.2, 0.0, 0.0, 0.0])), BASE, CELLS, False)])
    assert not v.passed
    assert v.reason.startswith("collision: link2")
    assert v.penetration > 0.2 and v.clearance == 0.0
    assert v.first_failure > 0  # it starts clear


def test_same_swing_without_the_column_passes():
    (v,) = run([physics_batch.Trajectory(quintic(ZERO, np.array([0.0, 1.2, 0.0, 0.0, 0.0])), BASE, CELLS[:2], False)])
    assert v.passed, v.reason


def test_commanding_past_a_joint_limit_fails():
    q = quintic(ZERO, np.array([kin.JOINT_LIMITS[0, 1] + 0.2, 0, 0, 0, 0]))
    (v,) = run([physics_batch.Trajectory(q, BASE, CELLS, False)])
    assert not v.passed and v.reason.startswith("joint limit")
    assert v.joint_excess == pytest.approx(0.2, abs=2e-3)


def test_too_fast_carry_exceeds_the_torque_limit():
    start, end = np.array([0.0, -0.6, -0.6, -0.3, 0.0]), np.array([1.0, -0.9, -0.4, -0.5, 0.3])
    slow = quintic(start, end)
    fast = traj.quintic(start, end, 0.3, mjmodel.TIMESTEP * np.arange(31))[0]
    ok, bad = run([physics_batch.Trajectory(slow, BASE, CELLS, True), physics_batch.Trajectory(fast, BASE, CELLS, True)])
    assert ok.passed, ok.reason
    assert not bad.passed and bad.reason.startswith("torque limit")


def test_carried_module_is_held_at_the_tool():
    sim = __import__("reconfig.physics.validate_cpu", fromlist=["Simulator"]).Simulator(len(CELLS), nthread=1)
    q = quintic(np.array([0.0, -0.6, -0.6, -0.3, 0.0]), np.array([1.0, -0.9, -0.4, -0.5, 0.3]))
    batch = physics_batch.make_batch([physics_batch.Trajectory(q, BASE, CELLS, True)])
    _, state, _ = sim.simulate(batch)
    payload = state[0, -1, 1 + sim.layout.payload_qpos : 1 + sim.layout.payload_qpos + 3]
    tool = kin.forward_kinematics(state[0, -1, 1 + sim.layout.arm_qpos])
    np.testing.assert_allclose(payload, tool[:3, 3], atol=2e-3)


def test_carried_module_face_to_face_passes_but_rolled_into_its_neighbour_fails():
    # arm straight up from module 0, a column of modules along x = 1 beside the held module:
    # face to face (the intended contact at dock and pick) it passes; rolled 45 deg its
    # corners cut 0.207 into the column while the links stay clear
    column = np.array([[0, 0, 0]] + [[1, 0, z] for z in range(8)])
    square = np.zeros((20, 5))
    rolled = np.tile([0, 0, 0, 0, np.pi / 4], (20, 1))
    ok, bad = run([physics_batch.Trajectory(square, BASE, column, True), physics_batch.Trajectory(rolled, BASE, column, True)])
    assert ok.passed, ok.reason
    assert ok.penetration < verdict.PENETRATION_TOL
    assert not bad.passed and bad.reason.startswith("collision: carried module")
    # the box envelope (a bigger box, not a rounded one) over-reads the depth at an edge by
    # ENVELOPE * (sqrt(2) - 1); a penetration above the tolerance is read again on the cubes
    # themselves (verdict.payload_gap), which gives the true depth
    true_depth = np.sqrt(0.5) - 0.5
    assert bad.penetration == pytest.approx(true_depth, abs=1e-3)


def held_turned(x: float, turn: float = np.radians(31.6)) -> np.ndarray:
    """Joint angles of the arm on module 0's top face holding a module by its bottom face (the
    tool pointing straight up, 4 above the base), its centre at (x, 0, 5) in the world, turned
    ``turn`` about z."""
    tool = np.eye(4)
    c, s = np.cos(turn), np.sin(turn)
    tool[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    tool[:3, 3] = [x, 0.0, 4.0]
    return kin.inverse_kinematics(tool).solutions[0]


def test_a_turned_module_beside_a_cube_is_judged_by_the_cubes_not_the_envelope():
    # heldout-n64 task 2, move 6: a module turned 31.6 deg, its vertical edge towards the face of
    # a cube. 0.012 clear of it, the grown box reads 0.025 into it (ENVELOPE * (cos + sin - 1)
    # over-read): that failed the move before the recheck of the cubes themselves; 0.05 into it,
    # the recheck reads 0.05 (the envelope 0.087) and it fails
    cells = np.array([[0, 0, 0], [1, 0, 5]])
    corner = 0.5 * (np.cos(np.radians(31.6)) + np.sin(np.radians(31.6)))  # the edge's reach along x
    clear, into = run([physics_batch.Trajectory(np.tile(held_turned(0.5 - corner - gap), (20, 1)), BASE, cells, True)
                       for gap in (0.012, -0.05)])
    assert clear.passed, clear.reason
    assert not into.passed and into.reason.startswith("collision: carried module")
    assert into.penetration == pytest.approx(0.05, abs=2e-3)


def test_payload_gap_is_the_handling_s_cube_test():
    # verdict.payload_gap against collision.module_hits (the handling's separating-axis test) at
    # random poses near a cube, in NumPy and in jax.numpy (the MJX back end's)
    import jax.numpy as jnp

    from reconfig.arm import collision

    rng = np.random.default_rng(3)
    quat = rng.normal(size=(400, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    rot = np.stack([verdict.quat_matrix(np, q) for q in quat])
    centre = rng.uniform(-1.6, 1.6, size=(400, 3))
    face = centre - 0.5 * rot[:, :, 2]  # the payload frame: the grasped face's centre
    qpos = np.concatenate([face, quat], axis=1)
    slots = np.array([[0.0, 0.0, 0.0], [9.0, 9.0, 9.0]])
    gap = verdict.payload_gap(np, qpos, np.broadcast_to(slots, (400, 2, 3)), np.tile([1.0, 0, 0, 0], (400, 1)))
    pose = np.tile(np.eye(4), (400, 1, 1))
    pose[:, :3, :3], pose[:, :3, 3] = rot, centre
    hits = np.array([collision.module_hits(p[None], slots) for p in pose])
    clear = np.abs(gap) > 1e-6
    assert hits[clear].tolist() == (gap[clear] < 0).tolist() and hits.any() and not hits.all()
    # a cube 0.05 into a face of the other reads 0.05 deep
    assert verdict.payload_gap(np, np.array([0.95, 0, -0.5, 1, 0, 0, 0]), slots, np.array([1.0, 0, 0, 0])) \
        == pytest.approx(-0.05)
    as_jax = verdict.payload_gap(jnp, jnp.asarray(qpos), jnp.asarray(np.broadcast_to(slots, (400, 2, 3))),
                                 jnp.tile(jnp.array([1.0, 0, 0, 0]), (400, 1)))
    np.testing.assert_allclose(np.asarray(as_jax), gap, atol=1e-5)


def test_structure_is_placed_in_the_base_frame():
    # the same physical situation seen from a foothold on the -x face of module 0
    frame = np.array([[0, 0, -1, -0.5], [0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]], dtype=float)
    rot = frame[:3, :3]
    cells = np.array([[0, 0, 0], [0, 0, 1], [-1, 0, 1], [-2, 0, 1]])  # column beside it along -x
    # in that base frame the column sits at base x = +1 (world z = 1)
    assert np.allclose(rot.T @ (np.array([-1.0, 0, 1]) - frame[:3, 3]), [1, 0, 0.5])
    hit, = run([physics_batch.Trajectory(quintic(ZERO, np.array([0.0, 1.2, 0.0, 0.0, 0.0])), frame, cells, False)])
    assert not hit.passed and "collision" in hit.reason


def test_motion_is_cut_at_walks_grasps_and_moves():
    entry = generate.scrambled_task(0, 6, 3)
    motion = handling.execute_plan(entry.task, entry.reference_plan, dt=0.05)
    stretches = physics_batch.trajectories_from_motion(motion)
    assert sum(t.label["stop"] - t.label["start"] for t in stretches) == motion.n_samples
    for t in stretches:
        span = slice(t.label["start"], t.label["stop"])
        assert len(set(motion.foothold[span])) == 1 and len(set(motion.carried[span])) == 1
        assert t.carried == (t.label["carried"] >= 0)
        assert len(t.cells) == motion.positions.shape[1] - t.carried
    results = val.validate(physics_batch.make_batch(stretches), "cpu")
    reports = val.move_reports(stretches, results)
    assert [r["move"] for r in reports] == list(range(len(entry.reference_plan)))
    assert all(r["passed"] for r in reports), reports
    assert all(r["max_error"] < verdict.TRACKING_TOL for r in reports)


def test_paint_colours_slots_by_module_type():
    model = mjmodel.structure_model(3)
    mjmodel.paint(model, ["core", "camera", "fuel_tank"], carried_type="solar")
    lay = mjmodel.layout(model)
    np.testing.assert_allclose(model.geom_rgba[lay.slot_geoms[0]], mjmodel.TYPE_COLOURS["core"])
    np.testing.assert_allclose(model.geom_rgba[lay.slot_geoms[1]], mjmodel.TYPE_COLOURS["camera"])
    np.testing.assert_allclose(model.geom_rgba[lay.slot_geoms[2]], mjmodel.type_colour("fuel_tank"))
    np.testing.assert_allclose(model.geom_rgba[model.geom("payload_visual").id], mjmodel.TYPE_COLOURS["solar"])
    assert mjmodel.type_colour("fuel_tank") != mjmodel.type_colour("radiator")
    assert not np.allclose(mjmodel.structure_model(3).geom_rgba[lay.slot_geoms[0]], mjmodel.TYPE_COLOURS["core"])


def test_structure_after_release_has_the_module_in_its_new_cell():
    # Regression: the lift-off after a release used the structure from before the move, so the
    # arm seemed to pass through the module's old cell (scramble-n8-f3-s1, move 1: "link3
    # penetrates the structure by 0.501").
    from reconfig.arm.motion import structure_timeline

    entry = generate.scrambled_task(1, 8, 3)
    motion = handling.execute_plan(entry.task, entry.reference_plan)
    spans = structure_timeline(motion)
    assert [sp.moves_done for sp in spans] == list(range(len(entry.reference_plan) + 1))
    trajectories = physics_batch.trajectories_from_motion(motion)
    after_release = [t for t in trajectories if t.label["move"] == 1 and t.label["start"] == spans[2].start]
    assert after_release, "no stretch starts at the release of move 1"
    moved = entry.reference_plan[1][0]
    cells = {tuple(c) for c in after_release[0].cells}
    assert tuple(motion.positions[2][moved]) in cells and tuple(motion.positions[1][moved]) not in cells
    assert all(r.passed for r in val.validate(physics_batch.make_batch(after_release), "cpu"))
