"""Turn decoded image / camera-info messages of any supported schema into numpy arrays.

The readers hand over message objects from several deserialisers (mcap_ros2 / mcap_ros1
dynamic classes, rosbags dataclasses, Foxglove protobuf messages, JSON namespaces). They share
field names up to a few spellings (``header.stamp.sec`` / ``.secs``, ``timestamp.seconds``,
CameraInfo ``k`` / ``K``), so this module reads fields by duck typing instead of per-type code.

Conventions: colour comes out as (H, W, 3) uint8 RGB; depth as (H, W) float32 metres with NaN
where invalid (0 in integer depth, non-finite or <= 0 in float depth).
"""

from __future__ import annotations

import base64
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import RecordingError
from tcmap_cli.io.frames import CameraIntrinsics

__all__ = [
    "COLOR_ENCODINGS",
    "DEFAULT_DEPTH_SCALE",
    "DEPTH_ENCODINGS",
    "decode_color",
    "decode_depth",
    "frame_id_of",
    "image_encoding",
    "intrinsics_from_msg",
    "is_compressed",
    "stamp_ns",
]

#: raw colour encodings -> (channels, cv2 conversion to RGB or None)
COLOR_ENCODINGS: dict[str, tuple[int, int | None]] = {
    "rgb8": (3, None),
    "bgr8": (3, cv2.COLOR_BGR2RGB),
    "rgba8": (4, cv2.COLOR_RGBA2RGB),
    "bgra8": (4, cv2.COLOR_BGRA2RGB),
    "mono8": (1, cv2.COLOR_GRAY2RGB),
    "8uc1": (1, cv2.COLOR_GRAY2RGB),
}
#: raw depth encodings -> numpy dtype (little-endian)
DEPTH_ENCODINGS: dict[str, str] = {"16uc1": "<u2", "mono16": "<u2", "32fc1": "<f4"}
#: metres per unit of integer depth when the user gives no --depth-scale (RealSense: mm)
DEFAULT_DEPTH_SCALE = 0.001
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _get(msg: Any, *names: str, default: Any = None) -> Any:
    for name in names:
        if hasattr(msg, name):
            return getattr(msg, name)
    return default


def stamp_ns(msg: Any) -> int:
    """Return the header stamp of a message in integer nanoseconds.

    Reads ROS 1/2 ``header.stamp`` or Foxglove ``timestamp``; raises RecordingError when the
    message has neither.
    """
    stamp = _get(msg, "header")
    stamp = _get(stamp, "stamp") if stamp is not None else _get(msg, "timestamp")
    if stamp is None:
        msg_ = f"message of type {type(msg).__name__} has no header stamp or timestamp"
        raise RecordingError(msg_)
    sec = _get(stamp, "sec", "secs", "seconds", default=0)
    nsec = _get(stamp, "nanosec", "nsecs", "nanos", "nsec", default=0)
    return int(sec) * 1_000_000_000 + int(nsec)


def frame_id_of(msg: Any) -> str:
    """``header.frame_id`` (ROS) or ``frame_id`` (Foxglove), '' if absent."""
    header = _get(msg, "header")
    return str(_get(header if header is not None else msg, "frame_id", default=""))


def is_compressed(msg: Any) -> bool:
    """Tell CompressedImage-like messages (a ``format`` field, no ``encoding``)."""
    return hasattr(msg, "format") and not hasattr(msg, "encoding")


def image_encoding(msg: Any) -> str:
    """Return the user-facing encoding: ``encoding`` of raw images, ``format`` otherwise."""
    return str(_get(msg, "encoding", "format", default=""))


def _buffer(msg: Any, where: str = "message") -> bytes | NDArray[np.uint8]:
    data = _get(msg, "data", default=b"")
    try:
        if isinstance(data, str):  # JSON carries bytes as base64
            return base64.b64decode(data)
        if isinstance(data, np.ndarray):
            return data
        if isinstance(data, list | tuple):
            return bytes(data)
        return bytes(data) if not isinstance(data, bytes) else data
    except (ValueError, TypeError) as err:  # binascii.Error is a ValueError
        msg_ = f"{where}: image data is neither bytes nor base64 text ({err})"
        raise RecordingError(msg_) from None


