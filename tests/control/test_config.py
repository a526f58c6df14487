import copy

import numpy as np
import pytest
import yaml

from tcmap_cli.control.config import example_config_text, load_config, parse_config
from tcmap_cli.errors import ConfigError
from tcmap_cli.robot.config import OnExceed
from tcmap_cli.robot.pose import IncrementFrame


@pytest.fixture
def example():
    return yaml.safe_load(example_config_text())


def test_example_is_valid(example, tmp_path):
    path = tmp_path / "irb120.yaml"
    path.write_text(example_config_text())
    cfg = load_config(path)
    assert [r.name for r in cfg.robots] == ["left", "right"]
    left = cfg.robot("left")
    assert left.port == 5000 and left.robot_type == "120"
    assert left.step_limits.on_exceed is OnExceed.CLAMP
    np.testing.assert_allclose(left.home.position_mm, [0, -120, 150])
    assert left.zone.fine and left.timeouts.motion_s == 30
    assert cfg.control.increment_frame is IncrementFrame.WOBJ and cfg.control.buffer_size == 6
    assert cfg.camera.kind == "sim" and cfg.scenario == "linear" and cfg.target is None
    assert cfg.safety.min_tool_distance_mm == 60


def mutate(example, keys, value):
    data = copy.deepcopy(example)
    node = data
    for k in keys[:-1]:
        node = node[k]
    if value is KeyError:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return data


@pytest.mark.parametrize(
    ("keys", "value", "match"),
    [
        (["robots", 0, "port"], "x", r"robots\[0\]\.port: must be an integer"),
        (
            ["robots", 0, "speed", "tcp_mm_s"],
            150,
            r"robots\[0\]\.speed\.tcp_mm_s: 150 mm/s is over the cap",
        ),
        (
            ["robots", 1, "speed", "ori_deg_s"],
            50,
            r"robots\[1\]\.speed\.ori_deg_s: 50 deg/s is over",
        ),
        (["safety", "max_tcp_speed_mm_s"], 1000, r"safety\.max_tcp_speed_mm_s: must be <= 250"),
        (
            ["robots", 0, "step_limits", "translation_mm"],
            -1,
            r"translation_mm: must be > 0, got -1",
        ),
        (["robots", 0, "step_limits", "hard_translation_mm"], 1, "must be >= translation_mm"),
        (["robots", 0, "step_limits", "on_exceed"], "ignore", "must be one of clamp, reject"),
        (["robots", 0, "workspace_mm", "min"], [0, 0, 400], "must be below max"),
        (["robots", 0, "workspace_mm", "max"], [1, 2], "list of 3 finite numbers"),
        (
            ["robots", 0, "workspace_mm", "on_exceed"],
            "stop",
            r"workspace_mm\.on_exceed: must be one of clamp, reject, got 'stop'",
        ),
        (["robots", 0, "home", "position_mm"], [0, -120, 5], r"robots\[0\]\.home: .* outside"),
        (["robots", 0, "tool", "quaternion_wxyz"], [2, 0, 0, 0], "not a unit quaternion"),
        (["robots", 0, "speed", "tcp_mm_s"], float("nan"), "finite number"),
        (["robots", 0, "hots"], "1.2.3.4", r"robots\[0\]: unknown key\(s\) hots"),
        (["robots", 1, "name"], "left", "robot names must be unique"),
        (["robots", 0, "robot_type"], KeyError, r"robots\[0\]\.robot_type: is required"),
        (["control", "buffer_size"], 5, r"control\.buffer_size: must be >= 6"),
        (["control", "alpha"], 2.0, r"control\.alpha: must be in \(0, 1\]"),
        (["control", "dither"], 1.5, r"control\.dither: must be in \[0, 1\]"),
        (["control", "dither"], -0.1, r"control\.dither: must be >= 0"),
        (["control", "increment_frame"], "base", "must be one of wobj, tool"),
        (["control", "alpha_min"], 0.9, r"control\.alpha_min: must be <= alpha \(0\.3\)"),
        (["control", "dither_follows_gain"], "yes", "must be true or false, got 'yes'"),
        (["control", "damping"], -0.1, "damping: must be >= 0"),
        (["control", "forgetting"], 0, r"control\.forgetting: must be > 0"),
        (["control", "forgetting"], 1.5, r"control\.forgetting: must be in \(0, 1\]"),
        (["control", "adaptive_step"], -1, r"control\.adaptive_step: must be >= 0"),
        (["control", "jacobian_update"], "bfgs", "must be one of buffer, broyden, secant"),
        (["control", "prior"], "stiff", "must be one of none, kernel, points, fit_kernel"),
        (["control", "prior_weight"], -1, r"control\.prior_weight: must be >= 0"),
        (["control", "prior_kernel"], 0, r"control\.prior_kernel: must be > 0"),
        (["control", "broyden_gain"], 0, r"control\.broyden_gain: must be > 0"),
        (["control", "broyden_gain"], 1.5, r"control\.broyden_gain: must be in \(0, 1\]"),
        (["control", "broyden_refill"], -1, r"control\.broyden_refill: must be >= 0"),
        (["control", "broyden_min_step"], -1, r"control\.broyden_min_step: must be >= 0"),
        (["control", "broyden_refill"], 2.5, r"control\.broyden_refill: must be an integer"),
        (["control", "plateau_improvement"], 1.0, r"plateau_improvement: must be in \[0, 1\)"),
        (["control", "plateau_iterations"], -1, "plateau_iterations: must be >= 0"),
        (["control", "divergence_ratio"], 0, "divergence_ratio: must be > 0"),
        (["camera"], "webcam", "must be sim, realsense or"),
        (["robots", 0, "host"], "192.168.125.1", "camera: sim drives stub robots"),
        (["robots"], [], "must be a non-empty list"),
        (["safety"], KeyError, "safety: is required"),
    ],
)
def test_config_errors_name_file_and_key(example, keys, value, match):
    with pytest.raises(ConfigError, match=r"cell/irb120\.yaml: .*" + match):
        parse_config(mutate(example, keys, value), "cell/irb120.yaml")


