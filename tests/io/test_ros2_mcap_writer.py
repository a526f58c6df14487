from dataclasses import dataclass

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from tcmap_cli.errors import OutputError, RecordingError
from tcmap_cli.io.ros2_mcap_writer import (
    DEFAULT_COLOR_TOPIC,
    DEFAULT_DEPTH_TOPIC,
    DEFAULT_INFO_TOPIC,
    write_rgbd_mcap,
)


@dataclass(frozen=True)
class Intr:
    fx: float = 50.0
    fy: float = 51.0
    cx: float = 15.5
    cy: float = 11.5
    width: int = 32
    height: int = 24


@dataclass(frozen=True)
class Frame:
    index: int
    stamp: float
    color: np.ndarray
    depth: np.ndarray
    intrinsics: Intr
    frame_id: str = "camera_color_optical_frame"


def _frames(n=3, shape=(24, 32)):
    rng = np.random.default_rng(0)
    out = []
    for k in range(n):
        color = rng.integers(0, 256, (*shape, 3), dtype=np.uint8)
        depth = rng.uniform(0.3, 2.0, shape).astype(np.float32)
        depth[0, :5] = np.nan
        depth[1, 0] = 0.0
        out.append(Frame(k, 1_700_000_000.0 + k / 30.0, color, depth, Intr()))
    return out


def _read(path):
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        msgs = [(ch.topic, msg.log_time, dec) for _, ch, msg, dec in reader.iter_decoded_messages()]
    return header, msgs


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_roundtrip_16uc1(tmp_path, compression):
    frames = _frames()
    path = tmp_path / "rec.mcap"
    assert write_rgbd_mcap(path, iter(frames), compression=compression) == 3
    header, msgs = _read(path)
    assert header.profile == "ros2"
    by_topic = {}
    for topic, log_time, dec in msgs:
        by_topic.setdefault(topic, []).append((log_time, dec))
    assert sorted(by_topic) == sorted(
        [DEFAULT_COLOR_TOPIC, DEFAULT_DEPTH_TOPIC, DEFAULT_INFO_TOPIC]
    )
    for k, f in enumerate(frames):
        (t_c, col), (t_d, dep), (_, info) = (
            by_topic[t][k] for t in (DEFAULT_COLOR_TOPIC, DEFAULT_DEPTH_TOPIC, DEFAULT_INFO_TOPIC)
        )
        stamp = col.header.stamp.sec + col.header.stamp.nanosec * 1e-9
        assert stamp == pytest.approx(f.stamp, abs=1e-6)
        assert t_c == t_d == col.header.stamp.sec * 10**9 + col.header.stamp.nanosec
        assert (dep.header.stamp.sec, dep.header.stamp.nanosec) == (
            col.header.stamp.sec,
            col.header.stamp.nanosec,
        )
        assert col.header.frame_id == dep.header.frame_id == info.header.frame_id == f.frame_id
        assert (col.encoding, col.height, col.width, col.step) == ("rgb8", 24, 32, 96)
        np.testing.assert_array_equal(np.frombuffer(col.data, np.uint8).reshape(24, 32, 3), f.color)
        assert (dep.encoding, dep.step, dep.is_bigendian) == ("16UC1", 64, 0)
        mm = np.frombuffer(dep.data, "<u2").reshape(24, 32)
        valid = np.isfinite(f.depth) & (f.depth > 0)
        assert (mm[~valid] == 0).all()
        assert np.abs(mm[valid] / 1000.0 - f.depth[valid]).max() <= 0.0005 + 1e-7
        np.testing.assert_allclose(
            np.reshape(info.k, (3, 3)), [[50, 0, 15.5], [0, 51, 11.5], [0, 0, 1]]
        )
        assert (info.width, info.height, info.distortion_model) == (32, 24, "plumb_bob")
        assert list(info.p) == [50, 0, 15.5, 0, 0, 51, 11.5, 0, 0, 0, 1, 0]


def test_roundtrip_32fc1_and_custom_topics(tmp_path):
    frames = _frames(2)
    path = tmp_path / "rec.mcap"
    write_rgbd_mcap(
        path, frames, color_topic="/c", depth_topic="/d", info_topic="/i", depth_encoding="32FC1"
    )
    _, msgs = _read(path)
    depths = [dec for topic, _, dec in msgs if topic == "/d"]
    assert {t for t, _, _ in msgs} == {"/c", "/d", "/i"}
    for f, dep in zip(frames, depths, strict=True):
        assert dep.encoding == "32FC1"
        d = np.frombuffer(dep.data, "<f4").reshape(24, 32)
        expected = np.where(f.depth > 0, f.depth, np.nan)
        np.testing.assert_array_equal(d, expected)


def test_readable_by_rosbags(tmp_path):
    from rosbags.highlevel import AnyReader

    path = tmp_path / "rec.mcap"
    write_rgbd_mcap(path, _frames(2))
    with AnyReader([path]) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert conns[DEFAULT_DEPTH_TOPIC].msgtype == "sensor_msgs/msg/Image"
        msgs = [
            reader.deserialize(raw, c.msgtype)
            for c, _, raw in reader.messages(connections=[conns[DEFAULT_INFO_TOPIC]])
        ]
    assert len(msgs) == 2 and msgs[0].k[0] == 50.0


def _bad(frames, k, **changes):
    f = frames[k]
    frames[k] = Frame(**{**f.__dict__, **changes})
    return frames


@pytest.mark.parametrize(
    ("make", "kwargs", "match"),
    [
        (
            lambda: _bad(_frames(), 1, color=np.zeros((24, 32, 3), np.float32)),
            {},
            "frame 1: colour must be",
        ),
        (lambda: _bad(_frames(), 0, depth=np.zeros((10, 10))), {}, "frame 0: depth must be"),
        (lambda: _bad(_frames(), 2, stamp=1_700_000_000.0), {}, "frame 2: stamps must increase"),
        (lambda: _bad(_frames(), 1, stamp=float("nan")), {}, "frame 1: stamp must be a finite"),
        (lambda: _bad(_frames(), 1, intrinsics=None), {}, "frame 1 is not an RGB-D frame"),
        (
            lambda: _bad(
                _frames(),
                1,
                intrinsics=Intr(width=16, height=12),
                color=np.zeros((12, 16, 3), np.uint8),
                depth=np.zeros((12, 16)),
            ),
            {},
            "differs from the first",
        ),
        (lambda: [], {}, "no frames to write"),
        (_frames, {"depth_encoding": "16UC2"}, "depth_encoding must be"),
        (_frames, {"compression": "bz2"}, "compression must be"),
    ],
)
def test_bad_input_leaves_no_file_and_keeps_an_existing_one(tmp_path, make, kwargs, match):
    path = tmp_path / "rec.mcap"
    with pytest.raises(RecordingError, match=match):
        write_rgbd_mcap(path, make(), **kwargs)
    assert list(tmp_path.iterdir()) == []
    path.write_bytes(b"old")
    with pytest.raises(RecordingError, match=match):
        write_rgbd_mcap(path, make(), **kwargs)
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["rec.mcap"]


def test_unwritable_destination(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="file: exists and is not a folder"):
        write_rgbd_mcap(blocker / "rec.mcap", _frames(1))
