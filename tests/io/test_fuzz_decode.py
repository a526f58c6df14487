"""Fuzzed image and camera-info decoding: a valid image / intrinsics, or a TcmapError."""

from __future__ import annotations

import base64
import struct
from types import SimpleNamespace

import cv2
import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from tcmap_cli.io.decode import (
    COLOR_ENCODINGS,
    DEPTH_ENCODINGS,
    decode_color,
    decode_depth,
    intrinsics_from_msg,
)
from tests.fuzzing import fuzz, parse_or_tcmap_error

ENCODINGS = [*COLOR_ENCODINGS, *DEPTH_ENCODINGS, "16UC1", "RGB8", "yuv422", "", "32FC3"]
FORMATS = ["jpeg", "png", "rgb8; jpeg compressed bgr8", "16UC1; compressedDepth png",
           "32FC1; compressedDepth png", "16UC1; compressedDepth rvl", "compressedDepth", ""]  # fmt: skip


def _png(depth16: bool) -> bytes:
    img = (np.arange(48).reshape(6, 8) * (900 if depth16 else 5)).astype(
        np.uint16 if depth16 else np.uint8
    )
    return cv2.imencode(".png", img)[1].tobytes()


def _mutate(data: bytes, flips: list[tuple[int, int]], cut: int | None) -> bytes:
    buf = bytearray(data)
    for pos, val in flips:
        if buf:
            buf[pos % len(buf)] = val
    return bytes(buf[:cut] if cut is not None else buf)


payloads = st.one_of(
    st.binary(max_size=600),
    st.builds(
        _mutate,
        st.sampled_from(
            [
                _png(True),
                _png(False),
                cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))[1].tobytes(),
            ]
        ),
        st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 255)), max_size=4),
        st.one_of(st.none(), st.integers(0, 400)),
    ),
)
#: compressedDepth: an optional 12-byte ConfigHeader (format int32, two float32) before a PNG
headers = st.builds(
    lambda fmt, a, b: struct.pack("<iff", fmt, a, b),
    st.integers(-(2**31), 2**31 - 1),
    st.floats(width=32, allow_nan=True, allow_infinity=True),
    st.floats(width=32, allow_nan=True, allow_infinity=True),
)
data_fields = st.one_of(
    payloads,
    payloads.map(lambda b: list(b)),  # some deserialisers give a list of ints
    payloads.map(lambda b: base64.b64encode(b).decode()),  # JSON: base64 text
    st.text(max_size=40),  # JSON text that is not base64
)


def _check_color(img, msg):
    if img is not None:
        assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
        if not hasattr(msg, "format"):
            assert img.shape[:2] == (msg.height, msg.width)


def _check_depth(depth, msg):
    if depth is not None:
        assert depth.dtype == np.float32 and depth.ndim == 2
        valid = depth[np.isfinite(depth)]
        assert (valid > 0).all()
        if not hasattr(msg, "format"):
            assert depth.shape == (msg.height, msg.width)


@fuzz(150)
@given(
    encoding=st.sampled_from(ENCODINGS) | st.text(max_size=8),
    width=st.integers(-2, 40),
    height=st.integers(-2, 40),
    step=st.integers(-4, 200),
    bigendian=st.integers(0, 1),
    data=data_fields,
)
def test_raw_images(encoding, width, height, step, bigendian, data):
    msg = SimpleNamespace(encoding=encoding, width=width, height=height, step=step,
                          is_bigendian=bigendian, data=data)  # fmt: skip
    _check_color(parse_or_tcmap_error(decode_color, msg, "f.mcap: /color"), msg)
    _check_depth(parse_or_tcmap_error(decode_depth, msg, "f.mcap: /depth", 0.001), msg)


@fuzz(150)
@given(
    fmt=st.sampled_from(FORMATS) | st.text(max_size=30),
    header=st.one_of(st.just(b""), headers),
    data=payloads,
    as_text=st.booleans(),
)
def test_compressed_images_and_compressed_depth_headers(fmt, header, data, as_text):
    raw = header + data
    msg = SimpleNamespace(format=fmt, data=base64.b64encode(raw).decode() if as_text else raw)
    _check_color(parse_or_tcmap_error(decode_color, msg, "f.mcap: /color/compressed"), msg)
    _check_depth(parse_or_tcmap_error(decode_depth, msg, "f.mcap: /depth/compressedDepth"), msg)


numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-(10**6), 10**6))


@fuzz(150)
@given(
    k=st.one_of(st.none(), st.lists(numbers, max_size=12)),
    width=st.integers(-5, 5000),
    height=st.integers(-5, 5000),
    upper=st.booleans(),
)
def test_camera_info(k, width, height, upper):
    msg = SimpleNamespace(width=width, height=height, **{"K" if upper else "k": k})
    got = parse_or_tcmap_error(intrinsics_from_msg, msg, "f.mcap: /camera_info")
    if got is not None:
        assert np.isfinite([got.fx, got.fy, got.cx, got.cy]).all()
        assert got.fx > 0 and got.fy > 0 and got.width > 0 and got.height > 0