@pytest.mark.parametrize("key", ["damping", "adaptive_step"])
def test_action_scaling_options_need_rotations_to_scale(example, key):
    data = mutate(example, ["control", key], 0.1)
    assert getattr(parse_config(data).control, key) == 0.1
    data["control"]["explore_rotation_deg"] = 0
    with pytest.raises(ConfigError, match=rf"control\.{key}: needs explore_rotation_deg > 0"):
        parse_config(data, "cell/irb120.yaml")


def test_rank_one_jacobian_updates_parse_and_need_rotations_to_scale(example):
    data = mutate(example, ["control", "jacobian_update"], "broyden")
    data["control"].update(broyden_gain=0.5, broyden_refill=10, broyden_min_step=1.0)
    opts = parse_config(data).control
    assert opts.jacobian_update == "broyden" and opts.broyden_min_step == 1.0
    assert (opts.broyden_gain, opts.broyden_refill) == (0.5, 10)
    assert parse_config(example).control.jacobian_update == "buffer"  # the paper's default
    data["control"]["explore_rotation_deg"] = 0
    with pytest.raises(ConfigError, match=r"jacobian_update: needs explore_rotation_deg > 0"):
        parse_config(data, "cell/irb120.yaml")


def test_the_prior_parses_is_off_by_default_and_needs_rotations_to_scale(example):
    assert parse_config(example).control.prior == "none"  # eq. 24 as the paper
    data = mutate(example, ["control", "prior"], "kernel")
    data["control"].update(prior_weight=2.0, prior_kernel=0.25)
    opts = parse_config(data).control
    assert (opts.prior, opts.prior_weight, opts.prior_kernel) == ("kernel", 2.0, 0.25)
    data["control"]["explore_rotation_deg"] = 0
    with pytest.raises(ConfigError, match=r"control\.prior: needs explore_rotation_deg > 0"):
        parse_config(data, "cell/irb120.yaml")


def test_return_to_parses_takes_the_older_flag_and_mean_needs_a_plateau(example):
    assert parse_config(example).control.return_to == "none"
    for value in ("best", "mean"):
        data = mutate(example, ["control", "return_to"], value)
        data["control"]["plateau_iterations"] = 60
        assert parse_config(data).control.return_to == value
    for flag, mode in ((True, "best"), (False, "none")):
        data = copy.deepcopy(example)
        del data["control"]["return_to"]
        data["control"]["return_to_best"] = flag
        assert parse_config(data).control.return_to == mode
    data["control"]["return_to"] = "best"
    with pytest.raises(ConfigError, match=r"return_to_best: give return_to or return_to_best"):
        parse_config(data, "cell/irb120.yaml")
    data = mutate(example, ["control", "return_to"], "mean")
    data["control"]["plateau_iterations"] = 0
    with pytest.raises(ConfigError, match=r"control\.return_to: mean needs plateau_iterations"):
        parse_config(data, "cell/irb120.yaml")
    with pytest.raises(ConfigError, match=r"control\.return_to: must be one of"):
        parse_config(mutate(example, ["control", "return_to"], "home"), "cell/irb120.yaml")


def test_workspace_refuses_by_default_and_can_clamp(example):
    assert parse_config(example).robot("left").workspace.on_exceed is OnExceed.REJECT
    data = mutate(example, ["robots", 0, "workspace_mm", "on_exceed"], "clamp")
    cfg = parse_config(data)
    assert cfg.robot("left").workspace.on_exceed is OnExceed.CLAMP
    assert cfg.robot("right").workspace.on_exceed is OnExceed.REJECT


def test_homes_too_close_refused(example):
    data = mutate(example, ["robots", 1, "home", "position_mm"], [0, 40, 150])
    data["robots"][1]["workspace_mm"]["min"] = [-150, -250, 60]
    data["robots"][0]["workspace_mm"]["max"] = [150, 250, 300]
    data["robots"][0]["home"]["position_mm"] = [0, 0, 150]
    with pytest.raises(ConfigError, match=r"homes of left and right are 40\.0 mm apart"):
        parse_config(data, "irb120.yaml")


def test_file_errors(tmp_path):
    with pytest.raises(ConfigError, match=r"missing.yaml: cannot read robots config"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("robots: [\n")
    with pytest.raises(
        ConfigError, match=r"bad.yaml: robots config is not valid YAML: line 2, column 1: expected"
    ):
        load_config(bad)
    top = tmp_path / "list.yaml"
    top.write_text("- 1\n")
    with pytest.raises(
        ConfigError,
        match=r"list.yaml: robots config must be a mapping at the top level, got a list",
    ):
        load_config(top)
    latin = tmp_path / "latin1.yaml"
    latin.write_bytes("# Gerät\nrobots: []\n".encode("latin-1"))
    with pytest.raises(
        ConfigError,
        match=r"latin1.yaml: robots config is not UTF-8 text \(byte 0xe4 at offset 5\)",
    ):
        load_config(latin)


def test_relative_paths_resolve_beside_the_yaml(example, tmp_path):
    data = mutate(example, ["camera"], {"replay": "rec.mcap"})
    data["target"] = "target.ply"
    cfg = parse_config(data, tmp_path / "irb120.yaml")
    assert cfg.camera.kind == "replay" and cfg.camera.path == tmp_path / "rec.mcap"
    assert cfg.target == tmp_path / "target.ply"
