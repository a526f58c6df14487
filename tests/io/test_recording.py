"""open_recording over every container: same frames, same meshes; real data; streams; pairing."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from scipy.spatial import cKDTree

from tcmap_cli.errors import InputError, RecordingError
from tcmap_cli.io import PairingStats, open_recording
from tcmap_cli.perception import MeshOptions, SegmentOptions, parse_color, perceive
from tests.io import recwriters as rw
from tests.io.conftest import N_FRAMES
from tests.io.scene import OBJECT_RGB, make_frame

LOSSY = ("jpeg",)  # colour through JPEG; everything else is lossless (32FC1 PNG: quantised)
SEG = SegmentOptions(color_lab=parse_color("#{:02x}{:02x}{:02x}".format(*OBJECT_RGB)))
MESH = MeshOptions(nodes=300)

ALL_KEYS = [
    *(f"mcap-ros2-{v}" for v in rw.VARIANTS),
    *(f"bag-{v}" for v in rw.VARIANTS),
    "mcap-ros1-raw",
    "mcap-ros1-jpeg",
    "mcap-ros2-lz4",
    "mcap-ros2-nochunkcomp",
    "mcap-ros2-native",
    "mcap-protobuf-raw",
    "mcap-protobuf-jpeg",
    "mcap-json-raw",
    "rosbag2-sqlite3-raw",
    "rosbag2-mcap-raw",
    "rosbag2-sqlite3-jpeg",
    "db3-raw",
]


def _read(path, **kw):
    with open_recording(path, **kw) as rec:
        return rec, list(rec.frames())


@pytest.fixture(scope="module")
def reference(scene_frames):
    return [perceive(f, SEG, MESH) for f in scene_frames]


@pytest.mark.parametrize("key", ALL_KEYS)
def test_every_container_gives_the_same_frames_and_meshes(key, recordings, scene_frames, reference):
    _, frames = _read(recordings[key])
    assert len(frames) == N_FRAMES
    lossy = any(t in key for t in LOSSY)
    quantised = "32f" in key
    for got, want, ref in zip(frames, scene_frames, reference, strict=True):
        assert got.stamp == pytest.approx(want.stamp, abs=1e-9)
        assert got.intrinsics == want.intrinsics
        assert np.array_equal(np.isnan(got.depth), np.isnan(want.depth))
        ok = ~np.isnan(want.depth)
        # 16UC1 mm -> m is exact up to float32 rounding; quantised 32FC1 inverse depth ~0.1 mm
        tol = 2e-4 if quantised else 1e-6
        np.testing.assert_allclose(got.depth[ok], want.depth[ok], atol=tol)
        if lossy:
            assert np.abs(got.color.astype(int) - want.color).mean() < 2.0
        else:
            assert np.array_equal(got.color, want.color)
        mesh = perceive(got, SEG, MESH).mesh
        if lossy or quantised:
            assert abs(mesh.n_vertices - ref.mesh.n_vertices) <= 0.05 * ref.mesh.n_vertices
            assert mesh.area == pytest.approx(ref.mesh.area, rel=0.03)
            np.testing.assert_allclose(mesh.vertices.mean(0), ref.mesh.vertices.mean(0), atol=4e-3)
            # the grid may shift by a pixel: every vertex lies within a grid step of the reference
            dist, _ = cKDTree(ref.mesh.vertices).query(mesh.vertices)
            assert np.percentile(dist, 95) < 0.012
        else:
            assert np.array_equal(mesh.faces, ref.mesh.faces)
            np.testing.assert_allclose(mesh.vertices, ref.mesh.vertices, atol=1e-6)


def test_describe_lists_topics_and_chosen_streams(recordings):
    rec, _ = _read(recordings["mcap-ros2-raw"])
    d = rec.describe()
    assert d["container"] == "mcap" and d["profile"] == "ros2" and not d["truncated"]
    assert d["streams"]["color"] == "/camera/camera/color/image_raw"
    assert d["streams"]["depth"] == "/camera/camera/aligned_depth_to_color/image_raw"
    assert d["streams"]["info"] == "/camera/camera/color/camera_info"
    counts = {t["topic"]: (t["count"], t["encoding"]) for t in d["topics"]}
    assert counts["/camera/camera/color/image_raw"] == (N_FRAMES, "rgb8")
    assert counts["/camera/camera/aligned_depth_to_color/image_raw"] == (N_FRAMES, "16UC1")
    assert d["duration_s"] == pytest.approx(0.1 * (N_FRAMES - 1))
    rates = {t["topic"]: t["rate_hz"] for t in d["topics"]}
    assert rates["/camera/camera/color/image_raw"] == pytest.approx(10.0)


def test_depth_scale_and_intrinsics_overrides(recordings, scene_frames):
    _, frames = _read(recordings["bag-raw"], depth_scale=0.002, intrinsics="100,110,50.5,60.5")
    f, want = frames[0], scene_frames[0]
    ok = ~np.isnan(want.depth)
    np.testing.assert_allclose(f.depth[ok], 2 * want.depth[ok], rtol=1e-6)
    k = f.intrinsics
    assert (k.fx, k.fy, k.cx, k.cy, k.width, k.height) == (100, 110, 50.5, 60.5, 160, 120)


def test_truncated_mcap_yields_the_frames_before_the_cut(tmp_path, caplog):
    frames = [make_frame(k) for k in range(6)]
    path = rw.write_mcap_ros(tmp_path / "full.mcap", frames, compression="none", chunk_size=4096)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    with caplog.at_level(logging.WARNING, logger="tcmap_cli"), open_recording(cut) as rec:
        got = list(rec.frames())
        assert rec.describe()["truncated"] is True
    assert 1 <= len(got) < 6
    for g, w in zip(got, frames, strict=False):
        assert np.array_equal(g.color, w.color)
    assert "truncated" in caplog.text or "sequentially" in caplog.text


def test_pairing_nearest_stamp_counts_drops(tmp_path):
    """Depth 4 ms late, one depth lost, one colour lost: nearest within tolerance, drops counted."""
    from rosbags.rosbag1 import Writer

    frames = [make_frame(k, 32, 24) for k in range(6)]
    store = rw._store(True)
    path = tmp_path / "jitter.bag"
    with Writer(path) as w:
        conns = {}
        for topic, t, msgtype, msg in rw.ros_stream(frames, "raw", rw.ROS1_NS, True):
            k = round((t / 1e9 - 100.0) / 0.1)
            if "depth" in topic:
                if k == 2:
                    continue
                msg.header.stamp.nanosec += 4_000_000
            if topic == "/camera/color/image_raw" and k == 4:
                continue
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=store)
            w.write(conns[topic], t, store.serialize_ros1(msg, msgtype))
    stats = PairingStats()
    with open_recording(path, pair_tolerance=0.01) as rec:
        got = list(rec.frames(stats))
    assert [round(f.stamp - 100.0, 3) for f in got] == [0.0, 0.1, 0.3, 0.5]
    assert [f.index for f in got] == [0, 1, 2, 3]
    assert (stats.color, stats.depth, stats.pairs) == (5, 5, 4)
    assert (stats.dropped_color, stats.dropped_depth) == (1, 1)
    assert stats.max_offset_s == pytest.approx(0.004, abs=1e-6)
    with open_recording(path, pair_tolerance=0.001) as rec:
        assert list(rec.frames()) == []


def test_overrides_choose_other_streams_and_bad_override_lists_candidates(tmp_path):
    frames = [make_frame(k, 32, 24) for k in range(2)]
    path = rw.write_bag(tmp_path / "r.bag", frames)
    with open_recording(path, color_topic="/camera/color/image_raw") as rec:
        assert rec.streams.color == "/camera/color/image_raw"
    with pytest.raises(
        RecordingError,
        match=r"--depth-topic '/nope' is not a image topic.*"
        r"candidates: /camera/color/image_raw",
    ):
        open_recording(path, depth_topic="/nope")
    with pytest.raises(InputError, match="--intrinsics 'a,b': expected four numbers"):
        open_recording(path, intrinsics="a,b")
    with pytest.raises(InputError, match=r"--depth-scale -1\.0: must be > 0"):
        open_recording(path, depth_scale=-1.0)


# --- real data ----------------------------------------------------------------------------------


def test_real_tum_mcap_and_bag_agree_with_right_units_and_intrinsics(realdata_dir):
    d = realdata_dir
    rec_m, fm = _read(d / "tum_fr1_slambook2_ch7.mcap")
    rec_b, fb = _read(d / "tum_fr1_slambook2_ch7.bag")
    assert len(fm) == len(fb) == 2
    assert rec_m.streams.depth == "/camera/camera/aligned_depth_to_color/image_raw"
    assert rec_b.streams.depth == "/camera/aligned_depth_to_color/image_raw"
    for a, b in zip(fm, fb, strict=True):
        k = a.intrinsics
        assert (k.fx, k.fy, k.cx, k.cy, k.width, k.height) == (520.9, 521.0, 325.1, 249.7, 640, 480)
        assert a.intrinsics == b.intrinsics and a.stamp == b.stamp
        assert np.array_equal(a.color, b.color)
        np.testing.assert_array_equal(a.depth, b.depth)
    f = fm[0]
    assert f.stamp == 1305031102.0 and f.frame_id == "camera_color_optical_frame"
    valid = np.isfinite(f.depth)
    assert 0.5 < valid.mean() < 0.8  # Kinect v1 holes
    # TUM fr1 desk: metres, not mm (1000x) nor TUM's 1/5000 (0.2x)
    assert 1.2 < float(np.median(f.depth[valid])) < 1.8
    assert float(f.depth[valid].min()) > 0.4 and float(f.depth[valid].max()) < 10.0  # Kinect v1


@pytest.mark.parametrize("name", ["tum_fr1_slambook2_ch7.mcap", "tum_fr1_slambook2_ch7.bag"])
def test_a_log_time_window_reads_only_the_frames_logged_in_it(realdata_dir, name):
    with open_recording(realdata_dir / name) as rec:
        every = list(rec.frames())
        start, end = rec.log_span
        first = list(rec.frames(between=(start, start + (end - start) // 2)))
        second = list(rec.frames(between=(start + (end - start) // 2, end + 1)))
        none = list(rec.frames(between=(end + 1, end + 10**9)))
    assert [f.stamp for f in first + second] == [f.stamp for f in every]
    assert len(first) == len(second) == 1 and none == []
    np.testing.assert_array_equal(second[0].depth, every[1].depth)


def test_real_compressed_and_foxglove_frames(realdata_dir):
    d = realdata_dir
    rec_c, fc = _read(d / "slambook2_ch5_compressed.mcap")
    assert rec_c.streams.color.endswith("/image_raw/compressed")
    assert rec_c.streams.depth.endswith("/compressedDepth")
    assert len(fc) == 5
    k = fc[0].intrinsics
    assert (k.fx, k.fy, k.cx, k.cy) == (518.0, 519.0, 325.5, 253.5)
    rec_f, ff = _read(d / "kinect_pairs_foxglove.mcap")
    assert rec_f.container == "mcap" and rec_f.describe()["profile"] == ""
    assert len(ff) == 2
    assert ff[0].intrinsics.fx == 520.9 and ff[0].frame_id == "cam"
    # The second Foxglove frame holds the same depth PNG as the first compressedDepth frame:
    # raw 16UC1 and compressedDepth decode to the same metres.
    np.testing.assert_array_equal(ff[1].depth, fc[0].depth)
    for f in (*fc, *ff):
        valid = np.isfinite(f.depth)
        assert valid.mean() > 0.5
        assert 0.3 < float(np.median(f.depth[valid])) < 5.0
        assert f.color.shape == (480, 640, 3)


def test_real_frames_mesh_to_the_requested_size(realdata_dir):
    from tcmap_cli.perception import Perceiver

    _, frames = _read(realdata_dir / "tum_fr1_slambook2_ch7.mcap")
    for f in frames:
        # No object in view: --force takes the best candidate (a large region of the desk).
        mesh = Perceiver(SegmentOptions(), MeshOptions(), force=True).perceive(f).mesh
        assert 425 <= mesh.n_vertices <= 575
        assert mesh.n_components == 1
        # manifold: every edge in at most two faces, no vertex where two fans touch (bow-tie)
        f = mesh.faces
        e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        edges, counts = np.unique(e, axis=0, return_counts=True)
        assert counts.max() <= 2
        boundary = edges[counts == 1]
        assert np.bincount(boundary.ravel(), minlength=mesh.n_vertices).max() <= 2
        assert mesh.face_areas.min() > 1e-3 * np.median(mesh.face_areas)
        z = mesh.vertices[:, 2]
        assert z.min() > 0.3 and z.max() < 10.0  # metres, not millimetres (Kinect range)


def test_rosbag2_without_message_definitions_uses_default_typestore(tmp_path):
    """Older rosbag2 recorders stored no definitions: the default ROS 2 typestore decodes them."""
    import sqlite3

    path = rw.write_rosbag2(tmp_path / "nodefs", [make_frame(k, 32, 24) for k in range(2)])
    db = next(path.glob("*.db3"))
    con = sqlite3.connect(db)
    assert con.execute("SELECT count(*) FROM message_definitions").fetchone()[0] > 0
    con.execute("DELETE FROM message_definitions")
    con.commit()
    con.close()
    _, frames = _read(path)
    assert len(frames) == 2 and frames[0].intrinsics.width == 32
