"""The robot cell against stub robots: which robots it accepts before any motion."""

import pytest
import yaml

from tcmap_cli.control.config import example_config_text, parse_config
from tcmap_cli.errors import ControlError
from tcmap_cli.robot.cell import RobotCell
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
