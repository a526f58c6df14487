import math

import numpy as np
import pytest
import yaml

from tcmap_cli.control.config import example_config_text, parse_config
from tcmap_cli.errors import ControlError
from tcmap_cli.robot.config import OnExceed, SpeedConfig, StepLimits
from tcmap_cli.robot.pose import Pose
from tcmap_cli.robot.safety import (
    check_separation,
    check_speed,
    check_target,
    limit_action,
    segment_point_distance,
)


@pytest.fixture
def cfg():
    return parse_config(yaml.safe_load(example_config_text()), "irb120.yaml")


def test_limit_action_clamps_each_part():
    lim = StepLimits(5.0, 2.0, OnExceed.CLAMP, 15.0, 6.0)
    u, clamped = limit_action([0.003, 0, 0, 0, 0, 0.01], lim)
    assert not clamped
    u, clamped = limit_action([0.010, 0, 0, 0, 0, math.radians(4)], lim)
    assert clamped
    assert 1000 * np.linalg.norm(u[:3]) == pytest.approx(5.0)
    assert math.degrees(np.linalg.norm(u[3:])) == pytest.approx(2.0)
    rej = StepLimits(5.0, 2.0, OnExceed.REJECT, 15.0, 6.0)
    with pytest.raises(ControlError, match=r"left: action of 10\.00 mm .* \(on_exceed: reject\)"):
        limit_action([0.010, 0, 0, 0, 0, 0], rej, "left")
    with pytest.raises(ControlError, match="6 finite numbers"):
        limit_action([np.nan] * 6, lim)


def test_target_outside_box_refused(cfg):
    left = cfg.robot("left")
    here = left.home
    out = Pose(here.position_mm + np.array([0, 0, 200]), here.quat_wxyz)
    with pytest.raises(
        ControlError,
        match=r"robot left: target \[0\.0, -120\.0, 350\.0\] mm is outside the workspace",
    ):
        check_target(left, here, out)


def test_step_over_hard_limit_refused(cfg):
    left = cfg.robot("left")
    here = left.home
    far = Pose(here.position_mm + np.array([16, 0, 0]), here.quat_wxyz)
    with pytest.raises(
        ControlError, match=r"step of 16\.00 mm / 0\.00 deg exceeds the hard limit 15 mm"
    ):
        check_target(left, here, far)
    from scipy.spatial.transform import Rotation

    turned = Pose.from_rotation(
        here.position_mm, Rotation.from_euler("z", 7, degrees=True) * here.rotation
    )
    with pytest.raises(ControlError, match=r"7\.00 deg exceeds the hard limit"):
        check_target(left, here, turned)
    check_target(left, here, Pose(here.position_mm + np.array([14, 0, 0]), here.quat_wxyz))


def test_tool_points_too_close_refused(cfg):
    left, right = cfg.robot("left"), cfg.robot("right")
    # right's tool point pretend-parked near the left's path
    right_pose = Pose([0, 45, 150], right.home.quat_wxyz)
    a = Pose([0, -40, 150], left.home.quat_wxyz)
    b = Pose([0, -41, 150], left.home.quat_wxyz)
    with pytest.raises(
        ControlError, match=r"robot left: move would bring its tool point 85\.0 mm|below safety"
    ):
        check_separation(left, a, b, [(right, right_pose)], 90.0)
    check_separation(left, a, b, [(right, right_pose)], 60.0)
    # the segment, not only its end points, is checked
    assert segment_point_distance([-10, 0, 0], [10, 0, 0], [0, 5, 0]) == pytest.approx(5.0)
    assert segment_point_distance([0, 0, 0], [0, 0, 0], [3, 4, 0]) == pytest.approx(5.0)


def test_speed_over_cap_refused(cfg):
    with pytest.raises(
        ControlError, match=r"robot left: speed 120 mm/s / 10 deg/s is over the cap 100"
    ):
        check_speed(SpeedConfig(120, 10), cfg.safety, "left")
    check_speed(SpeedConfig(100, 45), cfg.safety)
