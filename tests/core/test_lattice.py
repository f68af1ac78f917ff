"""Lattice conventions of DESIGN.md: normals, the 24 rotations, poses, rolls."""

import numpy as np
import pytest

from reconfig.core import lattice


def test_face_order_and_opposites():
    assert lattice.FACE_NORMALS.tolist() == [[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
    for f in range(6):
        assert np.array_equal(lattice.FACE_NORMALS[lattice.OPPOSITE_FACE[f]], -lattice.FACE_NORMALS[f])


def test_24_distinct_proper_rotations_identity_first():
    rots = lattice.ROTATIONS
    assert rots.shape == (24, 3, 3)
    assert np.array_equal(rots[0], np.eye(3))
    assert len({r.tobytes() for r in rots}) == 24
    for r in rots:
        assert round(np.linalg.det(r)) == 1
        assert np.array_equal(r @ r.T, np.eye(3))


def test_pose_round_trip_and_meaning():
    for q, r in enumerate(lattice.ROTATIONS):
        pose = lattice.rotation_to_pose(r)
        assert np.array_equal(lattice.pose_to_rotation(pose), r)
        for d in range(6):  # pose[d] is the body face that points along world direction d
            assert np.array_equal(r @ lattice.FACE_NORMALS[pose[d]], lattice.FACE_NORMALS[d])
            assert lattice.FACE_DIRECTION[q, pose[d]] == d
    assert tuple(lattice.POSES[0]) == lattice.IDENTITY_POSE


@pytest.mark.parametrize("pose", [[0, 1, 2, 3, 5, 4], [1, 0, 2, 3, 4, 5], [0, 0, 2, 3, 4, 5], [0, 1, 2]])
def test_bad_poses_rejected(pose):
    with pytest.raises(ValueError):
        lattice.pose_to_rotation(pose)


def test_rolls_are_right_handed_quarter_turns():
    # A quarter turn about +z takes +x to +y (right-hand rule).
    assert np.array_equal(lattice.roll_matrix(4, 1) @ [1, 0, 0], [0, 1, 0])
    assert np.array_equal(lattice.roll_matrix(5, 1) @ [1, 0, 0], [0, -1, 0])
    for d in range(6):
        assert np.array_equal(lattice.roll_matrix(d, 4), np.eye(3))
        axis = lattice.FACE_NORMALS[d]
        assert np.array_equal(lattice.roll_matrix(d, 1) @ axis, axis)
        for q in range(24):
            assert lattice.ROLL[d, 0, q] == q
            back = lattice.ROLL[d, 3, lattice.ROLL[d, 1, q]]
            assert back == q
