"""Pose values: the mean of poses (the other pose math is tested with the protocol)."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tcmap_cli.errors import ControlError
from tcmap_cli.robot.pose import Pose, mean_pose, pose_difference


def test_the_mean_of_two_poses_is_halfway_in_position_and_rotation():
    a = Pose.from_rotation([0.0, -150.0, 100.0], Rotation.from_euler("x", 180, degrees=True))
    turn = Rotation.from_euler("z", 20, degrees=True)
    b = Pose.from_rotation([10.0, -140.0, 104.0], turn * a.rotation)
    m = mean_pose([a, b])
    np.testing.assert_allclose(m.position_mm, [5.0, -145.0, 102.0])
    half = Pose.from_rotation(
        m.position_mm, Rotation.from_euler("z", 10, degrees=True) * a.rotation
    )
    dt, dr = pose_difference(m, half)
    assert dt < 1e-9 and math.degrees(dr) < 1e-6


def test_the_mean_ignores_the_quaternions_sign_and_of_one_pose_is_that_pose():
    q = Rotation.from_rotvec([0.1, -0.2, 0.3]).as_quat(scalar_first=True)
    a, b = Pose([1.0, 2.0, 3.0], q), Pose([1.0, 2.0, 3.0], -q)  # the same orientation
    for poses in ([a], [a, b]):
        dt, dr = pose_difference(mean_pose(poses), a)
        assert dt < 1e-12 and dr < 1e-9


def test_the_mean_of_no_poses_is_refused():
    with pytest.raises(ControlError, match="the mean of no poses"):
        mean_pose([])
