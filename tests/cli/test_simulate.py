import json

import numpy as np
import pytest
from click.testing import CliRunner

from tcmap_cli.cli.main import cli
from tcmap_cli.io import load_mesh


@pytest.fixture
def runner():
    return CliRunner()


def test_simulate_writes_the_three_files(runner, tmp_path):
    out = tmp_path / "out"
    args = [
        "simulate",
        "beam-stretch",
        "-o",
        str(out),
        "--frames",
        "3",
        "--resolution",
        "160x120",
        "--seed",
        "1",
    ]
    res = runner.invoke(cli, args)
    assert res.exit_code == 0, res.output
    report = json.loads(res.stdout)
    assert report["frames"] == 3 and report["resolution"] == "160x120"
    assert report["scenario"] == "beam-stretch"
    gt = np.load(out / "groundtruth.npz")
    assert gt["vertices"].shape == (3, report["vertices"], 3)
    assert (int(gt["width"]), int(gt["height"])) == (160, 120)
    assert int(gt["seed"]) == 1
    assert load_mesh(out / "target.ply").n_vertices == report["vertices"]
    assert (out / "recording.mcap").stat().st_size == report["bytes"]["recording.mcap"]
    # beam-stretch: the beam ends 17.5 % longer than it started
    length = np.ptp(gt["vertices"] @ gt["camera_pose"][:3, :3].T, axis=1)[:, 0]
    assert length[-1] / length[0] == pytest.approx(1.175, abs=0.01)

    # Existing outputs are kept unless --overwrite.
    before = (out / "recording.mcap").read_bytes()
    res = runner.invoke(cli, args)
    assert res.exit_code == 2
    assert "already exist" in res.output and "--overwrite" in res.output
    assert (out / "recording.mcap").read_bytes() == before
    res = runner.invoke(cli, [*args, "--overwrite", "--noise", "0"])
    assert res.exit_code == 0, res.output
    assert (out / "recording.mcap").read_bytes() != before


def test_simulate_yaml_scenario(runner, tmp_path):
    spec = tmp_path / "s.yaml"
    spec.write_text(
        "shape: {type: sheet, width: 0.2, height: 0.1}\n"
        "grippers:\n"
        "  - name: a\n"
        "    point: [-0.1, 0, 0]\n"
        "    radius: 0.03\n"
        "    waypoints: [{t: 1, translate: [0, 0, 0.05]}]\n",
        encoding="utf-8",
    )
    res = runner.invoke(
        cli,
        [
            "simulate",
            str(spec),
            "-o",
            str(tmp_path / "o"),
            "--frames",
            "2",
            "--resolution",
            "64x48",
        ],
    )
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["scenario"] == "s"


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["sheet-fold"], "not a built-in scenario"),
        (["sheet-bend", "--resolution", "640by480"], "expected WIDTHxHEIGHT"),
        (["sheet-bend", "--frames", "1"], "--frames"),
        (["sheet-bend", "--noise", "-1"], "--noise"),
        (["missing.yaml"], "missing.yaml: no such scenario file"),
    ],
)
def test_bad_usage_exits_2_with_one_line(runner, tmp_path, args, match):
    res = runner.invoke(cli, ["simulate", *args, "-o", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert match in res.output
    assert "Traceback" not in res.output
    assert not (tmp_path / "o" / "recording.mcap").exists()


def test_bad_yaml_names_the_file(runner, tmp_path):
    spec = tmp_path / "bad.yaml"
    spec.write_text(
        "shape: {type: sheet}\ngrippers: [{point: [5, 5, 0], waypoints: [{t: 1}]}]\n",
        encoding="utf-8",
    )
    res = runner.invoke(cli, ["simulate", str(spec), "-o", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert res.output.startswith(f"tcmap: error: {spec}: ") and "holds 0 vertices" in res.output
    assert len(res.output.strip().splitlines()) == 1


def test_help_lists_simulate(runner):
    res = runner.invoke(cli, ["--help"])
    assert "simulate" in res.output
    res = runner.invoke(cli, ["simulate", "--help"])
    assert res.exit_code == 0 and "sheet-bend" in res.output and "--overwrite" in res.output
