"""--sim oracle:sheet-bend: the ARAP simulator moved by the stub robots (needs tcmap_cli.sim)."""

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from tcmap_cli.cli.main import cli
from tcmap_cli.control.config import parse_config
from tcmap_cli.control.oracle_source import ArapOracleSource
from tcmap_cli.robot.pose import IncrementFrame
from tcmap_cli.sim import load_scenario, simulate, to_camera
from tests.control.grasp_checks import assert_grasps_move_handles_to_first_order

SAMPLE_YAML = Path(__file__).resolve().parents[2] / "sample_data" / "irb120.yaml"


def robot(name, x, box_x):
    return {
        "name": name, "host": "127.0.0.1", "port": 0, "robot_type": "120",
        "tool": {"position_mm": [0, 0, 120], "quaternion_wxyz": [1, 0, 0, 0]},
        "work_object": {"position_mm": [450, 0, 0],
                        "quaternion_wxyz": [1, 0, 0, 0] if x < 0 else [0, 0, 0, 1]},
        "home": {"position_mm": [x, 0, 3], "quaternion_wxyz": [0, 1, 0, 0]},
        "speed": {"tcp_mm_s": 50, "ori_deg_s": 20},
        "workspace_mm": {"min": [box_x[0], -80, -10], "max": [box_x[1], 80, 120]},
        "step_limits": {"translation_mm": 5, "rotation_deg": 3, "hard_translation_mm": 15,
                        "hard_rotation_deg": 8},
    }  # fmt: skip


def test_oracle_sheet_bend_closed_loop(tmp_path):
    # robot world = simulator world (table z = 0); sheet-bend holds the sheet at x = ±0.15 m
    cfg = {
        "safety": {"min_tool_distance_mm": 60, "max_tcp_speed_mm_s": 100,
                   "max_ori_speed_deg_s": 45},
        "robots": [robot("left", -150, (-230, -60)), robot("right", 150, (60, 230))],
        "control": {"alpha": 0.3, "max_iterations": 40},
        "camera": "sim", "scenario": "oracle:sheet-bend",
    }  # fmt: skip
    path = tmp_path / "sheet.yaml"
    path.write_text(yaml.safe_dump(cfg))
    out = tmp_path / "run"
    res = CliRunner().invoke(cli, ["control", "--robots", str(path), "-o", str(out)])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["reduction"] >= 0.6, summary
    assert summary["n_moves_sent"] == 12 + 40


@pytest.fixture
def oracle():
    """(robots, poses the source reads, the sheet-bend scenario, its oracle source)."""
    safety = {"min_tool_distance_mm": 60, "max_tcp_speed_mm_s": 100, "max_ori_speed_deg_s": 45}
    robots = [robot("left", -150, (-230, -60)), robot("right", 150, (60, 230))]
    cfg = parse_config({"safety": safety, "robots": robots}, "sheet.yaml")
    scenario = load_scenario("sheet-bend")
    poses = {r.name: r.home for r in cfg.robots}
    return cfg.robots, poses, scenario, ArapOracleSource(scenario, cfg.robots, lambda: poses)


def test_oracle_aims_at_the_simulators_last_frame(oracle):
    # the same target as `tcmap simulate` (its last frame), so oracle and full sim agree
    *_, scenario, src = oracle
    *_, last = simulate(scenario, frames=scenario.frames)
    y = to_camera(src.target_world, scenario.camera_pose)
    assert np.abs(y - last.vertices).max() < 1e-9


@pytest.mark.parametrize("frame", [IncrementFrame.WOBJ, IncrementFrame.TOOL])
def test_oracle_grasps_give_the_held_handles_first_order_motion(oracle, frame):
    # control.prior's rigid model is exact on the handles, as with the full simulation
    robots, poses, scenario, src = oracle

    def handle(g):
        t = src.handles.transforms(poses)
        rest = scenario.rest.vertices[scenario.grippers[src.handles.order[g]].vertex_ids]
        return to_camera(rest @ t[g, :3, :3].T + t[g, :3, 3], scenario.camera_pose)

    src.observe()  # grasps() reports the poses of the last observation
    assert_grasps_move_handles_to_first_order(robots, poses, src.grasps, handle, frame)


def test_the_sample_yaml_runs_the_oracle_with_its_rigid_prior(tmp_path):
    # the sample turns control.prior on; the oracle knows its grasps, so it is not refused
    out = tmp_path / "run"
    args = ["control", "--robots", str(SAMPLE_YAML), "--sim", "oracle:sheet-bend", "-o", str(out),
            "--max-iterations", "5", "-q"]  # fmt: skip
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["reason"] == "max_iterations" and summary["n_control_iterations"] == 5
    assert summary["final_error_norm"] < summary["initial_error_norm"]
