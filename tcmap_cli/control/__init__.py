"""Shape control: the Jacobian control law, the closed loop, its shape sources, a session.

Built on :mod:`tcmap_cli.robot` (robots, limits, stub servers), which knows nothing of this
package. Layers, bottom up: :mod:`~tcmap_cli.control.config` (irb120.yaml: the cell plus the
control options), :mod:`.law` (eqs. 24–26), :mod:`.loop` (closed loop against a
:class:`ShapeSource`), :mod:`.sources`, :mod:`.handles` + :mod:`.oracle_source` +
:mod:`.sim_source` (the simulator driven by the robots), :mod:`.session` (one ``tcmap control``
run).
"""

from tcmap_cli.control.config import ControlConfig, ControlOptions, load_config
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
from tcmap_cli.control.loop import (
    IterationRecord,
    Observation,
    PoseProvider,
    RunLog,
    RunResult,
    ShapeSource,
    run_control,
)
from tcmap_cli.control.sim_source import SimShapeSource
from tcmap_cli.control.sources import LinearSheetSource, PipelineShapeSource

__all__ = [
    "ControlConfig",
    "ControlOptions",
    "GripperBuffer",
    "IterationRecord",
    "LinearSheetSource",
    "Observation",
    "PipelineShapeSource",
    "PoseProvider",
    "RobotHandles",
    "RunLog",
    "RunResult",
    "ShapeSource",
    "SimShapeSource",
    "StopReason",
    "control_action",
    "dither_action",
    "estimate_interaction",
    "excited_directions",
    "exploratory_actions",
    "load_config",
    "run_control",
    "stop_reason",
]
