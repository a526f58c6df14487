"""Automatic stream choice: preferences, ties, absence."""

from __future__ import annotations

import pytest

from tcmap_cli.errors import RecordingError
from tcmap_cli.io.sources import TopicInfo
from tcmap_cli.io.streams import choose_streams, classify

IMG, CMP, INFO = (
    "sensor_msgs/msg/Image",
    "sensor_msgs/msg/CompressedImage",
    "sensor_msgs/msg/CameraInfo",
)


def img(topic, enc, msgtype=IMG):
    return classify(TopicInfo(topic, msgtype, 10, "cdr"), enc)


def info(topic):
    return TopicInfo(topic, INFO, 10, "cdr")


REALSENSE_ROS2 = [
    img("/camera/camera/color/image_raw", "rgb8"),
    img("/camera/camera/color/image_raw/compressed", "rgb8; jpeg compressed bgr8", CMP),
    img("/camera/camera/depth/image_rect_raw", "16UC1"),
    img("/camera/camera/aligned_depth_to_color/image_raw", "16UC1"),
    img(
        "/camera/camera/aligned_depth_to_color/image_raw/compressedDepth",
        "16UC1; compressedDepth png",
        CMP,
    ),
    img("/camera/camera/infra1/image_rect_raw", "mono8"),
]
INFOS = [
    info("/camera/camera/color/camera_info"),
    info("/camera/camera/depth/camera_info"),
    info("/camera/camera/aligned_depth_to_color/camera_info"),
]


def test_realsense_ros2_prefers_aligned_raw_depth_and_colour_info():
    s = choose_streams("r.mcap", REALSENSE_ROS2, INFOS)
    assert s.color == "/camera/camera/color/image_raw"
    assert s.depth == "/camera/camera/aligned_depth_to_color/image_raw"
    assert s.info == "/camera/camera/color/camera_info"


def test_image_transport_only():
    images = [t for t in REALSENSE_ROS2 if "compress" in t.topic]
    s = choose_streams("r.mcap", images, INFOS)
    assert s.color.endswith("/color/image_raw/compressed")
    assert s.depth.endswith("/aligned_depth_to_color/image_raw/compressedDepth")


def test_roles_from_encodings_when_names_say_nothing():
    images = [img("/a", "bgr8"), img("/b", "32FC1")]
    s = choose_streams("r.bag", images, [info("/cal")])
    assert (s.color, s.depth, s.info) == ("/a", "/b", "/cal")


def test_ties_list_the_candidates():
    images = [
        img("/cam1/color/image_raw", "rgb8"),
        img("/cam2/color/image_raw", "rgb8"),
        img("/cam1/aligned_depth_to_color/image_raw", "16UC1"),
    ]
    with pytest.raises(
        RecordingError,
        match=r"r\.bag: several colour streams: "
        r"/cam1/color/image_raw, /cam2/color/image_raw; choose one with "
        r"--color-topic",
    ):
        choose_streams("r.bag", images, [info("/cam1/color/camera_info")])
    s = choose_streams(
        "r.bag", images, [info("/cam1/color/camera_info")], color_topic="/cam2/color/image_raw"
    )
    assert s.color == "/cam2/color/image_raw"
    infos = [info("/x/camera_info"), info("/y/camera_info")]
    with pytest.raises(RecordingError, match=r"several camera info topics: .*--info-topic"):
        choose_streams("r.bag", images[:1] + images[2:], infos)


def test_same_topic_for_both_is_refused():
    images = [img("/color", "rgb8"), img("/depth", "16UC1")]
    with pytest.raises(
        RecordingError,
        match=r"^r\.bag: --depth-topic '/color' is the colour stream \(rgb8\); depth candidates: /depth$",
    ):
        choose_streams("r.bag", images, [], depth_topic="/color", need_info=False)
    with pytest.raises(
        RecordingError,
        match=r"--color-topic '/depth' is the depth stream \(16UC1\); colour candidates: /color$",
    ):
        choose_streams("r.bag", images, [], color_topic="/depth", need_info=False)
    with pytest.raises(RecordingError, match="--color-topic and --depth-topic are both '/depth'"):
        choose_streams("r.bag", images, [], color_topic="/depth", depth_topic="/depth",
                       need_info=False)  # fmt: skip
