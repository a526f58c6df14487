"""Fixture writers: the same RGB-D frames in every container and encoding tcmap reads.

Each writer takes :class:`~tcmap_cli.io.frames.RgbdFrame` values (depth in whole millimetres,
see ``tests/io/scene.py``) and an image ``variant``:

- ``raw``: rgb8 + 16UC1 (mm)
- ``bgr8_32f``: bgr8 + 32FC1 (m, NaN holes)
- ``rgba8_padded_be``: rgba8 and big-endian 16UC1, both rows padded (step > width · bpp)
- ``bgra8``: bgra8 + 16UC1
- ``jpeg``: CompressedImage JPEG colour + compressedDepth (12-byte header + 16-bit PNG, mm)
- ``png_32f``: CompressedImage PNG colour + compressedDepth quantised 32FC1
"""

from __future__ import annotations

import base64
import json
import struct
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from tcmap_cli.io.frames import RgbdFrame

ROS2_NS = "/camera/camera"
ROS1_NS = "/camera"
VARIANTS = ("raw", "bgr8_32f", "rgba8_padded_be", "bgra8", "jpeg", "png_32f")
COMPRESSED = {"jpeg", "png_32f"}


# --- image payloads (ROS 2 field names) ---------------------------------------------------------


def _depth_u16(frame: RgbdFrame) -> np.ndarray:
    d = np.nan_to_num(frame.depth, nan=0.0)
    return np.round(d * 1000.0).astype(np.uint16)


def _pad(rows: np.ndarray, pad: int) -> tuple[bytes, int]:
    h, row = rows.shape
    out = np.zeros((h, row + pad), np.uint8)
    out[:, :row] = rows
    return out.tobytes(), row + pad


def raw_color(frame: RgbdFrame, encoding: str, pad: int = 0) -> dict[str, Any]:
    c = frame.color
    conv = {
        "rgb8": None,
        "bgr8": cv2.COLOR_RGB2BGR,
        "rgba8": cv2.COLOR_RGB2RGBA,
        "bgra8": cv2.COLOR_RGB2BGRA,
        "mono8": cv2.COLOR_RGB2GRAY,
    }[encoding]
    img = c if conv is None else cv2.cvtColor(c, conv)
    rows = np.ascontiguousarray(img).reshape(frame.height, -1)
    data, step = _pad(rows, pad)
    return {
        "height": frame.height,
        "width": frame.width,
        "encoding": encoding,
        "is_bigendian": 0,
        "step": step,
        "data": data,
    }


def raw_depth(frame: RgbdFrame, encoding: str, pad: int = 0, big: bool = False) -> dict[str, Any]:
    if encoding == "32FC1":
        arr = frame.depth.astype(">f4" if big else "<f4")
    else:
        arr = _depth_u16(frame).astype(">u2" if big else "<u2")
    rows = np.ascontiguousarray(arr).view(np.uint8).reshape(frame.height, -1)
    data, step = _pad(rows, pad)
    return {
        "height": frame.height,
        "width": frame.width,
        "encoding": encoding,
        "is_bigendian": int(big),
        "step": step,
        "data": data,
    }


def compressed_color(frame: RgbdFrame, fmt: str) -> dict[str, Any]:
    bgr = cv2.cvtColor(frame.color, cv2.COLOR_RGB2BGR)
    params = [cv2.IMWRITE_JPEG_QUALITY, 95] if fmt == "jpeg" else []
    ok, buf = cv2.imencode("." + fmt, bgr, params)
    assert ok
    return {"format": f"rgb8; {fmt} compressed bgr8", "data": buf.tobytes()}


def compressed_depth(frame: RgbdFrame, src: str = "16UC1") -> dict[str, Any]:
    if src == "16UC1":
        header = struct.pack("<iff", 0, 0.0, 0.0)
        img = _depth_u16(frame)
    else:  # quantised inverse depth, as compressed_depth_image_transport does
        z0, dmax = 100.0, 10.0
        qa = z0 * (z0 + 1.0)
        qb = 1.0 - qa / dmax
        header = struct.pack("<iff", 0, qa, qb)
        d = frame.depth
        with np.errstate(invalid="ignore", divide="ignore"):
            inv = np.where(np.isfinite(d), qa / d + qb, 0.0)
        img = np.round(inv).clip(0, 65535).astype(np.uint16)
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return {"format": f"{src}; compressedDepth png", "data": header + buf.tobytes()}


