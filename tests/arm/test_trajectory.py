"""Quintic joint segments and straight-line Cartesian segments."""

import numpy as np
import pytest

from reconfig.arm import kinematics as kin
from reconfig.arm import trajectory as traj

DT = 0.05


def test_quintic_meets_its_boundary_conditions():
    q0, q1, T = np.array([0.1, -0.4, 1.0]), np.array([1.2, 0.3, -0.5]), 3.7
    pos, vel, acc = traj.quintic(q0, q1, T, np.array([0.0, T]))
    np.testing.assert_allclose(pos[0], q0, atol=1e-15)
    np.testing.assert_allclose(pos[1], q1, atol=1e-12)
    np.testing.assert_allclose(vel, 0.0, atol=1e-12)
    np.testing.assert_allclose(acc, 0.0, atol=1e-12)


def test_quintic_derivatives_match_finite_differences():
    q0, q1, T = np.zeros(2), np.array([1.0, -2.0]), 2.0
    t = np.linspace(0.1, 1.9, 7)
    h = 1e-5
    pos, vel, acc = traj.quintic(q0, q1, T, t)
    p_plus, v_plus, _ = traj.quintic(q0, q1, T, t + h)
    p_minus, v_minus, _ = traj.quintic(q0, q1, T, t - h)
    np.testing.assert_allclose(vel, (p_plus - p_minus) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(acc, (v_plus - v_minus) / (2 * h), atol=1e-6)


def test_quintic_duration_is_tight_on_the_limits():
    q0, q1 = np.zeros(5), np.array([2.0, 0.1, -0.05, 0.0, 0.01])
    T = traj.quintic_duration(q0, q1)
    t = np.linspace(0, T, 4001)
    _, vel, acc = traj.quintic(q0, q1, T, t)
    ratio = max(np.max(np.abs(vel) / kin.MAX_JOINT_SPEED), np.sqrt(np.max(np.abs(acc) / kin.MAX_JOINT_ACCEL)))
    assert ratio == pytest.approx(1.0, abs=1e-4)


def test_joint_segment_ends_at_the_goal_within_limits():
    q0, q1 = np.array([0.3, 0.5, 1.0, 0.4, 0.2]), np.array([-1.0, 0.2, 1.5, -0.4, 3.0])
    q = traj.joint_segment(q0, q1, DT)
    np.testing.assert_allclose(q[-1], q1, atol=1e-12)
    full = np.vstack([q0, q])
    assert np.all(np.abs(traj.sample_velocities(full, DT)) <= kin.MAX_JOINT_SPEED + 1e-9)
    assert np.all(np.abs(np.diff(full, 2, axis=0)) / DT**2 <= kin.MAX_JOINT_ACCEL + 1e-9)


def test_joint_segment_refuses_ends_outside_the_limits():
    with pytest.raises(traj.SegmentError):
        traj.joint_segment(np.zeros(5), np.array([0, 0, 3.0, 0, 0]), DT)


@pytest.mark.parametrize("seed", range(3))
def test_cartesian_segment_stays_on_the_line(seed):
    rng = np.random.default_rng(seed)
    q0 = np.array([0.3, 0.5, 1.0, 0.4, 0.2]) + rng.normal(0, 0.1, 5)
    start = kin.forward_kinematics(q0)
    end = start.copy()
    end[:3, 3] -= 0.8 * start[:3, 2]  # back along the tool axis, as approach and retreat do
    q = traj.cartesian_segment(start, end, q0, DT)
    tips = kin.forward_kinematics(q)
    d = end[:3, 3] - start[:3, 3]
    rel = tips[:, :3, 3] - start[:3, 3]
    off_line = rel - np.outer(rel @ d / (d @ d), d)
    assert np.max(np.linalg.norm(off_line, axis=1)) < 1e-9
    along = rel @ d / (d @ d)
    assert np.all(np.diff(along) >= -1e-12) and along[-1] == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(tips[:, :3, :3], np.broadcast_to(start[:3, :3], tips[:, :3, :3].shape), atol=1e-9)
    full = np.vstack([q0, q])
    assert np.all(np.abs(traj.sample_velocities(full, DT)) <= kin.MAX_JOINT_SPEED + 1e-9)
    assert kin.within_limits(q).all()


def test_cartesian_segment_out_of_reach_is_an_error():
    q0 = np.array([0.0, 0.3, 0.3, 0.3, 0.0])
    start = kin.forward_kinematics(q0)
    end = start.copy()
    end[:3, 3] += [4.0, 0.0, 0.0]
    with pytest.raises(traj.SegmentError, match="out of reach"):
        traj.cartesian_segment(start, end, q0, DT)
