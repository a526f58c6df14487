"""Perception in the control loop: one Perceiver per source, options from the yaml or the CLI."""

from __future__ import annotations

import types
from dataclasses import replace

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from tcmap_cli.cli.main import cli
from tcmap_cli.control.config import example_config_text, load_config, parse_config
from tcmap_cli.control.law import StopReason
from tcmap_cli.errors import ConfigError
from tcmap_cli.perception import SegmentOptions, parse_color
from tests.perception.scenes import SCENES, first_frame, simulated_scene


def test_replay_source_keeps_the_colour_of_its_first_frame(tmp_path_factory):
    from tcmap_cli.control.session import _pipeline_source

    folder = simulated_scene("green-sheet", tmp_path_factory.getbasetemp())
    f0, truth = first_frame(folder)
    # Frame 1: the orange sheet turned blue, the only saturated object in view. A source that
    # chose the colour again would now take the blue sheet; the replay keeps orange and skips.
    blue = f0.color.copy()
    blue[truth] = (40, 90, 200)
    frames = [f0, replace(f0, index=1, stamp=f0.stamp + 0.1, color=blue),
              replace(f0, index=2, stamp=f0.stamp + 0.2)]  # fmt: skip
    shape = _pipeline_source(lambda: iter(frames), folder / "target.ply", "--replay test")
    first = shape.observe()
    second = shape.observe()  # frame 1 skipped (no orange pixel), frame 2 mapped
    assert first.stamp == pytest.approx(f0.stamp)
    assert second.stamp == pytest.approx(frames[2].stamp)
    assert first.points.shape == second.points.shape


def _yaml(tmp_path, **top):
    data = yaml.safe_load(example_config_text())
    data.update(top)
    path = tmp_path / "irb120.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_perception_section_of_the_yaml(tmp_path):
    cfg = load_config(_yaml(tmp_path))
    assert cfg.perception == SegmentOptions()  # absent: choose the colour automatically
    section = {"color": "#eb5014", "tolerance": 25, "depth_range": [0.2, 1.5]}
    cfg = load_config(_yaml(tmp_path, perception=section))
    assert cfg.perception.color_lab == parse_color("#eb5014")
    assert (cfg.perception.tolerance, cfg.perception.depth_range) == (25.0, (0.2, 1.5))
    base = yaml.safe_load(example_config_text())
    for bad, match in [
        ({"color": "orange"}, r"perception\.color: expected '#RRGGBB' or 'L,a,b'"),
        ({"tolerance": 0}, r"perception\.tolerance: must be > 0"),
        ({"depth_range": [1.0, 0.5]}, r"perception\.depth_range: need 0 <= near < far"),
        ({"colour": "#eb5014"}, r"perception.*colour"),
    ]:
        with pytest.raises(ConfigError, match=match):
            parse_config({**base, "perception": bad}, tmp_path / "x.yaml")


def test_control_options_override_the_yaml(tmp_path, monkeypatch):
    import tcmap_cli.control.session as session

    seen = {}

    def fake_run(config, source, out_dir, **kw):
        seen.update(kw)
        return types.SimpleNamespace(summary=dict, reason=StopReason.MAX_ITERATIONS, message="")

    monkeypatch.setattr(session, "run_session", fake_run)
    path = _yaml(tmp_path, perception={"color": "#eb5014", "tolerance": 25})
    run = CliRunner().invoke
    r = run(cli, ["control", "--robots", str(path), "-o", str(tmp_path / "a")])
    assert r.exit_code == 0, r.output
    assert seen["segment_options"].color_lab == parse_color("#eb5014")
    assert seen["segment_options"].tolerance == 25.0
    r = run(cli, ["control", "--robots", str(path), "-o", str(tmp_path / "b"),
                  "--color", "#2050c0", "--depth-range", "0.3,1.2"])  # fmt: skip
    assert r.exit_code == 0, r.output
    opts = seen["segment_options"]
    assert opts.color_lab == parse_color("#2050c0") and opts.depth_range == (0.3, 1.2)
    assert opts.tolerance == 25.0  # not given: the yaml's
    r = run(cli, ["control", "--robots", str(path), "-o", str(tmp_path / "c"), "--color", "red"])
    assert r.exit_code == 2 and "--color 'red': expected '#RRGGBB'" in r.stderr


