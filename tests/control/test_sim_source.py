"""``--sim SCENARIO``: the full closed loop on the simulator (ARAP → render → perceive → TC map).

The closed-loop runs go through real loopback sockets to stub robots that tcmap starts itself,
with the sample ``sample_data/irb120.yaml`` (scenario sheet-bend).
"""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from tcmap_cli.cli.main import cli
from tcmap_cli.control.config import load_config
from tcmap_cli.control.law import StopReason
from tcmap_cli.control.session import (
    open_sim_source,
    resolve_source,
    run_session,
    with_max_iterations,
)
from tcmap_cli.control.sim_source import SimShapeSource
from tcmap_cli.control.sources import LinearSheetSource
from tcmap_cli.errors import ConfigError, FrameSkipped, MappingError
from tcmap_cli.io import load_mesh, save_mesh
from tcmap_cli.mesh import Mesh
from tcmap_cli.robot.config import OnExceed
from tcmap_cli.robot.pose import IncrementFrame, Pose, compose_increment, pose_difference
from tcmap_cli.robot.stub import Fault
from tcmap_cli.sim import load_scenario, scenario_target, to_camera
from tests.control.grasp_checks import assert_grasps_move_handles_to_first_order

SAMPLE = Path(__file__).resolve().parents[2] / "sample_data"
YAML = SAMPLE / "irb120.yaml"


@pytest.fixture(scope="module")
def config():
    return load_config(YAML)


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("sheet-bend")


def at_home(config):
    poses = {r.name: r.home for r in config.robots}
    return poses, (lambda: dict(poses))


@pytest.mark.parametrize("name", ["sheet-bend", "hat-lift", "beam-stretch"])
def test_the_samples_workspace_floor_is_the_table(config, name):
    # at home every built-in scenario's handles rest on the table (their lowest vertices at
    # the contact height), so the TCP height of home is where a held part meets the table
    sc = load_scenario(name)
    for g in sc.grippers:
        assert sc.rest.vertices[g.vertex_ids, 2].min() == pytest.approx(sc.floor, abs=1e-9)
    for r in config.robots:
        assert r.workspace.min_mm[2] == r.home.position_mm[2]
        assert r.workspace.on_exceed is OnExceed.CLAMP


def test_default_target_is_the_simulators_target_ply(scenario):
    # the scenario's last configuration, as `tcmap simulate` wrote sample_data/.../target.ply
    target = to_camera(scenario_target(scenario), scenario.camera_pose)
    ply = load_mesh(SAMPLE / "sheet-bend" / "target.ply")
    assert np.abs(target - ply.vertices).max() < 1e-5
    # and it is not the rest shape: the sheet arches into a bridge
    assert np.linalg.norm(scenario_target(scenario) - scenario.rest.vertices) > 1.0


def test_observation_matches_ground_truth_and_robot_motion(config, scenario):
    poses, provider = at_home(config)
    src = SimShapeSource(scenario, config.robots, provider, seed=3)
    first = src.observe()
    m = first.points.shape[0]
    assert 400 <= m <= 600 and first.error.shape == (3 * m,)
    assert 0.76 < first.coverage <= 1.0  # the mesh holds the sheet (its mask coverage)
    # the mapper's ‖e‖ is the true shape error up to the map's own error (measured 12 % on
    # the first frame with occlusion-aware tracking)
    assert abs(np.linalg.norm(first.error) / src.true_error_norms[0] - 1) < 0.15
    # tracked points lie on the true surface (vertex spacing 11 mm)
    true_cam = to_camera(src._current, src.camera_pose)
    d = np.linalg.norm(first.points[:, None] - true_cam[None], axis=2).min(axis=1)
    assert np.median(d) < 0.006
    assert set(first.timings_ms) >= {"arap", "render", "perceive", "map"}
    # left TCP +10 mm along x of its work object (= world axes in the sample yaml): its handle
    # moves +10 mm along world x, the right handle stays
    left = config.robot("left")
    poses["left"] = Pose(left.home.position_mm + [10.0, 0, 0], left.home.quat_wxyz)
    second = src.observe()
    assert second.points.shape == (m, 3)
    h_left = scenario.grippers[[g.name for g in scenario.grippers].index("left")].vertex_ids
    h_right = scenario.grippers[[g.name for g in scenario.grippers].index("right")].vertex_ids
    moved = src._current - scenario.rest.vertices
    assert np.allclose(moved[h_left], [0.01, 0, 0], atol=1e-9)
    assert np.allclose(moved[h_right], 0, atol=1e-9)
    # row m is the same material point: the points move by millimetres, not by the sheet
    assert np.median(np.linalg.norm(second.points - first.points, axis=1)) < 0.01
    src.close()


