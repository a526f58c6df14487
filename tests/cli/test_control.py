import json
from pathlib import Path

import pytest
import yaml
from click.testing import CliRunner

from tcmap_cli.cli.main import cli
from tcmap_cli.control.config import example_config_text, load_config
from tests.conftest import default_sigint


@pytest.fixture
def runner():
    return CliRunner()


@pytest.fixture
def robots_yaml(tmp_path):
    data = yaml.safe_load(example_config_text())
    data["control"]["max_iterations"] = 20
    path = tmp_path / "irb120.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_print_example_config_round_trips(runner, tmp_path):
    res = runner.invoke(cli, ["control", "--print-example-config"])
    assert res.exit_code == 0
    path = tmp_path / "ex.yaml"
    path.write_text(res.output)
    assert [r.name for r in load_config(path).robots] == ["left", "right"]


def test_yaml_alone_runs_the_simulated_closed_loop(runner, robots_yaml, tmp_path):
    out = tmp_path / "run"
    res = runner.invoke(cli, ["control", "--robots", str(robots_yaml), "-o", str(out)])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["reason"] == "max_iterations" and summary["reduction"] >= 0.6
    assert summary["n_moves_sent"] == 12 + 20
    lines = (out / "iterations.jsonl").read_text().splitlines()
    assert len(lines) == summary["n_iterations"] == 32
    assert json.loads((out / "summary.json").read_text())["reduction"] == summary["reduction"]
    assert (out / "error.png").stat().st_size > 0 and (out / "actions.png").stat().st_size > 0
    # the output folder is not overwritten by accident
    again = runner.invoke(cli, ["control", "--robots", str(robots_yaml), "-o", str(out)])
    assert again.exit_code == 2 and "not empty (use --overwrite)" in again.output
    ok = runner.invoke(
        cli, ["control", "--robots", str(robots_yaml), "-o", str(out), "--overwrite",
              "--sim", "linear", "--max-iterations", "2"]
    )  # fmt: skip
    assert ok.exit_code == 0 and json.loads(ok.stdout)["n_control_iterations"] == 2


def test_refusal_exits_1_without_traceback(runner, robots_yaml, tmp_path):
    data = yaml.safe_load(robots_yaml.read_text())
    for r in data["robots"]:
        r["step_limits"]["on_exceed"] = "reject"
        r["step_limits"]["translation_mm"] = 0.5
    robots_yaml.write_text(yaml.safe_dump(data))
    res = runner.invoke(cli, ["control", "--robots", str(robots_yaml), "-o", str(tmp_path / "o")])
    assert res.exit_code == 1
    assert "tcmap: error: control stopped (refused): robot left: action of" in res.output
    assert "Traceback" not in res.output
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["reason"] == "refused"


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ([], "--robots irb120.yaml is required"),
        (["--sim", "linear", "--camera", "realsense"], "give only one of --sim, --camera"),
        (["--sim", "duck"], "duck: not a built-in scenario (sheet-bend"),
    ],
)
def test_usage_errors_exit_2(runner, robots_yaml, tmp_path, args, match):
    base = [] if not args else ["--robots", str(robots_yaml)]
    res = runner.invoke(cli, ["control", *base, *args, "-o", str(tmp_path / "o")])
    assert res.exit_code == 2, res.output
    assert match in res.output and "Traceback" not in res.output


def test_bad_yaml_exit_2_names_file_and_key(runner, robots_yaml, tmp_path):
    data = yaml.safe_load(robots_yaml.read_text())
    data["robots"][1]["speed"]["tcp_mm_s"] = 500
    robots_yaml.write_text(yaml.safe_dump(data))
    res = runner.invoke(cli, ["control", "--robots", str(robots_yaml)])
    assert res.exit_code == 2
    line = res.output.strip()
    assert line.startswith("tcmap: error: ") and "irb120.yaml: robots[1].speed.tcp_mm_s" in line
    assert "\n" not in line


def test_realsense_without_pyrealsense2(runner, robots_yaml, tmp_path):
    try:
        import pyrealsense2  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("pyrealsense2 is installed")
    res = runner.invoke(
        cli, ["control", "--robots", str(robots_yaml), "--camera", "realsense",
              "-o", str(tmp_path / "o")]
    )  # fmt: skip
    assert res.exit_code == 2
    assert "needs pyrealsense2: pip install 'tcmap[realsense]'" in res.output


def test_ctrl_c_stops_and_keeps_logs(robots_yaml, tmp_path, repo_root):
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": str(repo_root)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "tcmap_cli", "control", "--robots", str(robots_yaml),
         "-o", str(out), "--motion-time-scale", "1.0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=tmp_path,
        preexec_fn=default_sigint,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:  # wait until some moves are logged
            p = out / "iterations.jsonl"
            if p.exists() and len(p.read_text().splitlines()) >= 2:
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _stdout, stderr = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr.decode()
    assert b"interrupted" in stderr and b"Traceback" not in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["reason"] == "interrupted"
    n_logged = len((out / "iterations.jsonl").read_text().splitlines())
    assert 2 <= n_logged < 32
    moves = [json.loads(t) for t in (out / "trace.jsonl").read_text().splitlines() if '"01 ' in t]
    assert len(moves) <= n_logged + 1  # at most the interrupted move on top of the logged ones


def test_replay_needs_a_target(runner, robots_yaml, tmp_path):
    rec = tmp_path / "rec.mcap"
    rec.write_bytes(b"")
    res = runner.invoke(
        cli,
        ["control", "--robots", str(robots_yaml), "--replay", str(rec), "-o", str(tmp_path / "o")],
    )
    assert res.exit_code == 2 and "--replay needs a target shape: give --target" in res.output


