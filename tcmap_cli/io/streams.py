"""Choose the colour, depth and camera-info streams of a recording.

Image topics are classified from their message type, the encoding (or compressed ``format``) of
their first message, and their names, then ranked:

- depth: ``aligned_depth_to_color`` first (RealSense ``align_depth``: same pixels and intrinsics
  as colour), then any other topic with "depth" in the name; a raw stream beats its
  image_transport ``/compressedDepth`` twin (lossless, faster);
- colour: names with "color"/"rgb" first, infrared ("infra", "/ir") last; raw beats
  ``/compressed``;
- camera info: the ``camera_info`` (or Foxglove calibration) in the colour topic's namespace.

A tie at the top or no candidate is an error listing the candidates and the override option.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from tcmap_cli.errors import RecordingError
from tcmap_cli.io.decode import COLOR_ENCODINGS, DEPTH_ENCODINGS
from tcmap_cli.io.sources import TopicInfo

__all__ = ["ImageTopic", "Streams", "choose_streams", "msg_kind"]

_RAW = {"sensor_msgs/Image", "foxglove.RawImage"}
_COMPRESSED = {"sensor_msgs/CompressedImage", "foxglove.CompressedImage"}
_INFO = {"sensor_msgs/CameraInfo", "foxglove.CameraCalibration"}


def msg_kind(msgtype: str) -> str | None:
    """``"raw"``, ``"compressed"``, ``"info"`` or None for a message type name."""
    name = msgtype.replace("/msg/", "/")
    if name in _RAW:
        return "raw"
    if name in _COMPRESSED:
        return "compressed"
    if name in _INFO:
        return "info"
    return None


@dataclass(frozen=True)
class ImageTopic:
    """An image topic with what its first message says.

    Attributes
    ----------
    topic, msgtype : str.
    count : int, messages.
    kind : ``"raw"`` or ``"compressed"``.
    encoding : str, raw ``encoding`` or compressed ``format`` of the first message.
    role : ``"color"`` or ``"depth"``.
    """

    topic: str
    msgtype: str
    count: int
    kind: str
    encoding: str
    role: str


def classify(info: TopicInfo, encoding: str) -> ImageTopic:
    """Decide whether an image topic carries colour or depth."""
    kind = msg_kind(info.msgtype) or "raw"
    enc = encoding.lower().replace(" ", "")
    name = info.topic.lower()
    if kind == "compressed":
        depth = "compresseddepth" in enc or name.endswith("/compresseddepth") or "depth" in name
    elif enc in DEPTH_ENCODINGS:
        depth = True
    elif enc in COLOR_ENCODINGS:
        depth = False
    else:  # unknown encoding: go by the name; decoding will name the encoding
        depth = "depth" in name
    return ImageTopic(info.topic, info.msgtype, info.count, kind, encoding,
                      "depth" if depth else "color")  # fmt: skip


@dataclass(frozen=True)
class Streams:
    """The chosen topics. ``info`` is None when intrinsics are given by the user."""

    color: str
    depth: str
    info: str | None


def _depth_score(t: ImageTopic) -> tuple[int, int]:
    name = t.topic.lower()
    s = 4 if "aligned_depth_to_color" in name else (2 if "depth" in name else 0)
    return s, int(t.kind == "raw")


def _color_score(t: ImageTopic) -> tuple[int, int]:
    name = t.topic.lower()
    s = 4 if ("color" in name or "rgb" in name) else 0
    if "infra" in name or "/ir" in name:
        s -= 4
    return s, int(t.kind == "raw")


def _pick(
    path: str,
    role: str,
    cands: list[ImageTopic],
    score: Callable[[ImageTopic], tuple[int, int]],
    option: str,
    all_images: list[str],
) -> str:
    if not cands:
        listing = ", ".join(all_images) or "none"
        msg = f"{path}: no {role} stream found (image topics: {listing}); choose one with {option}"
        raise RecordingError(msg)
    ranked = sorted(cands, key=score, reverse=True)
    if len(ranked) > 1 and score(ranked[0]) == score(ranked[1]):
        tied = [t.topic for t in ranked if score(t) == score(ranked[0])]
        msg = f"{path}: several {role} streams: {', '.join(tied)}; choose one with {option}"
        raise RecordingError(msg)
    return ranked[0].topic


def _check_override(path: str, topic: str, allowed: list[str], what: str, option: str) -> str:
    if topic not in allowed:
        msg = (
            f"{path}: {option} {topic!r} is not a {what} topic of this recording "
            f"(candidates: {', '.join(allowed) or 'none'})"
        )
        raise RecordingError(msg)
    return topic


def _same_stream_message(
    path: str,
    topic: str,
    images: list[ImageTopic],
    color_topic: str | None,
    depth_topic: str | None,
) -> str:
    """Colour and depth resolved to one topic: say which option caused it and what else exists."""
    enc = next((t.encoding for t in images if t.topic == topic), "") or "?"

    def others(role: str) -> str:
        names = [t.topic for t in images if t.role == role and t.topic != topic]
        return ", ".join(names) or "none"

    if color_topic is not None and depth_topic is not None:
        return f"{path}: --color-topic and --depth-topic are both {topic!r}; give two topics"
    if depth_topic is not None:
        return (
            f"{path}: --depth-topic {topic!r} is the colour stream ({enc}); "
            f"depth candidates: {others('depth')}"
        )
    if color_topic is not None:
        return (
            f"{path}: --color-topic {topic!r} is the depth stream ({enc}); "
            f"colour candidates: {others('color')}"
        )
    return (
        f"{path}: colour and depth would both be {topic!r}; choose them with --color-topic "
        "and --depth-topic"
    )


def choose_streams(
    path: str,
    images: list[ImageTopic],
    infos: list[TopicInfo],
    *,
    color_topic: str | None = None,
    depth_topic: str | None = None,
    info_topic: str | None = None,
    need_info: bool = True,
) -> Streams:
    """Pick colour, depth and camera-info topics (overrides win; see the module docstring).

    Raises
    ------
    RecordingError
        No candidate, a tie, or an override naming a topic that is not there.
    """
    all_images = [t.topic for t in images]
    if color_topic is not None:
        color = _check_override(path, color_topic, all_images, "image", "--color-topic")
    else:
        color = _pick(path, "colour", [t for t in images if t.role == "color" and t.count],
                      _color_score, "--color-topic", all_images)  # fmt: skip
    if depth_topic is not None:
        depth = _check_override(path, depth_topic, all_images, "image", "--depth-topic")
    else:
        depth = _pick(path, "depth", [t for t in images if t.role == "depth" and t.count],
                      _depth_score, "--depth-topic", all_images)  # fmt: skip
    if color == depth:
        raise RecordingError(_same_stream_message(path, color, images, color_topic, depth_topic))
    info_names = [t.topic for t in infos if t.count]
    if info_topic is not None:
        info: str | None = _check_override(path, info_topic, [t.topic for t in infos],
                                           "camera info", "--info-topic")  # fmt: skip
    elif not need_info:
        info = None
    elif not info_names:
        msg = f"{path}: no camera info topic; give the intrinsics with --intrinsics fx,fy,cx,cy"
        raise RecordingError(msg)
    else:

        def score(t: str) -> int:
            ns = t.rsplit("/", 1)[0]
            return (
                4 * int(bool(ns) and color.startswith(ns + "/"))
                + 2 * int("color" in t)
                - int("depth" in t)
            )

        ranked = sorted(info_names, key=score, reverse=True)
        if len(ranked) > 1 and score(ranked[0]) == score(ranked[1]):
            names = ", ".join(ranked)
            msg = f"{path}: several camera info topics: {names}; choose with --info-topic"
            raise RecordingError(msg)
        info = ranked[0]
    return Streams(color, depth, info)
