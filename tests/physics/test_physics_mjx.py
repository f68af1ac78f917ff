"""MJX and C MuJoCo give the same verdicts and numbers within ``verdict.AGREEMENT`` on the same
batch, and MJX split over 4 devices gives the unsharded MJX numbers. MJX compiles slowly on a CPU:
one tiny batch (9 trajectories of 5 steps), one compile here and one sharded compile in a
subprocess (tests/physics/mjx_sharded_check.py; about 45 s of CPU time each, most of it XLA
compiling one MJX step; marked slow)."""

from pathlib import Path

import numpy as np
import pytest
from four_devices import run_on_four_devices
from test_physics_validate import held_turned

from reconfig.physics import batch as physics_batch
from reconfig.physics import mjmodel, validate_mjx, verdict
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


def mjx_batch() -> physics_batch.Batch:
    """9 trajectories of 5 steps: free space, an edge 0.05 into and clear of the arm, a held module,
    the collision model's cases MJX can probe, and a held module turned 31.6 deg 0.012 clear of a
    cube (its envelope reads 0.025 into it) and 0.05 into it."""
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
    corner = 0.5 * (np.cos(np.radians(31.6)) + np.sin(np.radians(31.6)))
    trajectories += [physics_batch.Trajectory(np.tile(held_turned(0.5 - corner - gap), (steps, 1)), BASE,
                                              np.array([[0, 0, 0], [1, 0, 5]]), True) for gap in (0.012, -0.05)]
    return physics_batch.make_batch(trajectories)


@pytest.fixture(scope="module")
def batch():
    return mjx_batch()


@pytest.fixture(scope="module")
def cpu(batch):
    return val.validate(batch, "cpu")


@pytest.fixture(scope="module")
def mjx(batch):
    return val.validate(batch, "mjx")


def test_expected_verdicts(cpu):
    assert [v.passed for v in cpu] == [True, False, True, True, False, False, False, True, False]
    assert [v.reason.split(" penetrates")[0] for v in cpu[4:7]] == [
        "collision: link1 (self-collision)", "collision: link2 (self-collision)", "collision: link1"]
    assert cpu[1].reason.startswith("collision: link2")
    assert cpu[1].penetration == pytest.approx(0.05, abs=2e-3)
    assert cpu[2].clearance == pytest.approx(0.05, abs=2e-3)
    assert cpu[8].reason.startswith("collision: carried module") and cpu[8].penetration == pytest.approx(0.05, abs=2e-3)


def test_backends_agree(cpu, mjx):
    for k, (a, b) in enumerate(zip(cpu, mjx)):
        assert a.passed == b.passed
        assert (a.reason or "").split(" by ")[0] == (b.reason or "").split(" by ")[0]
        # deep penetrations (the collision model's cases, 0.1 and more) read differently in
        # MJX's capsule-box collision; only their verdicts are compared
        for key, tol in verdict.AGREEMENT.items() if k < 4 or k >= 7 else ():
            assert getattr(a, key) == pytest.approx(getattr(b, key), abs=tol), key


def test_mjx_split_over_four_devices_gives_the_unsharded_numbers(batch, mjx):
    """``reconfig.core.sharding`` on MJX validation: the 9 rows, padded to 12 over 4 devices, come
    back as 9 with the unsharded run's metrics (float32 rounding) and verdicts."""
    split = run_on_four_devices(Path(__file__).parent / "mjx_sharded_check.py")
    plain = validate_mjx.reduce(batch)  # compiled already, for the `mjx` fixture
    assert split.keys() == plain.keys() and all(len(v) == 9 for v in split.values())
    diff = max(float(np.max(np.abs(plain[k].astype(float) - np.asarray(split[k], float)))) for k in plain)
    assert diff < 1e-4, diff
    assert [v.passed for v in verdict.verdicts(split)] == [v.passed for v in mjx]
