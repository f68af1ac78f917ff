"""MJX and C MuJoCo give the same verdicts and numbers within ``verdict.AGREEMENT`` on the same
batch. MJX compiles slowly on a CPU: one tiny batch (7 trajectories of 5 steps), one compile
(about 35 s of CPU time, most of it XLA compiling one MJX step; marked slow)."""

import numpy as np
import pytest

from reconfig.physics import batch as physics_batch
from reconfig.physics import mjmodel, verdict
from reconfig.physics import validate as val

CELLS = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 1], [1, 0, 2]])
BASE = np.eye(4)
BASE[2, 3] = 0.5
pytestmark = pytest.mark.slow


def edge_pose(distance: float) -> np.ndarray:
    """Joint angles that pass link L2's axis ``distance`` from the upper edge of cell (1, 0, 2),
    link L3 standing straight up above the cell."""
    a = np.arccos(distance / np.hypot(0.5, 1.0)) - np.arctan2(1.0, 0.5)
    return np.array([0.0, a, -a, 0.0, 0.0])


@pytest.fixture(scope="module")
def both():
    steps = 5
    cases = [
        (np.array([0.5, -1.2, -0.6, -0.3, 0.4]), False),  # in free space
        (edge_pose(mjmodel.ARM_RADIUS - 0.05), False),  # 0.05 into the edge
        (edge_pose(mjmodel.ARM_RADIUS + 0.05), False),  # 0.05 clear of it
        (np.array([0.0, -0.6, -0.6, -0.3, 0.0]), True),  # holding a module
    ]
    trajectories = [physics_batch.Trajectory(np.tile(q, (steps, 1)), BASE, CELLS, held) for q, held in cases]
    # the collision model's cases MJX can probe: the arm folded onto itself, the carried module
    # onto L2, L1 standing in an occupied cell (MJX cannot probe the tool plate: no cylinder-box)
    foothold = CELLS[:1]
    trajectories += [
        physics_batch.Trajectory(np.tile([0, -1.19, -2.47, -1.3, -3.44], (steps, 1)), BASE, foothold, False),
        physics_batch.Trajectory(np.tile([0, 0.16, 1.56, 2.47, 0.0], (steps, 1)), BASE, foothold, True),
        physics_batch.Trajectory(np.zeros((steps, 5)), BASE, np.array([[0, 0, 0], [0, 0, 1]]), False),
    ]
    batch = physics_batch.make_batch(trajectories)
    return val.validate(batch, "cpu"), val.validate(batch, "mjx")


def test_expected_verdicts(both):
    cpu, _ = both
    assert [v.passed for v in cpu] == [True, False, True, True, False, False, False]
    assert [v.reason.split(" penetrates")[0] for v in cpu[4:]] == [
        "collision: link1 (self-collision)", "collision: link2 (self-collision)", "collision: link1"]
    assert cpu[1].reason.startswith("collision: link2")
    assert cpu[1].penetration == pytest.approx(0.05, abs=2e-3)
    assert cpu[2].clearance == pytest.approx(0.05, abs=2e-3)


def test_backends_agree(both):
    cpu, mjx = both
    for k, (a, b) in enumerate(zip(cpu, mjx)):
        assert a.passed == b.passed
        assert (a.reason or "").split(" by ")[0] == (b.reason or "").split(" by ")[0]
        # deep penetrations (the collision model's cases, 0.1 and more) read differently in
        # MJX's capsule-box collision; only their verdicts are compared
        for key, tol in verdict.AGREEMENT.items() if k < 4 else ():
            assert getattr(a, key) == pytest.approx(getattr(b, key), abs=tol), key