def _raw_pixels(msg: Any, where: str, bytes_per_px: int) -> tuple[NDArray[np.uint8], int, int]:
    """(H, W*bytes_per_px) uint8 view of a raw image, checking step and buffer size."""
    height, width = int(msg.height), int(msg.width)
    enc = image_encoding(msg)
    row = width * bytes_per_px
    step = int(_get(msg, "step", default=0)) or row
    data = np.frombuffer(_buffer(msg, where), dtype=np.uint8)
    if height <= 0 or width <= 0:
        msg_ = f"{where}: image has size {width}x{height} (encoding {enc!r})"
        raise RecordingError(msg_)
    if step < row:
        msg_ = f"{where}: step {step} < width {width} × {bytes_per_px} bytes (encoding {enc!r})"
        raise RecordingError(msg_)
    need = step * (height - 1) + row
    if data.size < need:
        msg_ = (
            f"{where}: short buffer: {data.size} bytes for a {width}x{height} {enc!r} image "
            f"with step {step} (needs {need})"
        )
        raise RecordingError(msg_)
    if data.size < step * height:  # last row unpadded
        data = np.concatenate([data[:need], np.zeros(step * height - need, np.uint8)])
    return data[: step * height].reshape(height, step)[:, :row], height, width


#: JPEG flags: decode straight to RGB where OpenCV can (≥ 4.11); camera frames carry no EXIF
#: orientation, so none is looked for. Decoding is codec-bound either way (≈ 1.3 ms for a
#: 640×480 JPEG, ≈ 4 ms for a 16-bit depth PNG, CPU time on this machine; simplejpeg was
#: ≈ 0.2 ms faster on the JPEG, pyspng, imagecodecs and Pillow within 5 % on the PNG: no extra
#: dependency is worth it).
_IMREAD_RGB: int | None = (
    cv2.IMREAD_COLOR_RGB | cv2.IMREAD_IGNORE_ORIENTATION
    if hasattr(cv2, "IMREAD_COLOR_RGB")
    else None
)


def _imdecode(buf: bytes | NDArray[np.uint8], flags: int, where: str, fmt: str) -> NDArray[Any]:
    arr = np.frombuffer(buf, dtype=np.uint8)
    img = cv2.imdecode(arr, flags) if arr.size else None
    if img is None:
        msg_ = f"{where}: cannot decode {arr.size}-byte compressed image (format {fmt!r})"
        raise RecordingError(msg_)
    return img


def decode_color(msg: Any, where: str) -> NDArray[np.uint8]:
    """Colour image of a raw or compressed image message as (H, W, 3) uint8 RGB.

    Parameters
    ----------
    msg : a decoded ``sensor_msgs/Image``, ``sensor_msgs/CompressedImage``, ``foxglove.RawImage``
        or ``foxglove.CompressedImage`` message.
    where : str. "file: topic" used in error messages.

    Raises
    ------
    RecordingError
        Unknown encoding, short buffer, undecodable compressed data.
    """
    if is_compressed(msg):
        fmt = str(msg.format)
        if _IMREAD_RGB is not None:
            return _imdecode(_buffer(msg, where), _IMREAD_RGB, where, fmt)
        flags = cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION
        img = _imdecode(_buffer(msg, where), flags, where, fmt)
        # OpenCV decodes to BGR whatever the ROS format string says about the source.
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    enc = image_encoding(msg)
    spec = COLOR_ENCODINGS.get(enc.lower())
    if spec is None:
        msg_ = (
            f"{where}: unknown colour encoding {enc!r} "
            f"(supported: {', '.join(k for k in COLOR_ENCODINGS if not k[0].isdigit())})"
        )
        raise RecordingError(msg_)
    channels, conversion = spec
    pix, h, w = _raw_pixels(msg, where, channels)
    img = pix.reshape(h, w, channels) if channels > 1 else pix.reshape(h, w)
    if conversion is None:
        return np.ascontiguousarray(img)
    return cv2.cvtColor(np.ascontiguousarray(img), conversion)