def test_replay_of_a_broken_recording_fails_in_one_line(runner, robots_yaml, tmp_path):
    # The recording is opened before the robots are connected (its later frames serve the
    # object choice): a broken file stops the run there, named, with nothing written.
    rec = tmp_path / "broken.mcap"
    rec.write_bytes(b"\x89MCAP0\r\nbroken")
    target = Path(__file__).resolve().parents[2] / "sample_data" / "sheet-bend" / "target.ply"
    out = tmp_path / "o"
    res = runner.invoke(cli, ["control", "--robots", str(robots_yaml), "--replay", str(rec),
                              "--target", str(target), "--stub", "-o", str(out)])  # fmt: skip
    assert res.exit_code == 2
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("tcmap: error:")]
    assert len(errors) == 1 and "broken.mcap: corrupt MCAP" in errors[0]
    assert "Traceback" not in res.output and not out.exists()


def test_progress_on_stderr_and_quiet(runner, robots_yaml, tmp_path):
    args = ["control", "--robots", str(robots_yaml), "--sim", "linear"]
    res = runner.invoke(cli, [*args, "-o", str(tmp_path / "a")])
    assert res.exit_code == 0, res.output
    lines = [ln for ln in res.stderr.splitlines() if "‖e‖" in ln]
    # not a terminal: a line every 10 moves (12 exploratory + 20 control = 32 moves)
    assert [ln.split()[0:2] for ln in lines] == [
        ["explore", "10"], ["control", "8/20"], ["control", "18/20"]
    ]  # fmt: skip
    last = lines[-1].split()
    assert last[-1] == "Hz" and float(last[-2]) > 0 and last[-3] == "%"
    assert float(last[-4]) < -60  # −x % : the error fell
    json.loads(res.stdout)  # stdout stays the JSON summary
    quiet = runner.invoke(cli, [*args, "-q", "-o", str(tmp_path / "b")])
    assert quiet.exit_code == 0 and "‖e‖" not in quiet.stderr
    json.loads(quiet.stdout)


def test_plateau_exits_0(runner, robots_yaml, tmp_path):
    data = yaml.safe_load(robots_yaml.read_text())
    for r in data["robots"]:
        r["step_limits"].update(translation_mm=0.02, rotation_deg=0.01)
    data["control"].update(
        plateau_iterations=6, explore_translation_mm=0.02, explore_rotation_deg=0.01
    )
    robots_yaml.write_text(yaml.safe_dump(data))
    res = runner.invoke(cli, ["control", "--robots", str(robots_yaml), "-o", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["reason"] == "plateau" and summary["n_control_iterations"] < 20


def test_stub_is_refused_with_a_simulation(runner, robots_yaml, tmp_path):
    res = runner.invoke(
        cli, ["control", "--robots", str(robots_yaml), "--sim", "linear", "--stub", "-o",
              str(tmp_path / "o")],
    )  # fmt: skip
    assert res.exit_code == 2 and "--stub is for --camera/--replay" in res.output


def replay_sample(runner, robots_yaml, out):
    """`tcmap control --replay` of the bundled sample recording with stub robots, quiet."""
    sample = Path(__file__).resolve().parents[2] / "sample_data" / "sheet-bend"
    return runner.invoke(
        cli, ["control", "--robots", str(robots_yaml), "--replay", str(sample / "recording.mcap"),
              "--target", str(sample / "target.ply"), "--stub", "-q", "-o", str(out)],
    )  # fmt: skip


@pytest.mark.slow
def test_replay_with_stub_robots_runs_until_the_recording_ends(runner, robots_yaml, tmp_path):
    data = yaml.safe_load(robots_yaml.read_text())
    # a replay does not follow the robots: only the recording's end may stop this run
    data["control"].update(max_iterations=200, divergence_iterations=200)
    robots_yaml.write_text(yaml.safe_dump(data))
    res = replay_sample(runner, robots_yaml, tmp_path / "o")
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    # every frame of the recording but the first answers one move; then the source ends
    assert summary["reason"] == "source_ended"
    # the mapping checks ran on every observation (stdout leaves out their per-frame values)
    # and a correct recording says nothing
    assert (
        summary["hidden_share"]["flagged_count"] == 0 and "per_frame" not in summary["hidden_share"]
    )
    saved = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert len(saved["slide_speed"]["per_frame"]) == summary["n_iterations"] + 1
    warned = [ln for ln in res.stderr.splitlines() if ln.startswith("tcmap: warning:")]
    assert warned == ["tcmap: warning: control stopped (source_ended): the shape source ended"]
    frames = summary["n_iterations"] + 1
    assert summary["n_moves_sent"] == frames


@pytest.mark.slow
def test_the_rigid_prior_with_a_replay_says_so_and_runs_without_it(runner, robots_yaml, tmp_path):
    # the sample yaml turns the prior on; a dry run of it on a recording must still work
    data = yaml.safe_load(robots_yaml.read_text())
    data["control"].update(prior="points", max_iterations=3)
    robots_yaml.write_text(yaml.safe_dump(data))
    res = replay_sample(runner, robots_yaml, tmp_path / "o")
    assert res.exit_code == 0, res.output
    warned = [ln for ln in res.stderr.splitlines() if ln.startswith("tcmap: warning:")]
    assert warned == [
        f"tcmap: warning: {robots_yaml}: control.prior: points needs --sim (with --replay the "
        "camera's pose relative to the robots is not known); running with prior: none"
    ]
    assert json.loads(res.stdout)["n_moves_sent"] > 0
