"""Write RGB-D frames as a ROS 2 MCAP recording, laid out like the RealSense ROS 2 wrapper.

Three topics with CDR-encoded messages (``ros2msg`` schemas): ``sensor_msgs/msg/Image`` rgb8
colour, ``sensor_msgs/msg/Image`` depth aligned to colour (16UC1 millimetres, 0 = invalid, or
32FC1 metres, NaN = invalid) and ``sensor_msgs/msg/CameraInfo`` (plumb_bob, zero distortion).
Header stamps are the frame stamps; the MCAP log time is the same instant in nanoseconds. The file
is written to a temporary path and renamed when complete (:func:`tcmap_cli.io.atomic.atomic_path`).

Frames are :class:`tcmap_cli.io.frames.RgbdFrame` values (the simulator's frames extend it).
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import RecordingError
from tcmap_cli.io.atomic import atomic_path
from tcmap_cli.io.frames import RgbdFrame

__all__ = [
    "DEFAULT_COLOR_TOPIC",
    "DEFAULT_DEPTH_TOPIC",
    "DEFAULT_INFO_TOPIC",
    "write_rgbd_mcap",
]

DEFAULT_COLOR_TOPIC = "/camera/camera/color/image_raw"
DEFAULT_DEPTH_TOPIC = "/camera/camera/aligned_depth_to_color/image_raw"
DEFAULT_INFO_TOPIC = "/camera/camera/color/camera_info"
COMPRESSIONS = ("zstd", "lz4", "none")

_HEADER_DEFS = """================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""

IMAGE_MSGDEF = (
    """std_msgs/Header header
uint32 height
uint32 width
string encoding
uint8 is_bigendian
uint32 step
uint8[] data
"""
    + _HEADER_DEFS
)

CAMERA_INFO_MSGDEF = (
    """std_msgs/Header header
uint32 height
uint32 width
string distortion_model
float64[] d
float64[9] k
float64[9] r
float64[12] p
uint32 binning_x
uint32 binning_y
sensor_msgs/RegionOfInterest roi
"""
    + _HEADER_DEFS
    + """================================================================================
MSG: sensor_msgs/RegionOfInterest
uint32 x_offset
uint32 y_offset
uint32 height
uint32 width
bool do_rectify
"""
)


def _stamp(stamp: float) -> tuple[dict[str, int], int]:
    # Split first: stamp * 1e9 would lose ~100 ns at today's epoch (2^53 ns ≈ 104 days).
    sec = int(np.floor(stamp))
    ns = sec * 1_000_000_000 + round((float(stamp) - sec) * 1e9)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}, ns


def _depth_payload(depth: NDArray[np.floating], encoding: str) -> tuple[bytes, int]:
    d = np.asarray(depth, dtype=np.float64)
    invalid = ~np.isfinite(d) | (d <= 0)
    if encoding == "16UC1":
        mm = np.rint(np.where(invalid, 0.0, d) * 1000.0)
        mm = np.where(mm > 65535, 0, mm).astype("<u2")  # beyond 65.5 m: invalid, as the sensor
        return mm.tobytes(), 2 * d.shape[1]
    f32 = np.where(invalid, np.nan, d).astype("<f4")
    return f32.tobytes(), 4 * d.shape[1]


def _check_frame(path: Path, k: int, frame: RgbdFrame, last_stamp: float | None) -> None:
    try:
        color, depth, intr = frame.color, frame.depth, frame.intrinsics
        w, h, stamp = int(intr.width), int(intr.height), float(frame.stamp)
    except (AttributeError, TypeError, ValueError) as err:
        msg = f"{path}: frame {k} is not an RGB-D frame: {err}"
        raise RecordingError(msg) from err
    if np.shape(color) != (h, w, 3) or np.asarray(color).dtype != np.uint8:
        msg = f"{path}: frame {k}: colour must be ({h}, {w}, 3) uint8, got {np.shape(color)}"
        raise RecordingError(msg)
    if np.shape(depth) != (h, w):
        msg = (
            f"{path}: frame {k}: depth must be ({h}, {w}) aligned to colour, got {np.shape(depth)}"
        )
        raise RecordingError(msg)
    if not np.isfinite(stamp) or stamp < 0:
        msg = f"{path}: frame {k}: stamp must be a finite time ≥ 0 s, got {stamp}"
        raise RecordingError(msg)
    if last_stamp is not None and stamp <= last_stamp:
        msg = f"{path}: frame {k}: stamps must increase ({stamp} s after {last_stamp} s)"
        raise RecordingError(msg)