def _compressed_depth(msg: Any, where: str, depth_scale: float) -> NDArray[np.float32]:
    """compressed_depth_image_transport: optional 12-byte ConfigHeader + 16-bit PNG."""
    fmt = str(msg.format)
    raw = _buffer(msg, where)
    buf = bytes(raw) if isinstance(raw, np.ndarray) else raw
    header = b""
    if buf[:8] != _PNG_MAGIC:
        if buf[12:20] != _PNG_MAGIC:
            if "rvl" in fmt.lower():
                msg_ = f"{where}: compressedDepth RVL is not supported (format {fmt!r})"
                raise RecordingError(msg_)
            msg_ = f"{where}: compressedDepth data of {len(buf)} bytes has no PNG (format {fmt!r})"
            raise RecordingError(msg_)
        header, buf = buf[:12], buf[12:]
    img = _imdecode(buf, cv2.IMREAD_UNCHANGED, where, fmt)
    if img.ndim != 2 or img.dtype != np.uint16:
        msg_ = f"{where}: compressedDepth PNG is {img.dtype} {img.shape}, not 16-bit mono"
        raise RecordingError(msg_)
    src = fmt.split(";")[0].strip().lower()
    if src == "32fc1":
        # Quantised inverse depth (compressed_depth_image_transport): z = a / (v - b), 0 invalid.
        if len(header) != 12:
            msg_ = f"{where}: 32FC1 compressedDepth without its 12-byte quantisation header"
            raise RecordingError(msg_)
        qa, qb = np.frombuffer(header[4:12], dtype="<f4")
        v = img.astype(np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = (qa / (v - qb)).astype(np.float32)
        depth[(img == 0) | ~np.isfinite(depth) | (depth <= 0)] = np.nan
        return depth
    depth = img.astype(np.float32) * np.float32(depth_scale)
    depth[img == 0] = np.nan
    return depth


def decode_depth(msg: Any, where: str, depth_scale: float | None = None) -> NDArray[np.float32]:
    """Depth image of a raw, compressed or compressedDepth message as (H, W) float32 metres.

    Parameters
    ----------
    msg : a decoded depth image message (16UC1 / mono16 / 32FC1 raw, compressedDepth, or a
        16-bit PNG CompressedImage).
    where : str. "file: topic" for error messages.
    depth_scale : float, metres per integer unit, for 16-bit depth (default 0.001: millimetres).
        32FC1 depth is metres already and is not scaled.

    Returns
    -------
    depth : (H, W) float32, metres; NaN where invalid.
    """
    scale = DEFAULT_DEPTH_SCALE if depth_scale is None else float(depth_scale)
    if is_compressed(msg):
        fmt = str(msg.format)
        if "compresseddepth" in fmt.lower().replace(" ", ""):
            return _compressed_depth(msg, where, scale)
        img = _imdecode(_buffer(msg, where), cv2.IMREAD_UNCHANGED, where, fmt)
        if img.ndim != 2 or img.dtype != np.uint16:
            msg_ = f"{where}: compressed depth (format {fmt!r}) decodes to {img.dtype} {img.shape}"
            raise RecordingError(msg_)
        depth = img.astype(np.float32) * np.float32(scale)
        depth[img == 0] = np.nan
        return depth
    enc = image_encoding(msg)
    dtype = DEPTH_ENCODINGS.get(enc.lower())
    if dtype is None:
        msg_ = f"{where}: unknown depth encoding {enc!r} (supported: 16UC1, mono16, 32FC1)"
        raise RecordingError(msg_)
    dt = np.dtype(dtype)
    if int(_get(msg, "is_bigendian", default=0)):
        dt = dt.newbyteorder(">")
    pix, h, w = _raw_pixels(msg, where, dt.itemsize)
    vals = np.ascontiguousarray(pix).view(dt).reshape(h, w)
    if dt.kind == "f":
        depth = vals.astype(np.float32)
        depth[~np.isfinite(depth) | (depth <= 0)] = np.nan
        return depth
    depth = vals.astype(np.float32) * np.float32(scale)
    depth[vals == 0] = np.nan
    return depth


def intrinsics_from_msg(msg: Any, where: str) -> CameraIntrinsics:
    """Intrinsics of a ``sensor_msgs/CameraInfo`` (``k`` / ``K``) or ``foxglove.CameraCalibration``.

    Raises
    ------
    RecordingError
        If the matrix is missing, not 9 numbers, or has a zero focal length.
    """
    k = _get(msg, "k", "K")
    vals = np.asarray(list(k) if k is not None else [], dtype=np.float64).ravel()
    if vals.size != 9 or vals[0] <= 0 or vals[4] <= 0:
        msg_ = f"{where}: camera info has no valid K matrix (got {vals.tolist()})"
        raise RecordingError(msg_)
    try:
        return CameraIntrinsics(
            float(vals[0]), float(vals[4]), float(vals[2]), float(vals[5]),
            int(msg.width), int(msg.height),
        )  # fmt: skip
    except Exception as err:
        msg_ = f"{where}: bad camera info: {err}"
        raise RecordingError(msg_) from err