def camera_info(frame: RgbdFrame) -> dict[str, Any]:
    k = frame.intrinsics
    return {"height": frame.height, "width": frame.width, "k": k.matrix.ravel().tolist()}


def frame_payloads(frame: RgbdFrame, variant: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """(colour fields, depth fields) for a variant."""
    if variant == "raw":
        return raw_color(frame, "rgb8"), raw_depth(frame, "16UC1")
    if variant == "bgr8_32f":
        return raw_color(frame, "bgr8"), raw_depth(frame, "32FC1")
    if variant == "rgba8_padded_be":
        return raw_color(frame, "rgba8", pad=8), raw_depth(frame, "16UC1", pad=6, big=True)
    if variant == "bgra8":
        return raw_color(frame, "bgra8"), raw_depth(frame, "16UC1")
    if variant == "jpeg":
        return compressed_color(frame, "jpeg"), compressed_depth(frame, "16UC1")
    if variant == "png_32f":
        return compressed_color(frame, "png"), compressed_depth(frame, "32FC1")
    raise ValueError(variant)


def topics_for(ns: str, variant: str) -> dict[str, str]:
    if variant in COMPRESSED:
        return {
            "color": f"{ns}/color/image_raw/compressed",
            "depth": f"{ns}/aligned_depth_to_color/image_raw/compressedDepth",
            "info": f"{ns}/color/camera_info",
        }
    return {
        "color": f"{ns}/color/image_raw",
        "depth": f"{ns}/aligned_depth_to_color/image_raw",
        "info": f"{ns}/color/camera_info",
    }


# --- rosbags messages ---------------------------------------------------------------------------


def _store(ros1: bool) -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)