@pytest.mark.parametrize("frame", [IncrementFrame.WOBJ, IncrementFrame.TOOL])
def test_grasps_give_the_held_handles_first_order_motion(config, scenario, frame):
    # the rigid prior's model (control.prior) is exact on the handles: an action u of robot g
    # in `frame` moves its handle's vertices (camera frame) by rigid_interaction(x, grasp) u
    poses, provider = at_home(config)
    for r, du in zip(config.robots, ([20.0, -5, 10], [-10.0, 5, 15]), strict=True):
        poses[r.name] = compose_increment(r.home, np.r_[np.array(du) / 1e3, 0.1, -0.2, 0.3], frame)
    src = SimShapeSource(scenario, config.robots, provider)
    names = [g.name for g in scenario.grippers]

    def handle(g):
        t = src.handles.to_scenario_order(src.handles.transforms(provider()))
        i = names.index(config.robots[g].name)
        rest = scenario.rest.vertices[scenario.grippers[i].vertex_ids]
        return to_camera(rest @ t[i, :3, :3].T + t[i, :3, 3], src.camera_pose)

    assert_grasps_move_handles_to_first_order(config.robots, poses, src.grasps, handle, frame)
    src.close()


def test_given_target_mesh_and_gripper_count_check(config, scenario, tmp_path):
    ply = load_mesh(SAMPLE / "sheet-bend" / "target.ply")
    src = SimShapeSource(scenario, config.robots, at_home(config)[1], target=ply)
    assert np.allclose(src.true_target, ply.vertices)
    with pytest.raises(ConfigError, match="has 2 grippers, the robots yaml 1 robots"):
        SimShapeSource(scenario, config.robots[:1], at_home(config)[1])


def test_unusable_frames_are_rendered_again_then_reported(config, scenario, monkeypatch):
    src = SimShapeSource(scenario, config.robots, at_home(config)[1], retries=2)
    real = src.perceiver.perceive
    calls = {"n": 0}

    def flaky(frame):
        calls["n"] += 1
        if calls["n"] == 1:
            raise FrameSkipped("empty mask")
        return real(frame)

    monkeypatch.setattr(src.perceiver, "perceive", flaky)
    obs = src.observe()  # the first render is skipped, the second one is mapped
    assert src.n_retried == 1 and obs.points.shape[1] == 3

    def never(frame):
        raise FrameSkipped("too few points")

    monkeypatch.setattr(src.perceiver, "perceive", never)
    with pytest.raises(FrameSkipped, match=r"frame 1: 3 renders failed \(last: too few points\)"):
        src.observe()
    monkeypatch.setattr(src.perceiver, "perceive", real)

    def unmappable(mesh):
        raise MappingError("frame too small for I_max")

    monkeypatch.setattr(src.mapper, "step", unmappable)
    with pytest.raises(MappingError, match=r"frame 2: 3 renders failed.*too small"):
        src.observe()


def test_sim_source_choice(config):
    assert resolve_source(config).scenario == "sheet-bend"  # camera: sim + scenario: in the yaml
    assert resolve_source(config, sim="linear").scenario == "linear"
    _, provider = at_home(config)
    assert isinstance(open_sim_source("linear", config.robots, provider), LinearSheetSource)
    src = open_sim_source("sheet-bend", config.robots, provider, seed=0)
    assert isinstance(src, SimShapeSource)
    with pytest.raises(ConfigError, match="nosuch: not a built-in scenario"):
        open_sim_source("nosuch", config.robots, provider)


def moves(trace):
    """(robot, Pose) of every MoveL request in a trace, in order."""
    out = []
    for t in trace:
        if t["kind"] == "exchange" and t["request"].startswith("01 "):
            out.append(
                (t["robot"], Pose.from_values([float(v) for v in t["request"][3:-1].split()]))
            )
    return out


def check_motion_stayed_safe(config, trace):
    last = {r.name: r.home for r in config.robots}
    sent = moves(trace)
    assert sent
    for name, target in sent:
        r = config.robot(name)
        assert r.workspace.contains(target.position_mm), (name, target)
        dt, dr = pose_difference(last[name], target)
        # the soft limit, up to the request's rounding (3 decimals mm, 6 for quaternions)
        assert dt <= r.step_limits.translation_mm + 2e-3
        assert math.degrees(dr) <= r.step_limits.rotation_deg + 1e-3
        last[name] = target
    return sent