def _messages(
    frame: RgbdFrame, depth_encoding: str
) -> tuple[int, dict[str, Any], dict[str, Any], dict[str, Any]]:
    """One frame's log time (ns) and its Image (colour), Image (depth) and CameraInfo messages."""
    intr = frame.intrinsics
    h, w = int(intr.height), int(intr.width)
    stamp, ns = _stamp(frame.stamp)
    header = {"stamp": stamp, "frame_id": str(frame.frame_id)}
    color = np.ascontiguousarray(frame.color, dtype=np.uint8)
    image = {
        "header": header,
        "height": h,
        "width": w,
        "encoding": "rgb8",
        "is_bigendian": 0,
        "step": 3 * w,
        "data": color.tobytes(),
    }
    payload, step = _depth_payload(frame.depth, depth_encoding)
    depth = {**image, "encoding": depth_encoding, "step": step, "data": payload}
    fx, fy, cx, cy = (float(intr.fx), float(intr.fy), float(intr.cx), float(intr.cy))
    info = {
        "header": header,
        "height": h,
        "width": w,
        "distortion_model": "plumb_bob",
        "d": [0.0] * 5,
        "k": [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        "r": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        "p": [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        "binning_x": 0,
        "binning_y": 0,
        "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
    }
    return ns, image, depth, info


def write_rgbd_mcap(
    path: str | os.PathLike[str],
    frames: Iterable[RgbdFrame],
    *,
    color_topic: str = DEFAULT_COLOR_TOPIC,
    depth_topic: str = DEFAULT_DEPTH_TOPIC,
    info_topic: str = DEFAULT_INFO_TOPIC,
    depth_encoding: str = "16UC1",
    compression: str = "zstd",
    chunk_size: int = 4 * 1024 * 1024,
) -> int:
    """Write ``frames`` (streamed, in stamp order) to a ROS 2 MCAP file at ``path``.

    Parameters
    ----------
    path : output ``.mcap`` path (written atomically).
    frames : iterable of RgbdFrame
        Frames with strictly increasing stamps, all of the same size.
    color_topic, depth_topic, info_topic : str
        Topic names; RealSense ROS 2 wrapper defaults.
    depth_encoding : {"16UC1", "32FC1"}
        16UC1: uint16 millimetres, 0 = invalid (what the RealSense publishes); 32FC1: float32
        metres, NaN = invalid.
    compression : {"zstd", "lz4", "none"}
        MCAP chunk compression.
    chunk_size : int, bytes
        Target MCAP chunk size.

    Returns
    -------
    int
        The number of frames written.

    Raises
    ------
    RecordingError
        On a bad option, a malformed frame (sizes, dtype, stamps), no frames, or a write failure.
        Nothing is left at ``path`` then (an existing file is kept).
    """
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    path = Path(path)
    if depth_encoding not in ("16UC1", "32FC1"):
        msg = f"{path}: depth_encoding must be 16UC1 or 32FC1, got {depth_encoding!r}"
        raise RecordingError(msg)
    if compression not in COMPRESSIONS:
        msg = f"{path}: compression must be one of {', '.join(COMPRESSIONS)}, got {compression!r}"
        raise RecordingError(msg)
    ctype = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}.get(
        compression, CompressionType.NONE
    )
    count = 0
    try:
        with atomic_path(path) as tmp, tmp.open("wb") as stream:
            writer = Writer(stream, chunk_size=chunk_size, compression=ctype)
            image_schema = writer.register_msgdef("sensor_msgs/msg/Image", IMAGE_MSGDEF)
            info_schema = writer.register_msgdef("sensor_msgs/msg/CameraInfo", CAMERA_INFO_MSGDEF)
            last: float | None = None
            size: tuple[int, int] | None = None
            for frame in frames:
                _check_frame(path, count, frame, last)
                intr = frame.intrinsics
                h, w = int(intr.height), int(intr.width)
                if size is not None and size != (h, w):
                    msg = f"{path}: frame {count}: size {w}x{h} differs from the first frame's"
                    raise RecordingError(msg)
                size = (h, w)
                ns, image, depth, info = _messages(frame, depth_encoding)
                writer.write_message(color_topic, image_schema, image, log_time=ns, sequence=count)
                writer.write_message(depth_topic, image_schema, depth, log_time=ns, sequence=count)
                writer.write_message(info_topic, info_schema, info, log_time=ns, sequence=count)
                last = float(frame.stamp)
                count += 1
            if count == 0:
                msg = f"{path}: no frames to write"
                raise RecordingError(msg)
            writer.finish()
    except OSError as err:
        msg = f"{path}: cannot write recording: {err}"
        raise RecordingError(msg) from err
    return count
