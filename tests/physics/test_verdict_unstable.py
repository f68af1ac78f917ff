"""Physics validation fails a trajectory whose numbers are not numbers or whose simulation
MuJoCo gave up on, each with its reason (NaN comparisons would otherwise pass it)."""

import dataclasses

import numpy as np
import pytest

from reconfig.arm import handling
from reconfig.core import generate
from reconfig.physics import batch as physics_batch
from reconfig.physics import validate as val


@pytest.fixture(scope="module")
def stretch():
    entry = generate.scrambled_task(3, 5, 2)
    motion = handling.execute_plan(entry.task, entry.reference_plan)
    return max(physics_batch.trajectories_from_motion(motion), key=lambda t: len(t.q))


def _with_q(t, value):
    q = t.q.copy()
    q[len(q) // 2:, 1] = value
    return dataclasses.replace(t, q=q)


def test_non_finite_and_diverging_trajectories_fail_with_their_reason(stretch):
    good, nan, huge = val.validate(physics_batch.make_batch([stretch, _with_q(stretch, np.nan), _with_q(stretch, 1e11)]), "cpu")
    half = len(stretch.q) // 2
    assert good.passed and good.non_finite == 0 and good.stalled == 0
    assert not nan.passed and nan.reason.startswith("unstable simulation: non-finite joint angles")
    assert nan.first_failure in (half - 1, half)  # the commanded velocity (a gradient) is NaN a sample early
    # a finite but huge command: MuJoCo warns ("huge value in CTRL") and the rollout stops there
    assert not huge.passed and huge.stalled == 1 and huge.first_failure >= half - 1
    assert huge.reason.startswith("unstable simulation: MuJoCo warned")