def _header(store: Any, stamp_ns: int, frame_id: str, ros1: bool) -> Any:
    t = store.types["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    h = store.types["std_msgs/msg/Header"]
    return h(seq=0, stamp=t, frame_id=frame_id) if ros1 else h(stamp=t, frame_id=frame_id)


def ros_message(
    store: Any, kind: str, fields: dict[str, Any], stamp_ns: int, frame_id: str, ros1: bool
) -> tuple[str, Any]:
    """(msgtype, rosbags message) for kind 'image', 'compressed' or 'info'."""
    hdr = _header(store, stamp_ns, frame_id, ros1)
    if kind == "image":
        f = dict(fields)
        f["data"] = np.frombuffer(f["data"], np.uint8)
        return "sensor_msgs/msg/Image", store.types["sensor_msgs/msg/Image"](header=hdr, **f)
    if kind == "compressed":
        cls = store.types["sensor_msgs/msg/CompressedImage"]
        return "sensor_msgs/msg/CompressedImage", cls(
            header=hdr, format=fields["format"], data=np.frombuffer(fields["data"], np.uint8)
        )
    roi = store.types["sensor_msgs/msg/RegionOfInterest"](
        x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
    )
    k = np.array(fields["k"], dtype=np.float64)
    p = np.zeros(12)
    p[[0, 2, 5, 6, 10]] = [k[0], k[2], k[4], k[5], 1.0]
    arrays = {"d": np.zeros(5), "k": k, "r": np.eye(3).ravel(), "p": p}
    if ros1:
        arrays = {key.upper(): v for key, v in arrays.items()}
    cls = store.types["sensor_msgs/msg/CameraInfo"]
    msg = cls(
        header=hdr,
        height=fields["height"],
        width=fields["width"],
        distortion_model="plumb_bob",
        binning_x=0,
        binning_y=0,
        roi=roi,
        **arrays,
    )
    return "sensor_msgs/msg/CameraInfo", msg


def ros_stream(
    frames: Iterable[RgbdFrame], variant: str, ns: str, ros1: bool, skip: Sequence[str] = ()
) -> Iterable[tuple[str, int, str, Any]]:
    """(topic, log time ns, msgtype, message) for every frame: info, colour, depth."""
    store = _store(ros1)
    topics = topics_for(ns, variant)
    kind = "compressed" if variant in COMPRESSED else "image"
    for fr in frames:
        t = round(fr.stamp * 1e9)
        col, dep = frame_payloads(fr, variant)
        for role, k, fields in (
            ("info", "info", camera_info(fr)),
            ("color", kind, col),
            ("depth", kind, dep),
        ):
            if role in skip:
                continue
            msgtype, msg = ros_message(store, k, fields, t, fr.frame_id, ros1)
            yield topics[role], t, msgtype, msg


# --- containers ---------------------------------------------------------------------------------


def write_mcap_ros(
    path: Path,
    frames: Iterable[RgbdFrame],
    variant: str = "raw",
    *,
    ros1: bool = False,
    compression: str = "zstd",
    skip: Sequence[str] = (),
    chunk_size: int = 1024 * 1024,
) -> Path:
    """MCAP with profile ros2 (ros2msg/cdr) or ros1 (ros1msg/ros1), serialised by rosbags."""
    from mcap.writer import CompressionType, Writer

    store = _store(ros1)
    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[
        compression
    ]
    with path.open("wb") as f:
        w = Writer(f, compression=comp, chunk_size=chunk_size)
        w.start(profile="ros1" if ros1 else "ros2", library="tcmap-tests")
        channels: dict[str, int] = {}
        for topic, t, msgtype, msg in ros_stream(
            frames, variant, ROS1_NS if ros1 else ROS2_NS, ros1, skip
        ):
            if topic not in channels:
                text, _ = store.generate_msgdef(msgtype, ros_version=1 if ros1 else 2)
                name = msgtype.replace("/msg/", "/") if ros1 else msgtype
                sid = w.register_schema(name, "ros1msg" if ros1 else "ros2msg", text.encode())
                channels[topic] = w.register_channel(topic, "ros1" if ros1 else "cdr", sid)
            data = store.serialize_ros1(msg, msgtype) if ros1 else store.serialize_cdr(msg, msgtype)
            w.add_message(channels[topic], log_time=t, data=bytes(data), publish_time=t)
        w.finish()
    return path


def write_mcap_ros2_native(path: Path, frames: Iterable[RgbdFrame]) -> Path:
    """raw variant through mcap_ros2's own writer (dict messages)."""
    from mcap_ros2.writer import Writer

    store = _store(False)
    topics = topics_for(ROS2_NS, "raw")
    with path.open("wb") as f:
        w = Writer(f)
        schemas = {
            m: w.register_msgdef(m, store.generate_msgdef(m, ros_version=2)[0])
            for m in ("sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo")
        }
        for fr in frames:
            t = round(fr.stamp * 1e9)
            hdr = {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": fr.frame_id}
            col, dep = frame_payloads(fr, "raw")
            info = camera_info(fr)
            info_msg = {
                "header": hdr,
                "height": info["height"],
                "width": info["width"],
                "distortion_model": "plumb_bob",
                "d": [0.0] * 5,
                "k": info["k"],
                "r": np.eye(3).ravel().tolist(),
                "p": [0.0] * 12,
            }
            w.write_message(topics["info"], schemas["sensor_msgs/msg/CameraInfo"], info_msg, t, t)
            for role, fields in (("color", col), ("depth", dep)):
                w.write_message(
                    topics[role], schemas["sensor_msgs/msg/Image"], {"header": hdr, **fields}, t, t
                )
        w.finish()
    return path


def write_mcap_protobuf(path: Path, frames: Iterable[RgbdFrame], variant: str = "raw") -> Path:
    """Foxglove protobuf: RawImage (raw) or CompressedImage (jpeg colour) + CameraCalibration."""
    from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
    from google.protobuf.timestamp_pb2 import Timestamp
    from mcap_protobuf.writer import Writer

    with path.open("wb") as f:
        w = Writer(f)
        for fr in frames:
            t = round(fr.stamp * 1e9)
            ts = Timestamp(seconds=t // 10**9, nanos=t % 10**9)
            info = camera_info(fr)
            w.write_message(
                "/camera/color/calibration",
                CameraCalibration(
                    timestamp=ts,
                    frame_id=fr.frame_id,
                    width=info["width"],
                    height=info["height"],
                    K=info["k"],
                ),
                log_time=t,
                publish_time=t,
            )
            if variant == "jpeg":
                c = compressed_color(fr, "jpeg")
                w.write_message(
                    "/camera/color/image",
                    CompressedImage(
                        timestamp=ts, frame_id=fr.frame_id, format="jpeg", data=c["data"]
                    ),
                    log_time=t,
                    publish_time=t,
                )
            else:
                c = raw_color(fr, "rgb8")
                w.write_message(
                    "/camera/color/image",
                    RawImage(
                        timestamp=ts,
                        frame_id=fr.frame_id,
                        width=c["width"],
                        height=c["height"],
                        encoding="rgb8",
                        step=c["step"],
                        data=c["data"],
                    ),
                    log_time=t,
                    publish_time=t,
                )
            d = raw_depth(fr, "16UC1")
            w.write_message(
                "/camera/depth/image",
                RawImage(
                    timestamp=ts,
                    frame_id=fr.frame_id,
                    width=d["width"],
                    height=d["height"],
                    encoding="16UC1",
                    step=d["step"],
                    data=d["data"],
                ),
                log_time=t,
                publish_time=t,
            )
        w.finish()
    return path


def write_mcap_json(path: Path, frames: Iterable[RgbdFrame]) -> Path:
    """Foxglove JSON schemas: RawImage (base64 data) + CameraCalibration."""
    from mcap.writer import Writer

    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile="", library="tcmap-tests")
        schema = json.dumps({"type": "object"}).encode()
        s_img = w.register_schema("foxglove.RawImage", "jsonschema", schema)
        s_cal = w.register_schema("foxglove.CameraCalibration", "jsonschema", schema)
        ch = {
            "color": w.register_channel("/cam/color", "json", s_img),
            "depth": w.register_channel("/cam/depth", "json", s_img),
            "info": w.register_channel("/cam/calibration", "json", s_cal),
        }
        for fr in frames:
            t = round(fr.stamp * 1e9)
            ts = {"sec": t // 10**9, "nsec": t % 10**9}
            info = camera_info(fr)
            msgs = {
                "info": {
                    "timestamp": ts,
                    "frame_id": fr.frame_id,
                    "width": info["width"],
                    "height": info["height"],
                    "K": info["k"],
                }
            }
            for role, fields in (
                ("color", raw_color(fr, "rgb8")),
                ("depth", raw_depth(fr, "16UC1")),
            ):
                m = {k: v for k, v in fields.items() if k != "is_bigendian"}
                m["data"] = base64.b64encode(fields["data"]).decode()
                msgs[role] = {"timestamp": ts, "frame_id": fr.frame_id, **m}
            for role, m in msgs.items():
                w.add_message(ch[role], log_time=t, data=json.dumps(m).encode(), publish_time=t)
        w.finish()
    return path


def write_bag(
    path: Path, frames: Iterable[RgbdFrame], variant: str = "raw", skip: Sequence[str] = ()
) -> Path:
    """ROS 1 bag v2.0 through rosbags' writer, RealSense ROS 1 names."""
    from rosbags.rosbag1 import Writer

    store = _store(True)
    with Writer(path) as w:
        conns: dict[str, Any] = {}
        for topic, t, msgtype, msg in ros_stream(frames, variant, ROS1_NS, True, skip):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=store)
            w.write(conns[topic], t, store.serialize_ros1(msg, msgtype))
    return path


def write_rosbag2(
    path: Path, frames: Iterable[RgbdFrame], variant: str = "raw", storage: str = "sqlite3"
) -> Path:
    """rosbag2 directory (sqlite3 or mcap storage) through rosbags' writer."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = _store(False)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conns: dict[str, Any] = {}
        for topic, t, msgtype, msg in ros_stream(frames, variant, ROS2_NS, False):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=store)
            w.write(conns[topic], t, store.serialize_cdr(msg, msgtype))
    return path
