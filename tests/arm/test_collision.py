"""The arm's own collision checks (``reconfig.arm.collision``) against the physics model's
geometry: each case of the complete collision model (links L1..L4 and the tool plate against the
structure, the links against each other, the carried module against the links) is caught, and
on random poses the checks agree with MuJoCo's own distances within the sampling slack."""

import mujoco
import numpy as np
import pytest

from reconfig.arm import collision
from reconfig.arm.constants import PENETRATION_TOL
from reconfig.physics import batch as physics_batch
from reconfig.physics import mjmodel

BASE = np.eye(4)
BASE[2, 3] = 0.5
GRIP = np.eye(4)
GRIP[2, 3] = 0.5  # the held module's centre, 0.5 along the tool's z (as in the physics model)
FOLDED = {  # poses that bring one disallowed pair of arm parts together (see tests/physics)
    "L1-L4": ([0, -1.19, -2.47, -1.3, -3.44], None),
    "L2-tool plate": ([0, -0.28, 2.4, 1.79, 1.11], None),
    "L2-carried module": ([0, 0.16, 1.56, 2.47, 0.0], GRIP),
}


@pytest.mark.parametrize("name", FOLDED)
def test_arm_parts_meeting_each_other_are_caught(name):
    q, grip = FOLDED[name]
    assert collision.self_hits(np.array([q]), grip)
    assert not collision.self_hits(np.zeros((1, 5)), GRIP)  # straight, holding a module


def test_link1_and_the_tool_plate_against_the_structure():
    straight = np.zeros((1, 5))
    assert collision.arm_hits(BASE, straight, np.array([[0, 0, 0], [0, 0, 1]]))  # L1 in an occupied cell
    assert not collision.arm_hits(BASE, straight, np.array([[0, 0, 0]]))  # L1 on its foothold: fine
    beside = BASE.copy()
    beside[0, 3] = 0.28  # the plate overlaps the top of cell (1, 0, 5); L4 passes 0.12 from it
    assert collision.arm_hits(beside, straight, np.array([[0, 0, 0], [1, 0, 5]]))
    beside[2, 3] += 0.05  # the plate 0.01 above that cell
    assert not collision.arm_hits(beside, straight, np.array([[0, 0, 0], [1, 0, 5]]))


def test_checks_agree_with_the_physics_geometry_on_random_poses():
    column = np.array([[0, 0, 0]] + [[1, 0, z] for z in range(8)])
    model = mjmodel.structure_model(len(column))
    lay = mjmodel.layout(model)
    data = mujoco.MjData(model)
    gid = lambda name: model.geom(name).id  # noqa: E731
    arm_parts = [gid(n) for n in ("link1_visual", "link2_visual", "link3_visual", "link4_visual", "tool_plate")]
    allowed = {frozenset(p) for p in mjmodel.ALLOWED_SELF_PAIRS}
    parts = [gid(n) for n in mjmodel.SELF_GEOMS]
    pairs = [(a, b) for i, a in enumerate(parts) for b in parts[i + 1:]
             if frozenset((model.body(model.geom_bodyid[a]).name, model.body(model.geom_bodyid[b]).name)) not in allowed]
    rng = np.random.default_rng(5)
    slack = 0.01  # sampling of the links (0.05) and the plate
    hits = [0, 0]
    for q in rng.uniform(-2.6, 2.6, (250, 5)):
        batch = physics_batch.make_batch([physics_batch.Trajectory(q[None], BASE, column, True)])
        data.qpos[lay.arm_qpos] = q
        data.qpos[lay.payload_qpos : lay.payload_qpos + 7] = batch.payload_qpos[0]
        data.mocap_pos[lay.slot_mocap] = batch.slot_pos[0]
        data.mocap_quat[lay.slot_mocap] = batch.slot_quat[0]
        mujoco.mj_kinematics(model, data)
        # the structure (L1 stands on the foothold, slot 0, by design)
        depth = -min(mujoco.mj_geomDistance(model, data, a, s, 2.0, None)
                     for a in arm_parts for s in lay.slot_geoms if not (a == arm_parts[0] and s == lay.slot_geoms[0]))
        hit = collision.arm_hits(BASE, q[None], column, self_check=False)
        assert not (depth > PENETRATION_TOL + slack and not hit), (q, depth)
        assert not (hit and depth < PENETRATION_TOL / 2 - slack), (q, depth)
        depth_self = -min(mujoco.mj_geomDistance(model, data, a, b, 2.0, None) for a, b in pairs)
        hit_self = collision.self_hits(q[None], GRIP)
        assert not (depth_self > PENETRATION_TOL + slack and not hit_self), (q, depth_self)
        assert not (hit_self and depth_self < PENETRATION_TOL - slack), (q, depth_self)
        hits[0] += hit
        hits[1] += hit_self
    assert hits[0] > 20 and hits[1] > 20


def test_neighbourhood_checks_equal_checking_every_cell():
    # arm_hits looks only at the occupied cells near each point (``Occupancy``), module_hits only
    # at cells near the poses' box: the verdicts equal the brute-force test against every cell
    from reconfig.arm import kinematics as kin
    from reconfig.core import generate

    cells = generate.scrambled_task(7, 16, 10).task.positions.astype(np.float64)
    rng = np.random.default_rng(3)

    def every_cell(base, q):
        points = collision.link_points(base, q).reshape(-1, 3)
        gap = np.maximum(np.abs(points[:, None] - cells[None]) - 0.5, 0.0)
        tools = base @ kin.forward_kinematics(q)
        plate = (np.einsum("sij,pj->spi", tools[:, :3, :3], collision.PLATE_POINTS) + tools[:, None, :3, 3]).reshape(-1, 3)
        return bool(np.any(np.linalg.norm(gap, axis=2) < collision.ARM_RADIUS - PENETRATION_TOL)
                    or np.any(0.5 - np.max(np.abs(plate[:, None] - cells[None]), axis=2) > PENETRATION_TOL / 2))

    verdicts = []
    for _ in range(300):
        base = np.eye(4)
        base[:3, 3] = cells[rng.integers(len(cells))] + 0.5 * np.eye(3)[rng.integers(3)]
        q = rng.uniform(-1.5, 1.5, (int(rng.integers(1, 6)), 5))
        hit = collision.arm_hits(base, q, cells, self_check=False)
        assert hit == every_cell(base, q)
        verdicts.append(hit)
        poses = base @ kin.forward_kinematics(q) @ GRIP
        assert collision.module_hits(poses, cells) == any(collision.module_hits(poses, c[None]) for c in cells)
    assert 30 < sum(verdicts) < 270
    with pytest.raises(ValueError, match="cells"):
        collision.Occupancy(np.array([[0.5, 0.0, 0.0]]))
