"""Simulation with ground truth: ARAP deformation model, RGB-D renderer, scenarios.

References
----------
Cuiral-Zueco & López-Nicolás, "Time-consistent surface maps for deformable-object shape
control", IEEE T-ASE 2025, doi:10.1109/TASE.2025.3529180 (section IV-B: ARAP simulations).
Sorkine & Alexa, "As-rigid-as-possible surface modeling", SGP 2007, doi:10.2312/SGP/SGP07/109-116.
"""

from tcmap_cli.sim.arap import ArapModel, rigid_transform
from tcmap_cli.sim.camera import D415_MODES, PinholeCamera, d415_camera, look_at
from tcmap_cli.sim.render import Renderer, Rendering, RenderOptions, corner_normals
from tcmap_cli.sim.run import (
    FRAME_ID,
    GROUNDTRUTH_ARRAYS,
    START_STAMP,
    SimFrame,
    SimSummary,
    deform_along,
    scenario_target,
    simulate,
    to_camera,
    write_simulation,
)
from tcmap_cli.sim.scenario import (
    SCENARIOS,
    TABLE_CLEARANCE,
    Distractor,
    GripperSpec,
    Occluder,
    Scenario,
    SceneLook,
    Waypoint,
    load_scenario,
    min_jerk,
    parse_scenario,
)
from tcmap_cli.sim.shapes import beam, grip_by_ids, grip_by_point, hat, mesh_file, sheet

__all__ = [
    "D415_MODES",
    "FRAME_ID",
    "GROUNDTRUTH_ARRAYS",
    "SCENARIOS",
    "START_STAMP",
    "TABLE_CLEARANCE",
    "ArapModel",
    "Distractor",
    "GripperSpec",
    "Occluder",
    "PinholeCamera",
    "RenderOptions",
    "Renderer",
    "Rendering",
    "Scenario",
    "SceneLook",
    "SimFrame",
    "SimSummary",
    "Waypoint",
    "beam",
    "corner_normals",
    "d415_camera",
    "deform_along",
    "grip_by_ids",
    "grip_by_point",
    "hat",
    "load_scenario",
    "look_at",
    "mesh_file",
    "min_jerk",
    "parse_scenario",
    "rigid_transform",
    "scenario_target",
    "sheet",
    "simulate",
    "to_camera",
    "write_simulation",
]
