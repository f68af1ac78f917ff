"""Arm kinematics: FK against MuJoCo's own kinematics of the physics model, IK branches, limits."""

import mujoco
import numpy as np
import pytest

from reconfig.arm import kinematics as kin
from reconfig.physics.mjmodel import arm_spec


def random_q(rng, n):
    lo, hi = kin.JOINT_LIMITS[:, 0], kin.JOINT_LIMITS[:, 1]
    return rng.uniform(lo, hi, size=(n, 5))


def test_fk_matches_mujoco_at_random_angles():
    model = arm_spec().compile()
    data = mujoco.MjData(model)
    site = model.site("tool").id
    joints = [model.joint(f"j{k + 1}").qposadr[0] for k in range(5)]
    for q in random_q(np.random.default_rng(0), 200):
        data.qpos[:] = 0
        data.qpos[joints] = q
        mujoco.mj_kinematics(model, data)
        pose = kin.forward_kinematics(q)
        np.testing.assert_allclose(pose[:3, 3], data.site_xpos[site], atol=1e-9)
        np.testing.assert_allclose(pose[:3, :3], data.site_xmat[site].reshape(3, 3), atol=1e-9)


def test_fk_zero_stands_straight_out():
    expected = np.eye(4)
    expected[2, 3] = kin.REACH
    np.testing.assert_allclose(kin.forward_kinematics(np.zeros(5)), expected, atol=1e-15)


def test_fk_batched_equals_single():
    qs = random_q(np.random.default_rng(1), 12).reshape(3, 4, 5)
    batch = kin.forward_kinematics(qs)
    for idx in np.ndindex(3, 4):
        np.testing.assert_allclose(batch[idx], kin.forward_kinematics(qs[idx]), atol=1e-14)


def test_ik_then_fk_returns_the_pose_on_every_branch():
    rng = np.random.default_rng(2)
    seen = set()
    for q in random_q(rng, 400):
        pose = kin.forward_kinematics(q)
        result = kin.inverse_kinematics(pose, q1_hint=q[0])
        assert result.reachable
        assert len(result.solutions) == len(result.branches) <= 4
        for sol, branch in zip(result.solutions, result.branches):
            assert kin.pose_error(kin.forward_kinematics(sol), pose) < 1e-9
            assert kin.within_limits(sol)
            seen.add(branch)
        # the configuration that made the pose is one of the branches (up to whole roll turns)
        assert any(np.allclose(kin.shift_rolls(s, q), q, atol=1e-7) for s in result.solutions)
    assert seen == set(kin.BRANCHES)


def test_generic_pose_has_four_distinct_branches():
    q = np.array([0.4, 0.3, 0.9, -0.5, 0.2])
    result = kin.inverse_kinematics(kin.forward_kinematics(q))
    assert result.branches == kin.BRANCHES
    assert len({tuple(np.round(s, 9)) for s in result.solutions}) == 4


def test_nearest_solution_picks_the_branch_and_turns_of_the_previous_configuration():
    rng = np.random.default_rng(3)
    for q in random_q(rng, 100):
        sol, reason = kin.nearest_solution(kin.forward_kinematics(q), q + rng.normal(0, 1e-3, 5))
        assert reason is None
        np.testing.assert_allclose(sol, q, atol=1e-7)


def test_unreachable_position_is_reported():
    pose = np.eye(4)
    pose[:3, 3] = [0.0, 0.0, 7.0]
    result = kin.inverse_kinematics(pose)
    assert not result.reachable and result.reason.startswith("out of reach")
    assert kin.nearest_solution(pose, np.zeros(5)) == (None, result.reason)


def test_orientation_outside_the_arm_plane_is_reported():
    # wrist in the x-z plane, tool axis along y: a 5-DOF arm cannot tilt out of its plane
    pose = np.eye(4)
    pose[:3, :3] = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    pose[:3, 3] = [2.0, 0.0, 2.0]
    result = kin.inverse_kinematics(pose)
    assert not result.reachable and result.reason.startswith("orientation")


def test_poses_needing_an_elbow_beyond_its_limit_are_unreachable():
    q = np.array([0.2, 0.1, 2.9, 0.3, 0.0])  # |q3| > 150 deg on every branch
    assert not kin.within_limits(q)
    result = kin.inverse_kinematics(kin.forward_kinematics(q))
    assert not result.reachable and result.reason.startswith("joint limits")


@pytest.mark.parametrize("j", range(5))
def test_within_limits_per_joint(j):
    q = np.zeros(5)
    q[j] = kin.JOINT_LIMITS[j, 1] + 1e-3
    assert not kin.within_limits(q)
    q[j] = kin.JOINT_LIMITS[j, 1]
    assert kin.within_limits(q)


