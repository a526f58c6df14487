"""`tcmap info`: text and JSON output, chosen streams and colour, bad input exit code 2."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from tcmap_cli.cli.main import cli
from tests.io import recwriters as rw
from tests.io.scene import make_frame


@pytest.fixture(scope="module")
def rec(tmp_path_factory):
    frames = [make_frame(k) for k in range(3)]
    return rw.write_mcap_ros(tmp_path_factory.mktemp("info") / "r.mcap", frames, "jpeg")


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def test_info_text(rec):
    r = run("info", rec)
    assert r.exit_code == 0, r.output
    out = r.stdout
    assert f"{rec}: mcap (profile 'ros2'), 0.200 s, 3 topics" in out
    assert (
        "colour:     /camera/camera/color/image_raw/compressed (rgb8; jpeg compressed bgr8)" in out
    )
    assert "/aligned_depth_to_color/image_raw/compressedDepth (16UC1; compressedDepth png)" in out
    assert "object colour: #" in out and "auto (first frame)" in out
    assert "camera: 160x120, fx 144, fy 144, cx 79.5, cy 59.5" in out


def test_info_json(rec):
    r = run("info", rec, "--json", "--color", "#c81e28", "--tolerance", "30")
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["streams"]["info"] == "/camera/camera/color/camera_info"
    assert {t["topic"]: t["count"] for t in d["topics"]}["/camera/camera/color/camera_info"] == 3
    seg = d["segmentation"]
    assert seg["source"] == "--color" and seg["tolerance"] == 30
    assert seg["first_frame_mask_pixels"] > 0.9 * np.pi * 0.6 * 80 * 0.7 * 60  # the ellipse
    assert seg["intrinsics"]["fx"] == pytest.approx(144.0)


def test_info_real_foxglove(realdata_dir):
    r = run("info", realdata_dir / "kinect_pairs_foxglove.mcap", "--json")
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["streams"]["color"] == "/camera/color/image"
    assert d["streams"]["depth_encoding"] == "16UC1"
    assert d["segmentation"]["intrinsics"]["fx"] == 520.9


@pytest.mark.parametrize(
    ("content", "name", "message"),
    [
        (b"", "empty.mcap", "empty file"),
        (bytes(range(256)) * 8, "noise.mcap", r"not an MCAP file \(bad magic bytes\)"),
        (b"hello\n", "text.bag", r"not a ROS 1 bag"),
        (b"\x89MCAP0\r\n", "header.mcap", r"no messages \(header-only or truncated MCAP\)"),
    ],
)
def test_info_bad_files_exit_2_with_one_line(tmp_path, content, name, message):
    p = tmp_path / name
    p.write_bytes(content)
    r = run("info", p)
    assert r.exit_code == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"tcmap: error: {p}: ")
    import re

    assert re.search(message, lines[0])
    assert "Traceback" not in r.output


def test_info_bad_options_exit_2(rec, tmp_path):
    r = run("info", rec, "--intrinsics", "1,2")
    assert r.exit_code == 2 and "--intrinsics '1,2'" in r.stderr
    r = run("info", rec, "--color", "blue")
    assert r.exit_code == 2 and "--color 'blue'" in r.stderr
    r = run("info", rec, "--depth-topic", "/nope")
    assert r.exit_code == 2 and "candidates:" in r.stderr
    r = run("info", tmp_path / "missing.bag")
    assert r.exit_code == 2 and "no such file or directory" in r.stderr
