"""`tcmap ingest`: outputs reopened with the library, overwrite rules, failures exit 2."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from click.testing import CliRunner

from tcmap_cli.cli.main import cli
from tcmap_cli.io import load_mesh
from tests.io import recwriters as rw
from tests.io.scene import make_frame


@pytest.fixture(scope="module")
def rec(tmp_path_factory):
    frames = [make_frame(k) for k in range(3)]
    return rw.write_rosbag2(tmp_path_factory.mktemp("ingest") / "r2", frames)


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def test_ingest_writes_per_frame_meshes(rec, tmp_path):
    out = tmp_path / "out"
    r = run("ingest", rec, "-o", out, "--nodes", "200", "--save-masks")
    assert r.exit_code == 0, r.output
    assert "3 meshes, 0 frames skipped" in r.stdout
    rows = list(csv.DictReader((out / "frames.csv").open()))
    assert list(rows[0]) == [
        "k",
        "stamp",
        "n_vertices",
        "n_faces",
        "mask_pixels",
        "status",
        "reason",
        "mask_coverage",
    ]
    for row in rows:
        mesh = load_mesh(out / f"frame_{int(row['k']):06d}.ply")
        assert mesh.n_vertices == int(row["n_vertices"])
        assert abs(mesh.n_vertices - 200) <= 30
        assert mesh.n_faces == int(row["n_faces"])
        assert 0.8 < float(row["mask_coverage"]) <= 1.0  # depth on the whole mask
        assert mesh.vertices[:, 2].min() > 0.6 and mesh.vertices[:, 2].max() < 0.9
    assert sorted(p.name for p in out.glob("mask_*.png")) == [
        f"mask_00000{k}.png" for k in range(3)
    ]
    # bending grows with k: the mesh's depth span too
    spans = [np.ptp(load_mesh(out / f"frame_00000{k}.ply").vertices[:, 2]) for k in range(3)]
    assert spans[0] < spans[1] < spans[2]


def test_ingest_refuses_to_overwrite(rec, tmp_path):
    out = tmp_path / "out"
    assert run("-q", "ingest", rec, "-o", out).exit_code == 0
    before = (out / "frames.csv").read_bytes()
    r = run("ingest", rec, "-o", out, "--nodes", "100")
    assert r.exit_code == 2
    assert r.stderr.strip() == (
        f"tcmap: error: {out}: output folder exists and is not empty (use --overwrite)"
    )
    assert (out / "frames.csv").read_bytes() == before
    r = run("ingest", rec, "-o", out, "--nodes", "100", "--overwrite")
    assert r.exit_code == 0
    assert (out / "frames.csv").read_bytes() != before


def test_ingest_missing_depth_exit_2(tmp_path):
    p = rw.write_mcap_ros(tmp_path / "nodepth.mcap", [make_frame(0)], skip=["depth"])
    r = run("ingest", p, "-o", tmp_path / "out")
    assert r.exit_code == 2
    assert "nodepth.mcap: no depth stream found" in r.stderr
    assert not (tmp_path / "out").exists()


def test_ingest_all_zero_depth_exit_2(tmp_path):
    f = make_frame(0)
    zero = type(f)(0, f.stamp, f.color, np.full_like(f.depth, np.nan), f.intrinsics, f.frame_id)
    p = rw.write_bag(tmp_path / "zero.bag", [zero])
    r = run("ingest", p, "-o", tmp_path / "out", "--color", "#c81e28")
    assert r.exit_code == 2
    assert "zero.bag: none of the 1 frames gave a mesh (frame 0: no valid depth" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_ingest_unknown_encoding_exit_2_and_debug_traceback(tmp_path):
    frames = [make_frame(0)]
    from rosbags.rosbag1 import Writer

    store = rw._store(True)
    p = tmp_path / "yuv.bag"
    with Writer(p) as w:
        conns = {}
        for topic, t, msgtype, msg in rw.ros_stream(frames, "raw", rw.ROS1_NS, True):
            if topic.endswith("color/image_raw"):
                msg.encoding = "yuv422"
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=store)
            w.write(conns[topic], t, store.serialize_ros1(msg, msgtype))
    r = run("ingest", p, "-o", tmp_path / "out")
    assert r.exit_code == 2
    assert "unknown colour encoding 'yuv422'" in r.stderr and "Traceback" not in r.output
    r = CliRunner().invoke(cli, ["--debug", "ingest", str(p), "-o", str(tmp_path / "o2")])
    assert r.exception is not None and type(r.exception).__name__ == "RecordingError"


def test_ingest_real_compressed(realdata_dir, tmp_path):
    rec = realdata_dir / "slambook2_ch5_compressed.mcap"
    # A room with furniture and no manipulated object: refused, with the candidates listed.
    r = run("ingest", rec, "-o", tmp_path / "out")
    assert r.exit_code == 2
    assert "frame 0: nothing object-like is visible; candidates for --color: #" in r.stderr
    assert not (tmp_path / "out").exists()
    r = run("ingest", rec, "-o", tmp_path / "out", "--force")
    assert r.exit_code == 0, r.output
    rows = list(csv.DictReader((tmp_path / "out" / "frames.csv").open()))
    assert len(rows) == 5
    assert all(425 <= int(row["n_vertices"]) <= 575 for row in rows if row["status"] == "ok")


def test_ingest_missing_colour_and_short_buffer_exit_2(tmp_path):
    p = rw.write_mcap_ros(tmp_path / "nocolour.mcap", [make_frame(0)], skip=["color"])
    r = run("ingest", p, "-o", tmp_path / "out")
    assert r.exit_code == 2 and "nocolour.mcap: no colour stream found" in r.stderr

    from rosbags.rosbag1 import Writer

    store = rw._store(True)
    q = tmp_path / "short.bag"
    with Writer(q) as w:
        conns = {}
        for topic, t, msgtype, msg in rw.ros_stream([make_frame(0)], "raw", rw.ROS1_NS, True):
            if topic.endswith("aligned_depth_to_color/image_raw"):
                msg.data = msg.data[:1000]
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=store)
            w.write(conns[topic], t, store.serialize_ros1(msg, msgtype))
    r = run("ingest", q, "-o", tmp_path / "out")
    assert r.exit_code == 2
    assert r.stderr.strip() == (
        f"tcmap: error: {q}: /camera/aligned_depth_to_color/image_raw: short buffer: 1000 bytes "
        "for a 160x120 '16UC1' image with step 320 (needs 38400)"
    )
    assert not (tmp_path / "out").exists()