def test_joint_positions_follow_the_chain_of_transforms():
    rng = np.random.default_rng(4)
    for q in random_q(rng, 20):
        frames = [kin.rot_z(q[0]) @ kin.trans_z(kin.L1)]
        for joint, length in zip((1, 2, 3), kin.LINKS[1:]):
            frames.append(frames[-1] @ kin.rot_y(q[joint]) @ kin.trans_z(float(length)))
        expected = np.vstack([np.zeros(3), [f[:3, 3] for f in frames]])
        np.testing.assert_allclose(kin.joint_positions(q), expected, atol=1e-12)
        np.testing.assert_allclose(kin.joint_positions(q)[-1], kin.forward_kinematics(q)[:3, 3], atol=1e-12)


def test_solve_path_picks_what_shift_rolls_picks():
    # solve_path's per-sample branch choice in floats equals shift_rolls + argmin on arrays
    rng = np.random.default_rng(2)
    q0 = rng.uniform(-1.0, 1.0, 5)
    poses = kin.forward_kinematics(q0 + np.linspace(0, 1, 40)[:, None] * rng.uniform(-1.5, 1.5, 5))
    q, reason, m = kin.solve_path(poses, q0)
    assert reason is None and m == 40
    solutions, valid, _ = kin.inverse_kinematics_batch(poses, q1_hint=float(q0[0]))
    prev = q0
    for s in range(40):
        shifted = kin.shift_rolls(solutions[s][valid[s]], prev)
        prev = shifted[np.argmin(np.abs(shifted - prev).max(axis=1))]
        np.testing.assert_array_equal(q[s], prev)


def _per_sample(solutions, valid, q_start):
    """solve_path's choice sample by sample, as it was written before ``kin._settle``: in floats,
    each sample's valid branches shifted by whole roll turns nearest the previous choice."""
    import math

    q_prev = [float(x) for x in q_start]
    out = np.empty((len(solutions), 5))
    branches, valid = solutions.tolist(), valid.tolist()
    for m in range(len(solutions)):
        best, gap = None, math.inf
        for q, ok in zip(branches[m], valid[m]):
            if ok:
                for a, low, high in kin._ROLL_LIMITS:
                    shifted = q[a] + kin._TURN * round((q_prev[a] - q[a]) / kin._TURN)
                    q[a] = shifted - kin._TURN if shifted > high else shifted + kin._TURN if shifted < low else shifted
                d = max(abs(x - y) for x, y in zip(q, q_prev))
                if d < gap:
                    best, gap = q, d
        out[m] = q_prev = best
    return out


def _reachable_paths(rng, count, m, drift, noise):
    """``count`` IK batches (solutions, valid, q_start) of ``m`` poses, every pose reachable:
    joint paths drifting by up to ``drift`` rad, with Gaussian ``noise`` (jumps between branches)."""
    lo, hi = kin.JOINT_LIMITS[:, 0], kin.JOINT_LIMITS[:, 1]
    out = []
    while len(out) < count:
        q0 = rng.uniform(lo, hi)
        qs = q0 + np.linspace(0, 1, m)[:, None] * rng.uniform(-drift, drift, 5) + rng.normal(0, noise, (m, 5))
        start = q0 if len(out) % 2 else rng.uniform(lo, hi)
        solutions, valid, reason = kin.inverse_kinematics_batch(kin.forward_kinematics(qs), q1_hint=float(start[0]))
        if not reason.any():
            out.append((solutions, valid, start))
    return out


def test_solve_path_over_all_samples_equals_the_sample_by_sample_choice():
    # kin._settle (rounds over all samples) against the per-sample loop it replaced: bit for bit,
    # on smooth lines, long roll drifts (turn changes, limits) and noisy paths (branch changes)
    rng = np.random.default_rng(7)
    rounds = []
    original = kin._nearest

    def counted(*args):
        rounds.append(1)
        return original(*args)

    for drift, noise in ((0.5, 0.0), (12.0, 0.0), (1.0, 0.4), (6.0, 0.2)):
        for solutions, valid, start in _reachable_paths(rng, 60, int(rng.integers(2, 160)), drift, noise):
            kin._nearest = counted
            try:
                got = kin._settle(solutions, valid, start)
            finally:
                kin._nearest = original
            np.testing.assert_array_equal(got, _per_sample(solutions, valid, start))
    assert len(rounds) > 2 * 240  # some paths took more than one round
    poses = kin.forward_kinematics(np.zeros((3, 5)))
    poses[1, :3, 3] = [0.0, 0.0, 7.0]
    assert kin.solve_path(poses, np.zeros(5)) == (None, kin.REASONS[2], 1)


def test_solve_path_over_all_samples_is_faster_than_sample_by_sample():
    # the 129-sample lines of trajectory.cartesian_segment: 4-5x on an idle core, asked >= 2x
    import time

    data = _reachable_paths(np.random.default_rng(8), 100, 129, 0.5, 0.0)
    best = {}
    for name, fn in (("loop", _per_sample), ("settle", kin._settle)) * 3:
        start = time.perf_counter()
        for d in data:
            fn(*d)
        best[name] = min(best.get(name, np.inf), time.perf_counter() - start)
    assert best["loop"] > 2 * best["settle"], best
