"""The robot side: ABB IRB120 robots over open_abb, their limits, and stand-in servers.

Layers, bottom up: :mod:`~tcmap_cli.robot.pose` (poses, increments), :mod:`.protocol` (the
open_abb wire format), :mod:`.link` (one robot's TCP client), :mod:`.config` (the robots and
safety limits of an ``irb120.yaml``), :mod:`.safety` (pure checks), :mod:`.cell` (all robots;
the only way motion is sent), :mod:`.stub` (fake servers). Nothing here knows about shape
control (:mod:`tcmap_cli.control` builds on this package, never the reverse).
"""

from tcmap_cli.robot.cell import MovePlan, RobotCell
from tcmap_cli.robot.config import CellConfig, RobotConfig, SafetyConfig
from tcmap_cli.robot.link import LinkState, LinkTimeouts, RobotLink
from tcmap_cli.robot.pose import IncrementFrame, Pose, compose_increment
from tcmap_cli.robot.stub import Fault, StubRobot, run_stubs

__all__ = [
    "CellConfig",
    "Fault",
    "IncrementFrame",
    "LinkState",
    "LinkTimeouts",
    "MovePlan",
    "Pose",
    "RobotCell",
    "RobotConfig",
    "RobotLink",
    "SafetyConfig",
    "StubRobot",
    "compose_increment",
    "run_stubs",
]
