"""Bad recordings: each gives one clear RecordingError naming the file and the problem."""

from __future__ import annotations

import io

import numpy as np
import pytest

from tcmap_cli.errors import RecordingError
from tcmap_cli.io import open_recording
from tcmap_cli.io.sources import detect_container
from tests.io import recwriters as rw
from tests.io.scene import make_frame


def _frames(n=2):
    return [make_frame(k, 32, 24) for k in range(n)]


def test_missing_path(tmp_path):
    with pytest.raises(RecordingError, match=r"nope\.mcap: no such file or directory"):
        open_recording(tmp_path / "nope.mcap")


def test_empty_file(tmp_path):
    p = tmp_path / "empty.mcap"
    p.write_bytes(b"")
    with pytest.raises(RecordingError, match=r"empty\.mcap: empty file"):
        open_recording(p)


def test_random_bytes(tmp_path):
    rng = np.random.default_rng(0)
    p = tmp_path / "noise.mcap"
    p.write_bytes(rng.bytes(4096))
    with pytest.raises(RecordingError, match=r"noise\.mcap: not an MCAP file \(bad magic bytes\)"):
        open_recording(p)
    q = tmp_path / "noise.xyz"
    q.write_bytes(rng.bytes(100))
    with pytest.raises(RecordingError, match=r"noise\.xyz: unrecognised format \(expected MCAP"):
        open_recording(q)


def test_text_file_named_bag(tmp_path):
    p = tmp_path / "notes.bag"
    p.write_text("this is not a bag\n")
    with pytest.raises(RecordingError, match=r"notes\.bag: not a ROS 1 bag \(no '#ROSBAG V2.0'"):
        open_recording(p)


def test_bag_content_under_another_name(tmp_path):
    p = rw.write_bag(tmp_path / "r.bag", _frames())
    q = tmp_path / "r.dat"
    q.write_bytes(p.read_bytes())
    with pytest.raises(RecordingError, match=r"r\.dat: is a ROS 1 bag; rename it to end in \.bag"):
        open_recording(q)


def test_header_only_mcap(tmp_path):
    from mcap.writer import Writer

    buf = io.BytesIO()
    Writer(buf).start(profile="ros2", library="x")
    p = tmp_path / "header.mcap"
    p.write_bytes(buf.getvalue())
    with pytest.raises(
        RecordingError, match=r"header\.mcap: no messages \(header-only or truncated"
    ):
        open_recording(p)


def test_finished_mcap_without_messages(tmp_path):
    from mcap.writer import Writer

    p = tmp_path / "nothing.mcap"
    with p.open("wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="x")
        w.finish()
    with pytest.raises(RecordingError, match=r"nothing\.mcap: no messages$"):
        open_recording(p)


def test_directory_without_metadata(tmp_path):
    with pytest.raises(RecordingError, match=r"is not a rosbag2 recording \(no metadata\.yaml\)"):
        open_recording(tmp_path)


def test_corrupt_bag_body(tmp_path):
    p = rw.write_bag(tmp_path / "r.bag", _frames())
    data = bytearray(p.read_bytes())
    q = tmp_path / "broken.bag"
    q.write_bytes(bytes(data[:200]))
    with pytest.raises(RecordingError, match=r"broken\.bag: cannot open bag"):
        open_recording(q)


@pytest.mark.parametrize("missing", ["depth", "color"])
def test_missing_stream(tmp_path, missing):
    p = rw.write_mcap_ros(tmp_path / "m.mcap", _frames(), skip=[missing])
    role = {"depth": "depth", "color": "colour"}[missing]
    with pytest.raises(
        RecordingError,
        match=rf"m\.mcap: no {role} stream found \(image topics: "
        rf"/camera/camera/.*choose one with --{missing}-topic",
    ):
        open_recording(p)


def test_missing_camera_info_needs_intrinsics(tmp_path):
    p = rw.write_bag(tmp_path / "noinfo.bag", _frames(), skip=["info"])
    with pytest.raises(
        RecordingError,
        match="no camera info topic; give the intrinsics with --intrinsics fx,fy,cx,cy",
    ):
        open_recording(p)
    with open_recording(p, intrinsics="30,30,16,12") as rec:
        assert rec.streams.info is None
        assert len(list(rec.frames())) == 2


def test_no_image_topics(tmp_path):
    p = rw.write_bag(tmp_path / "info_only.bag", _frames(), skip=["color", "depth"])
    with pytest.raises(
        RecordingError, match=r"no image topics \(topics: /camera/color/camera_info"
    ):
        open_recording(p)


def _bag_with(tmp_path, name, mutate):
    """A bag whose colour messages are changed by ``mutate(msg)``."""
    from rosbags.rosbag1 import Writer

    store = rw._store(True)
    path = tmp_path / name
    with Writer(path) as w:
        conns = {}
        for topic, t, msgtype, msg in rw.ros_stream(_frames(), "raw", rw.ROS1_NS, True):
            if topic == "/camera/color/image_raw":
                mutate(msg)
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=store)
            w.write(conns[topic], t, store.serialize_ros1(msg, msgtype))
    return path


def test_unknown_encoding(tmp_path):
    def mutate(msg):
        msg.encoding = "yuv422"

    p = _bag_with(tmp_path, "yuv.bag", mutate)
    with (
        open_recording(p) as rec,
        pytest.raises(
            RecordingError,
            match=r"yuv\.bag: /camera/color/image_raw: unknown colour encoding 'yuv422'",
        ),
    ):
        list(rec.frames())


def test_short_buffer(tmp_path):
    def mutate(msg):
        msg.data = msg.data[:-100]

    p = _bag_with(tmp_path, "short.bag", mutate)
    with (
        open_recording(p) as rec,
        pytest.raises(
            RecordingError,
            match=r"short\.bag: /camera/color/image_raw: short buffer: 2204 bytes for "
            r"a 32x24 'rgb8' image with step 96 \(needs 2304\)",
        ),
    ):
        list(rec.frames())


def test_detect_container_names(tmp_path, recordings):
    assert detect_container(recordings["bag-raw"]) == "bag"
    assert detect_container(recordings["mcap-ros2-raw"]) == "mcap"
    assert detect_container(recordings["rosbag2-sqlite3-raw"]) == "rosbag2"
    assert detect_container(recordings["db3-raw"]) == "db3"
    q = tmp_path / "x.sqlite"
    q.write_bytes(recordings["db3-raw"].read_bytes())
    with pytest.raises(RecordingError, match="is an SQLite file; rosbag2 storage files must end"):
        detect_container(q)


def test_depth_not_aligned_to_colour(tmp_path):
    from rosbags.rosbag1 import Writer

    store = rw._store(True)
    path = tmp_path / "unaligned.bag"
    with Writer(path) as w:
        conns = {}
        for topic, t, msgtype, msg in rw.ros_stream(_frames(), "raw", rw.ROS1_NS, True):
            if topic.endswith("aligned_depth_to_color/image_raw"):
                msg.width, msg.height, msg.step = 16, 12, 32
                msg.data = msg.data[: 32 * 12]
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=store)
            w.write(conns[topic], t, store.serialize_ros1(msg, msgtype))
    with (
        open_recording(path) as rec,
        pytest.raises(
            RecordingError,
            match=r"unaligned\.bag: depth /camera/aligned_depth_to_color/image_raw is 16x12 but "
            r"colour /camera/color/image_raw is 32x24; use a depth stream aligned to colour",
        ),
    ):
        list(rec.frames())
