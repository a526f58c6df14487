"""The robot cell against stub robots: which robots it accepts before any motion."""

import dataclasses

import numpy as np
import pytest
import yaml

from tcmap_cli.control.config import example_config_text, parse_config
from tcmap_cli.errors import ControlError
from tcmap_cli.robot.cell import RobotCell
from tcmap_cli.robot.config import OnExceed, Workspace
from tcmap_cli.robot.pose import IncrementFrame
from tcmap_cli.robot.safety import check_robot_type
from tcmap_cli.robot.stub import run_stubs


@pytest.fixture
def config():
    return parse_config(yaml.safe_load(example_config_text()), "irb120.yaml")


@pytest.mark.parametrize(
    ("expected", "reported"),
    [
        ("120", "IRB 120-3/0.6"),
        ("IRB 120", "IRB 120-3/0.6"),
        ("irb120", "IRB 120-3/0.6"),
        ("120-3/0.6", "IRB 120-3/0.6"),
        ("120", "IRB 120"),
    ],
)
def test_robot_type_accepted(expected, reported):
    check_robot_type(expected, reported)


@pytest.mark.parametrize(
    ("expected", "reported"),
    [
        ("120", "IRB 1200-5/0.9"),
        ("120", "IRB 1200"),
        ("120", "IRB 120T-3/0.6"),
        ("1200", "IRB 120-3/0.6"),
        ("120-3/0.6", "IRB 120-3/0.58"),
        ("120", "IRB 12"),
        ("120", ""),
        ("120", "robot"),
    ],
)
def test_robot_type_refused(expected, reported):
    with pytest.raises(ControlError, match=f"reports type '{reported}', expected '{expected}'"):
        check_robot_type(expected, reported, "left")


def test_cell_refuses_an_irb_1200_before_any_motion(config):
    with run_stubs(config, ephemeral=True) as (bound, stubs):
        stubs["left"].robot_type = "IRB 1200-5/0.9"
        with (
            RobotCell(bound) as cell,
            pytest.raises(ControlError, match=r"left .* reports type 'IRB 1200-5/0.9'"),
        ):
            cell.connect()
        assert not stubs["left"].moves
        assert not stubs["right"].moves
        assert "left" not in cell.nominal


def test_cell_accepts_the_irb_120_reply(config):
    with run_stubs(config, ephemeral=True) as (bound, stubs):
        stubs["left"].robot_type = "IRB 120-3/0.6"
        with RobotCell(bound) as cell:
            cell.connect()
            assert set(cell.nominal) == {"left", "right"}


def _floored(config, floor_mm: float, on_exceed: OnExceed = OnExceed.CLAMP):
    """``config`` with every robot's workspace floor at ``floor_mm`` and ``on_exceed``."""
    robots = tuple(
        dataclasses.replace(
            r,
            workspace=Workspace(
                np.array([*r.workspace.min_mm[:2], floor_mm]), r.workspace.max_mm, on_exceed
            ),
        )
        for r in config.robots
    )
    return dataclasses.replace(config, robots=robots)


@pytest.mark.parametrize("frame", [IncrementFrame.WOBJ, IncrementFrame.TOOL])
def test_workspace_clamp_stops_the_target_at_the_floor(config, frame):
    home = config.robot("left").home.position_mm
    with (
        run_stubs(_floored(config, home[2] - 2.0), ephemeral=True) as (bound, stubs),
        RobotCell(bound, increment_frame=frame) as cell,
    ):
        cell.connect()
        down = np.array([0.001, 0.002, -0.004, 0.0, 0.01, 0.0])  # 4 mm down: 2 mm too far
        if frame is IncrementFrame.TOOL:  # the same move given in the tool's axes
            down[:3] = cell.nominal["left"].matrix()[:3, :3].T @ down[:3]
        plan = cell.plan("left", down)
        assert plan.clamped
        np.testing.assert_allclose(plan.target.position_mm, home + [1.0, 2.0, -2.0], atol=1e-3)
        np.testing.assert_allclose(plan.u[3:], down[3:])  # the rotation is kept
        cell.execute(plan)
        lower = np.array([0.0, 0.0, -0.001, 0.0, 0.0, 0.0])  # on the floor: no move
        if frame is IncrementFrame.TOOL:
            lower[:3] = cell.nominal["left"].matrix()[:3, :3].T @ lower[:3]
        again = cell.plan("left", lower)
        np.testing.assert_allclose(again.u, 0.0, atol=1e-9)
        np.testing.assert_allclose(again.target.position_mm, home + [1.0, 2.0, -2.0], atol=1e-3)
        assert len(stubs["left"].moves) == 1


def test_workspace_clamp_leaves_a_move_inside_the_box(config):
    home = config.robot("left").home.position_mm
    with (
        run_stubs(_floored(config, home[2] - 2.0), ephemeral=True) as (bound, _),
        RobotCell(bound) as cell,
    ):
        cell.connect()
        plan = cell.plan("left", [0.0, 0.0, -0.002, 0.0, 0.0, 0.0])  # down to the floor
        assert not plan.clamped
        np.testing.assert_allclose(plan.target.position_mm, home + [0.0, 0.0, -2.0])


def test_workspace_reject_refuses_the_same_target(config):
    home = config.robot("left").home.position_mm
    cfg = _floored(config, home[2] - 2.0, OnExceed.REJECT)
    with run_stubs(cfg, ephemeral=True) as (bound, _), RobotCell(bound) as cell:
        cell.connect()
        with pytest.raises(ControlError, match=r"robot left: target .* outside the workspace box"):
            cell.plan("left", [0.0, 0.0, -0.004, 0.0, 0.0, 0.0])