def read_jsonl(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_closed_loop_on_the_sample_reduces_the_error(config, tmp_path, caplog):
    # the sample yaml as a newcomer runs it (its own budget), stubs started by tcmap
    out = tmp_path / "run"
    result = run_session(config, resolve_source(config), out)
    # a correct run: checked every observation, and silent
    summary = json.loads((out / "summary.json").read_text())
    assert summary["surface_area"]["applies"] is True  # the simulator's whole sheet
    for block in ("surface_area", "hidden_share", "hidden_facing", "slide_speed"):
        assert len(summary[block]["per_frame"]) == len(result.iterations) + 1, block
    assert [r.message for r in caplog.records if r.levelname == "WARNING"] == []
    # an honest stop: converged, plateau, max_iterations or diverged (well above its best)
    assert result.reason not in (StopReason.FAULT, StopReason.REFUSED), result.summary()
    assert result.reduction >= 0.6, result.summary()
    # the true shape error (simulated mesh against the target) fell as much
    sim = read_jsonl(out / "sim.jsonl")
    assert len(sim) == len(result.iterations) + 1
    # regression guard (the goal is −95 %): measured on seed 0 −95.2 % with the sample's rigid
    # prior of L̂, its floor at the table, its return to the plateau's mean pose and the loop's
    # map weight by the kind of object (README; −86.5 to −95.8 % across the changes measured)
    assert sim[-1]["true_error_norm"] <= 0.14 * sim[0]["true_error_norm"], sim[-1]
    # the sample's return_to: mean, after a plateau: the last moves go to the window's mean
    back = [r for r in result.iterations if r.phase == "return"]
    assert bool(back) is (result.reason is StopReason.PLATEAU), result.summary()
    trace = read_jsonl(out / "trace.jsonl")
    sent = check_motion_stayed_safe(config, trace)
    assert len(sent) == result.n_moves_sent == len(result.iterations)
    its = read_jsonl(out / "iterations.jsonl")
    assert {"law", "arap", "render", "perceive", "map"} <= set(its[-1]["timings_ms"])


def test_cli_runs_the_sample_yaml_alone(tmp_path):
    out = tmp_path / "out"
    res = CliRunner().invoke(
        cli, ["control", "--robots", str(YAML), "-o", str(out), "--max-iterations", "3"]
    )
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    b = load_config(YAML).control.buffer_size
    assert summary["reason"] == "max_iterations" and summary["n_moves_sent"] == 2 * b + 3
    assert json.loads((out / "summary.json").read_text())["n_control_iterations"] == 3
    assert len(read_jsonl(out / "iterations.jsonl")) == 2 * b + 3
    assert len(read_jsonl(out / "sim.jsonl")) == 2 * b + 4
    for png in ("error.png", "actions.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"
    # an unknown scenario: one line, exit 2, nothing sent
    res = CliRunner().invoke(
        cli, ["control", "--robots", str(YAML), "--sim", "nosuch", "-o", str(tmp_path / "x")]
    )
    assert res.exit_code == 2 and "nosuch: not a built-in scenario" in res.output
    lines = res.output.strip().splitlines()
    assert [ln for ln in lines if ln.startswith("tcmap: error:")] == lines[-1:], lines


def test_another_scenario_uses_its_own_target_not_the_yamls(config, tmp_path):
    # the sample yaml names sheet-bend's target.ply; --sim hat-lift must not map to it
    out = tmp_path / "run"
    cfg = with_max_iterations(config, 1)
    result = run_session(cfg, resolve_source(cfg, sim="hat-lift"), out)
    assert result.reason is StopReason.MAX_ITERATIONS
    sim = read_jsonl(out / "sim.jsonl")
    assert all(np.isfinite(s["true_error_norm"]) for s in sim)  # the target is hat-lift's own
    assert abs(sim[0]["error_norm"] / sim[0]["true_error_norm"] - 1) < 0.2


def test_link_failure_mid_run_stops_all_motion(config, tmp_path):
    # the right robot's (B + 6)-th MoveL, its 6th of the control phase: executed, then the
    # connection drops before the reply
    cfg = with_max_iterations(config, 20)
    n_after = cfg.control.buffer_size + 5
    out = tmp_path / "run"
    result = run_session(
        cfg, resolve_source(cfg), out, faults={"right": [Fault("drop", code=1, after=n_after)]}
    )
    assert result.reason is StopReason.FAULT
    assert "robot right" in result.message and "connection closed" in result.message
    trace = read_jsonl(out / "trace.jsonl")
    sent = moves(trace)
    # every MoveL but the failed one is a recorded iteration; the failed one is the last one
    assert len(sent) == result.n_moves_sent == len(result.iterations) + 1
    assert sent[-1][0] == "right"
    assert sum(1 for name, _ in sent if name == "right") == n_after + 1
    last_move = max(i for i, t in enumerate(trace) if t.get("request", "").startswith("01 "))
    assert not any(t.get("request", "").startswith("01 ") for t in trace[last_move + 1 :])
    assert json.loads((out / "summary.json").read_text())["reason"] == "fault"


def test_perception_failure_mid_run_stops_all_motion(config, tmp_path, monkeypatch):
    from tcmap_cli.perception import Perceiver

    real = Perceiver.perceive
    calls = {"n": 0}

    def dies(self, frame):  # the camera goes blind after 8 frames
        calls["n"] += 1
        if calls["n"] > 8:
            raise FrameSkipped("no object-coloured pixels")
        return real(self, frame)

    monkeypatch.setattr(Perceiver, "perceive", dies)
    cfg = dataclasses.replace(config, control=dataclasses.replace(config.control, seed=1))
    out = tmp_path / "run"
    result = run_session(cfg, resolve_source(cfg), out)
    assert result.reason is StopReason.FAULT
    assert result.message.startswith("shape source: simulated frame 8: 3 renders failed")
    assert len(result.iterations) == 7 and result.n_moves_sent == 8
    assert len(moves(read_jsonl(out / "trace.jsonl"))) == 8


def test_default_target_of_a_closed_object_is_captured_with_the_camera(config):
    _, provider = at_home(config)
    beam = SimShapeSource(load_scenario("beam-stretch"), config.robots, provider)
    assert beam.target_view == "camera"
    # the captured target is a perceived (partial) surface, the ground truth the whole mesh
    assert beam.mapper.target.mesh.n_vertices != beam.true_target.shape[0]
    sheet = SimShapeSource(load_scenario("sheet-bend"), config.robots, provider)
    assert sheet.target_view == "mesh"
    with pytest.raises(ConfigError, match="target_view must be auto, camera or mesh"):
        SimShapeSource(load_scenario("sheet-bend"), config.robots, provider, target_view="x")


def test_a_target_smaller_than_the_object_is_said_at_once_and_at_the_end(config, tmp_path, caplog):
    """The sample's target shrunk to 0.8× (0.64× its area): the sheet seen is larger than it."""
    ply = load_mesh(SAMPLE / "sheet-bend" / "target.ply")
    centre = ply.vertices.mean(axis=0)
    small = tmp_path / "small.ply"
    save_mesh(small, Mesh(centre + 0.8 * (ply.vertices - centre), ply.faces))
    cfg = with_max_iterations(config, 1)
    cfg = dataclasses.replace(cfg, control=dataclasses.replace(cfg.control, buffer_size=6))
    result = run_session(cfg, resolve_source(cfg), tmp_path / "run", target=small)
    assert result.reason is StopReason.MAX_ITERATIONS
    area = result.summary()["surface_area"]
    n = len(result.iterations) + 1  # every observation is above the target's area
    assert area["applies"] and area["flagged_count"] == n and area["max"] > 1.3
    said = [r.getMessage() for r in caplog.records if "larger than the whole target" in r.message]
    tail = (
        "while it holds only the object's visible side (at most 0.97× on the test recordings): "
        "the mask likely holds something besides the object (a touching object of its colour) "
        "or the target lacks part of the object or is at another scale, so the shape error and "
        "the actions taken on it are likely wrong: check the mask with `tcmap info --preview`, "
        "and the target"
    )
    ratios = area["per_frame"]
    # the largest ratio's observation (per_frame is rounded to 4 decimals: ties name any of them)
    tops = [k for k, r in enumerate(ratios) if r == max(ratios)]
    assert n == 14 and len(said) == 2  # when it fires, then the whole run
    assert said[0] == (
        f"in 1 observation(s) (0) the retrieved surface is larger than the whole target "
        f"({ratios[0]:.2f}× its area in observation 0), {tail} (observation 0; the run goes on)"
    )
    assert said[1] in [
        f"in 14 observation(s) (0, 1, 2, 3, 4 and 9 more) the retrieved surface is larger than "
        f"the whole target ({ratios[top]:.2f}× its area in observation {top}), {tail}"
        for top in tops
    ]