def test_sim_source_renders_the_scenario_look_and_keeps_its_colour(tmp_path):
    from tcmap_cli.control.sim_source import SimShapeSource
    from tcmap_cli.sim import parse_scenario

    spec = {**SCENES["green-beam-distractor"], "name": "beam"}
    cfg = load_config(_yaml(tmp_path))
    home = {r.name: r.home for r in cfg.robots}
    src = SimShapeSource(
        parse_scenario(spec), cfg.robots, lambda: dict(home), resolution=(320, 240)
    )
    frame = src._frame(0)
    lab = src.perceiver.segment(frame)  # chooses on this frame
    assert lab.any()
    # Green felt and the blue box are rendered (the look of the scenario, as tcmap simulate).
    green = np.median(frame.color[0:20, 0:20].reshape(-1, 3), axis=0)
    assert green[1] > green[0] + 20 and green[1] > green[2] + 10
    assert src.perceiver.choice.chosen.color_hex == src.perceiver.describe()["color_hex"]
    chosen = src.perceiver.color_lab
    src.perceiver.segment(src._frame(1))
    assert src.perceiver.color_lab == chosen


def test_replay_reports_the_observations_whose_mesh_covers_little_of_the_mask(
    tmp_path_factory, tmp_path
):
    """The grazing sheet replayed: its frames 3-4 keep 11 % and 3 % of the mask, frame 5 none.

    The loop goes on as before (it stops at frame 5, which the mapper cannot map) and says so.
    """
    import json

    folder = simulated_scene("grazing-sheet", tmp_path_factory.getbasetemp())
    r = CliRunner().invoke(cli, ["control", "--robots", str(_yaml(tmp_path)), "--replay",
                                 str(folder / "recording.mcap"), "--target",
                                 str(folder / "target.ply"), "--stub", "-o", str(tmp_path / "o")])  # fmt: skip
    assert r.exit_code == 1, r.output
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["reason"] == "fault" and "out of view" in summary["message"]
    assert summary["n_iterations"] == 4  # observations 0-4: the frames 0-4
    assert summary["mask_coverage"]["low_frames"] == [3, 4]
    assert summary["mask_coverage"]["min"] < 0.05
    warned = [ln for ln in r.stderr.splitlines() if "of the object's mask" in ln]
    assert len(warned) == 1
    assert warned[0].startswith("tcmap: warning: in 2 observation(s) (3, 4) the mesh covers")


def test_replay_chooses_by_motion_as_map_does_and_says_so(tmp_path_factory, tmp_path):
    """The grey cloth beside a red box, replayed: the box wins on colour and shape, the later
    frames of the recording show it standing still while the cloth moves. The replay takes the
    cloth, as ``tcmap map`` does, says so when it chooses and at the end, and records it."""
    import json

    from tests.perception.scenes import MOTION_SCENES

    folder = simulated_scene("grey-cloth-red-box", tmp_path_factory.getbasetemp())
    out = tmp_path / "o"
    r = CliRunner().invoke(cli, ["control", "--robots", str(_yaml(tmp_path)), "--replay",
                                 str(folder / "recording.mcap"), "--target",
                                 str(folder / "target.ply"), "--stub", "-o", str(out)])  # fmt: skip
    assert r.exit_code == 0, r.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["reason"] == "source_ended"
    choice = summary["segmentation"]["choice"]
    assert choice["chosen_by_motion"] is True
    box = MOTION_SCENES["grey-cloth-red-box"]["distractors"][0]["color"]
    assert choice["chosen"]["color_hex"] != box
    assert summary["segmentation"]["color_hex"] == choice["chosen"]["color_hex"]
    said = [ln for ln in r.stderr.splitlines() if "the object was chosen by its motion" in ln]
    assert len(said) == 2  # when it was chosen (the first observation), and with the run
    assert said[0].startswith("tcmap: warning: the object was chosen by its motion")


def test_a_choice_without_doubt_adds_no_line(tmp_path_factory, tmp_path):
    from tcmap_cli.control.session import _pipeline_source

    folder = simulated_scene("green-sheet", tmp_path_factory.getbasetemp())
    f0, _ = first_frame(folder)
    shape = _pipeline_source(lambda: iter([f0]), folder / "target.ply", "--replay test")
    checks = shape.run_checks()
    assert checks.summary()["segmentation"].get("choice") is None  # not chosen yet
    obs = shape.observe()
    checks.add(0, obs.mapped)
    assert checks.summary()["segmentation"]["choice"]["doubt"] == ""
    assert checks.newly_fired() == [] and checks.warnings() == []


def test_replay_of_a_missing_target_fails_before_opening_the_recording(tmp_path):
    from tcmap_cli.control.session import _replay_source

    with pytest.raises(ConfigError, match="--replay needs a target shape: give --target"):
        _replay_source(tmp_path / "none.mcap", None, None, 0.0)
