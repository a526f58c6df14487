"""`tcmap render` and the --video/--plot-format switches of map and compare."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from tcmap_cli.cli.main import cli
from tests.cli.conftest import short_recording
from tests.render.conftest import write_map_folder

SHORT = 6


def _n_frames(path) -> int:
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    return n


def test_render_video_frames_and_one_frame(tmp_path):
    folder = write_map_folder(tmp_path / "m")
    r = CliRunner().invoke(cli, ["render", str(folder), "--size", "640x360", "--fps", "5"])
    assert r.exit_code == 0, r.output
    assert r.stdout.startswith(f"{folder / 'video.mp4'}: 5 frames, 640x360, 5 fps, rendered at")
    assert _n_frames(folder / "video.mp4") == 5
    r = CliRunner().invoke(
        cli, ["render", str(folder), "--frame", "4", "-o", str(tmp_path / "a.png")]
    )
    assert r.exit_code == 0 and r.stdout == f"{tmp_path / 'a.png'}: frame 4, 1280x720\n"
    assert cv2.imread(str(tmp_path / "a.png")).shape == (720, 1280, 3)
    r = CliRunner().invoke(cli, ["-q", "render", str(folder), "-o", str(tmp_path / "fr")])
    assert r.exit_code == 0 and r.stdout == f"{tmp_path / 'fr'}: 5 PNG frames, 1280x720\n"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["{tmp}"], "{tmp}: not a tcmap output folder"),
        (["{tmp}/m", "--frame", "7", "-o", "{tmp}/x.png"], "--frame 7: out of range for {tmp}/m"),
        (["{tmp}/m", "-o", "{tmp}/old.mp4"], "{tmp}/old.mp4: output file exists (use --overwrite"),
        (
            ["{tmp}/m", "-o", "{tmp}/m"],
            "{tmp}/m: output folder would overwrite the input {tmp}/m/maps.npz",
        ),
    ],
)
def test_render_errors_are_one_line_exit_2(tmp_path, args, message):
    write_map_folder(tmp_path / "m")
    (tmp_path / "old.mp4").write_bytes(b"old")
    r = CliRunner().invoke(cli, ["render", *(a.format(tmp=tmp_path) for a in args)])
    assert r.exit_code == 2, r.output
    assert (
        r.stderr
        == f"tcmap: error: {message.format(tmp=tmp_path)}"
        + r.stderr.split(message.format(tmp=tmp_path))[1]
    )
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert (tmp_path / "old.mp4").read_bytes() == b"old"


@pytest.mark.slow
def test_map_and_compare_video_and_plot_format(sample, tmp_path):
    rec = short_recording(sample, tmp_path, SHORT)
    target = str(sample / "target.ply")
    out = tmp_path / "map"
    r = CliRunner().invoke(
        cli, ["-q", "map", str(rec), "--target", target, "-o", str(out), "--video"]
    )
    assert r.exit_code == 0, r.output
    assert _n_frames(out / "video.mp4") == SHORT
    out = tmp_path / "cmp"
    args = ["-q", "compare", str(rec), "--target", target, "-o", str(out), "--video",
            "--plot-format", "svg"]  # fmt: skip
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0, r.output
    assert r.stdout.startswith(
        f"{out}: comparison.json, error_norm.svg, rates.svg, point_error.svg"
    )
    assert _n_frames(out / "video.mp4") == SHORT
    assert not list(out.glob("*.png"))
    r = CliRunner().invoke(
        cli, ["compare", str(rec), "-o", str(tmp_path / "x"), "--plot-format", "gif"]
    )
    assert r.exit_code == 2 and "'gif' is not one of" in r.stderr


@pytest.mark.slow
def test_control_run_renders_its_iterations(tmp_path):
    r = CliRunner().invoke(cli, ["control", "--print-example-config"])
    (tmp_path / "robots.yaml").write_text(r.output)
    out = tmp_path / "run"
    args = ["-q", "control", "--robots", str(tmp_path / "robots.yaml"), "--sim", "linear",
            "--max-iterations", "2", "-o", str(out)]  # fmt: skip
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0, r.output
    n_moves = len((out / "iterations.jsonl").read_text().splitlines())
    r = CliRunner().invoke(cli, ["render", str(out), "--size", "640x360"])
    assert r.exit_code == 0, r.output
    assert _n_frames(out / "video.mp4") == n_moves + 1  # the start, then after every move
    norms = [json.loads(line)["error_norm"] for line in (out / "iterations.jsonl").open()]
    with np.load(out / "shapes.npz") as z:
        np.testing.assert_allclose(z["error_norm"][1:], norms)


def test_render_plots_of_a_compare_folder(tmp_path):
    from tests.render.conftest import PI_NTC, PI_TC

    cmp = tmp_path / "cmp"
    write_map_folder(cmp / "tc", PI_TC, "tc")
    write_map_folder(cmp / "ntc", PI_NTC, "ntc")
    args = ["render", str(cmp), "--plots", "--plot-format", "pdf", "--normalised"]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0, r.output
    assert r.stdout == f"{cmp}: error_norm.pdf, rates.pdf, point_error.pdf\n"
    assert all((cmp / n).read_bytes().startswith(b"%PDF") for n in ("rates.pdf", "error_norm.pdf"))
    r = CliRunner().invoke(cli, args)  # again: refused, nothing replaced
    assert r.exit_code == 2 and r.stderr.startswith(
        f"tcmap: error: {cmp / 'error_norm.pdf'}: output"
    )
    r = CliRunner().invoke(cli, ["render", str(cmp / "tc"), "--plots"])
    assert r.exit_code == 2 and "--plots compares TC and NTC" in r.stderr
    r = CliRunner().invoke(cli, ["render", str(cmp), "--plots", "-o", str(cmp / "tc")])
    assert r.exit_code == 0  # a folder that holds inputs is fine: the plot names are new
    assert sorted(p.name for p in (cmp / "tc").iterdir()) == sorted(
        ["maps.npz", "frames.csv", "summary.json", "error_norm.png", "rates.png", "point_error.png"]
    )
