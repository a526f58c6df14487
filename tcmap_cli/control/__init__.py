"""Robot shape control: robot link, stub servers, Jacobian control law, closed loop.

Layers, bottom up: :mod:`~tcmap_cli.control.pose` (poses, increments), :mod:`.protocol` (the
open_abb wire format), :mod:`.link` (one robot's TCP client), :mod:`.config` (irb120.yaml),
:mod:`.safety` (pure checks), :mod:`.cell` (all robots; the only way motion is sent),
:mod:`.law` (eqs. 24–26), :mod:`.loop` (closed loop against a :class:`ShapeSource`),
:mod:`.sources`, :mod:`.handles` + :mod:`.oracle_source` + :mod:`.sim_source` (the simulator
driven by the robots), :mod:`.stub` (fake servers), :mod:`.session` (one ``tcmap control`` run).
"""

from tcmap_cli.control.cell import MovePlan, RobotCell
from tcmap_cli.control.config import ControlConfig, ControlOptions, RobotConfig, load_config
from tcmap_cli.control.handles import RobotHandles
from tcmap_cli.control.law import (
    GripperBuffer,
    StopReason,
    control_action,
    dither_action,
    estimate_interaction,
    excited_directions,
    exploratory_actions,
    stop_reason,
)
from tcmap_cli.control.link import LinkState, LinkTimeouts, RobotLink
from tcmap_cli.control.loop import (
    IterationRecord,
    Observation,
    RunLog,
    RunResult,
    ShapeSource,
    run_control,
)
from tcmap_cli.control.pose import IncrementFrame, Pose, compose_increment
from tcmap_cli.control.sim_source import SimShapeSource
from tcmap_cli.control.sources import LinearSheetSource, PipelineShapeSource, PoseProvider
from tcmap_cli.control.stub import Fault, StubRobot, run_stubs

__all__ = [
    "ControlConfig",
    "ControlOptions",
    "Fault",
    "GripperBuffer",
    "IncrementFrame",
    "IterationRecord",
    "LinearSheetSource",
    "LinkState",
    "LinkTimeouts",
    "MovePlan",
    "Observation",
    "PipelineShapeSource",
    "Pose",
    "PoseProvider",
    "RobotCell",
    "RobotConfig",
    "RobotHandles",
    "RobotLink",
    "RunLog",
    "RunResult",
    "ShapeSource",
    "SimShapeSource",
    "StopReason",
    "StubRobot",
    "compose_increment",
    "control_action",
    "dither_action",
    "estimate_interaction",
    "excited_directions",
    "exploratory_actions",
    "load_config",
    "run_control",
    "run_stubs",
    "stop_reason",
]
