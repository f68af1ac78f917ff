"""The complete collision model on C MuJoCo: the arm's links against each other (chain
neighbours allowed), L1 and the tool plate against the structure, and the carried module against
the arm's own links, each as a planted collision that must fail for its reason, next to a clear
pose that must pass. (MJX probes the same self pairs but not the tool plate against the
structure: it has no cylinder-box collision.)"""

import numpy as np
import pytest

from reconfig.physics import batch as physics_batch
from reconfig.physics import mjmodel, verdict
from reconfig.physics import validate as val

BASE = np.eye(4)
BASE[2, 3] = 0.5
FOOTHOLD = np.array([[0, 0, 0]])
HOLD = 20  # samples of each static pose


def still(q, cells=FOOTHOLD, carried=False, base=BASE) -> physics_batch.Trajectory:
    return physics_batch.Trajectory(np.tile(np.asarray(q, dtype=float), (HOLD, 1)), base, cells, carried)


def run(*trajectories):
    return val.validate(physics_batch.make_batch(list(trajectories)), "cpu")


#: Folded poses found by searching MuJoCo's own distances: each brings exactly one disallowed
#: pair of arm parts together (depth in module edges) while the arm stays clear of the structure.
SELF_CASES = [
    pytest.param([0, -1.19, -2.47, -1.3, -3.44], False, "link1 (self-collision)", id="L1-L4"),
    pytest.param([0, -0.28, 2.4, 1.79, 1.11], False, "link2 (self-collision)", id="L2-tool-plate"),
    pytest.param([0, 0.16, 1.56, 2.47, 0.0], True, "link2 (self-collision)", id="L2-carried-module"),
]


@pytest.mark.parametrize("q, carried, collider", SELF_CASES)
def test_arm_parts_meeting_each_other_fail_as_self_collision(q, carried, collider):
    hit, clear = run(still(q, carried=carried), still(np.zeros(5), carried=carried))
    assert not hit.passed
    assert hit.reason.startswith(f"collision: {collider} penetrates the arm's own parts")
    assert hit.penetration > 0.05
    assert clear.passed, clear.reason


def test_chain_neighbours_and_the_held_module_may_touch():
    # L4 and the tool plate touch the module the tool holds, and each link its neighbours at
    # the joints, by design: straight and folded to the joint limits, none of it counts
    limit = 5 * np.pi / 6 - 0.01
    poses = [(np.zeros(5), True), ([0, 0, limit, 0, 0], True), ([0, 0, 0, limit, 0], False), ([0, 0, 0, -limit, 1.0], False)]
    results = run(*(still(q, carried=held) for q, held in poses))
    assert all(r.passed for r in results), [r.reason for r in results]
    assert max(r.penetration for r in results) < verdict.PENETRATION_TOL
    # folding J4 that far while holding a module brings the module onto L3: a real collision
    folded, = run(still([0, 0, 0, limit, 0], carried=True))
    assert folded.reason.startswith("collision: link3 (self-collision)")


def test_link1_in_an_occupied_cell_fails():
    # the cell above the foothold is occupied: L1 stands in it (L2 starts at its top face)
    hit, clear = run(still(np.zeros(5), cells=np.array([[0, 0, 0], [0, 0, 1]])), still(np.zeros(5)))
    assert not hit.passed and hit.reason.startswith("collision: link1 penetrates the structure")
    assert hit.penetration > 0.1
    assert clear.passed and clear.penetration < verdict.PENETRATION_TOL  # L1 clear of its foothold


def test_tool_plate_into_a_module_fails_while_l4_is_clear():
    # arm straight up from 0.28 beside the face centre: the plate (radius 0.3) overlaps the top
    # of cell (1, 0, 5) by 0.04 in z (0.08 sideways); L4 (radius 0.1) passes 0.12 from it
    base = BASE.copy()
    base[0, 3] = 0.28
    cells = np.array([[0, 0, 0], [1, 0, 5]])
    hit, = run(still(np.zeros(5), cells=cells, base=base))
    assert not hit.passed and hit.reason.startswith("collision: tool plate penetrates the structure")
    assert hit.penetration == pytest.approx(2 * mjmodel.PLATE_HALF, abs=2e-3)
    lower = base.copy()
    lower[2, 3] += 0.05  # the plate 0.01 above the cell's top face: clear
    clear, = run(still(np.zeros(5), cells=cells, base=lower))
    assert clear.passed, clear.reason
