"""Image and camera-info decoding, one encoding at a time."""

from __future__ import annotations

import struct
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from tcmap_cli.errors import RecordingError
from tcmap_cli.io.decode import decode_color, decode_depth, intrinsics_from_msg, stamp_ns
from tests.io import recwriters as rw
from tests.io.scene import make_frame

FRAME = make_frame(0, 40, 30)


def _raw(fields):
    return SimpleNamespace(**fields)


@pytest.mark.parametrize("enc", ["rgb8", "bgr8", "rgba8", "bgra8"])
@pytest.mark.parametrize("pad", [0, 5])
def test_colour_encodings_with_padding(enc, pad):
    got = decode_color(_raw(rw.raw_color(FRAME, enc, pad=pad)), "f: /c")
    assert got.dtype == np.uint8 and got.shape == (30, 40, 3)
    assert np.array_equal(got, FRAME.color)


def test_mono8_becomes_grey_rgb():
    got = decode_color(_raw(rw.raw_color(FRAME, "mono8")), "f: /c")
    grey = cv2.cvtColor(FRAME.color, cv2.COLOR_RGB2GRAY)
    assert np.array_equal(got[..., 0], grey) and np.array_equal(got[..., 2], grey)


@pytest.mark.parametrize("big", [False, True])
@pytest.mark.parametrize("enc", ["16UC1", "32FC1"])
def test_depth_encodings_endianness_and_padding(enc, big):
    got = decode_depth(_raw(rw.raw_depth(FRAME, enc, pad=4, big=big)), "f: /d")
    assert got.dtype == np.float32
    assert np.array_equal(np.isnan(got), np.isnan(FRAME.depth))
    ok = ~np.isnan(FRAME.depth)
    np.testing.assert_allclose(got[ok], FRAME.depth[ok], atol=1e-6)


def test_depth_scale_applies_to_16bit_only():
    d16 = decode_depth(_raw(rw.raw_depth(FRAME, "16UC1")), "f", depth_scale=1e-4)
    d32 = decode_depth(_raw(rw.raw_depth(FRAME, "32FC1")), "f", depth_scale=1e-4)
    ok = ~np.isnan(FRAME.depth)
    np.testing.assert_allclose(d16[ok], 0.1 * FRAME.depth[ok], rtol=1e-5)
    np.testing.assert_allclose(d32[ok], FRAME.depth[ok], rtol=1e-6)


def test_compressed_colour_and_depth():
    c = decode_color(SimpleNamespace(**rw.compressed_color(FRAME, "png")), "f: /c")
    assert np.array_equal(c, FRAME.color)
    d = decode_depth(SimpleNamespace(**rw.compressed_depth(FRAME, "16UC1")), "f: /d")
    np.testing.assert_array_equal(np.isnan(d), np.isnan(FRAME.depth))
    q = decode_depth(SimpleNamespace(**rw.compressed_depth(FRAME, "32FC1")), "f: /d")
    ok = ~np.isnan(FRAME.depth)
    np.testing.assert_allclose(q[ok], FRAME.depth[ok], atol=1e-4)  # quantised inverse depth


def test_compressed_depth_without_header_and_plain_png_depth():
    msg = rw.compressed_depth(FRAME, "16UC1")
    bare = SimpleNamespace(format=msg["format"], data=msg["data"][12:])
    np.testing.assert_array_equal(
        decode_depth(bare, "f"), decode_depth(SimpleNamespace(**msg), "f")
    )
    png = SimpleNamespace(format="png", data=bare.data)  # a 16-bit PNG on a plain CompressedImage
    np.testing.assert_array_equal(decode_depth(png, "f"), decode_depth(SimpleNamespace(**msg), "f"))


def test_decode_errors_name_topic_encoding_and_sizes():
    bad = _raw({**rw.raw_color(FRAME, "rgb8"), "encoding": "bayer_rggb8"})
    with pytest.raises(
        RecordingError, match=r"rec\.mcap: /c: unknown colour encoding 'bayer_rggb8'"
    ):
        decode_color(bad, "rec.mcap: /c")
    bad = _raw({**rw.raw_depth(FRAME, "16UC1"), "encoding": "16SC3"})
    with pytest.raises(RecordingError, match=r"/d: unknown depth encoding '16SC3' \(supported"):
        decode_depth(bad, "rec.mcap: /d")
    short = rw.raw_depth(FRAME, "16UC1")
    short["data"] = short["data"][:100]
    with pytest.raises(
        RecordingError,
        match=r"short buffer: 100 bytes for a 40x30 '16UC1' image "
        r"with step 80 \(needs 2400\)",
    ):
        decode_depth(_raw(short), "rec.mcap: /d")
    small_step = {**rw.raw_color(FRAME, "rgb8"), "step": 10}
    with pytest.raises(RecordingError, match=r"step 10 < width 40 × 3 bytes"):
        decode_color(_raw(small_step), "x")
    with pytest.raises(
        RecordingError, match=r"cannot decode 4-byte compressed image \(format 'jpeg'"
    ):
        decode_color(SimpleNamespace(format="jpeg", data=b"\xff\xd8\x00\x01"), "x")
    junk = SimpleNamespace(
        format="16UC1; compressedDepth png", data=struct.pack("<iff", 0, 0, 0) + b"junk"
    )
    with pytest.raises(RecordingError, match="compressedDepth data of 16 bytes has no PNG"):
        decode_depth(junk, "x")
    rvl = SimpleNamespace(format="16UC1; compressedDepth rvl", data=b"\x00" * 40)
    with pytest.raises(RecordingError, match="compressedDepth RVL is not supported"):
        decode_depth(rvl, "x")


def test_json_base64_data_and_stamps():
    import base64

    f = rw.raw_color(FRAME, "rgb8")
    msg = SimpleNamespace(
        **{**f, "data": base64.b64encode(f["data"]).decode()},
        timestamp=SimpleNamespace(sec=5, nsec=7),
    )
    assert np.array_equal(decode_color(msg, "x"), FRAME.color)
    assert stamp_ns(msg) == 5_000_000_007
    ros1 = SimpleNamespace(
        header=SimpleNamespace(stamp=SimpleNamespace(secs=1, nsecs=2), frame_id="a")
    )
    assert stamp_ns(ros1) == 1_000_000_002
    pb = SimpleNamespace(timestamp=SimpleNamespace(seconds=3, nanos=4))
    assert stamp_ns(pb) == 3_000_000_004
    with pytest.raises(RecordingError, match="has no header stamp or timestamp"):
        stamp_ns(SimpleNamespace(data=b""))


def test_intrinsics_from_camera_info_spellings():
    k = [500.0, 0, 320, 0, 510.0, 240, 0, 0, 1]
    a = intrinsics_from_msg(SimpleNamespace(k=k, width=640, height=480), "x")
    b = intrinsics_from_msg(SimpleNamespace(K=k, width=640, height=480), "x")
    assert a == b
    assert (a.fx, a.fy, a.cx, a.cy) == (500, 510, 320, 240)
    np.testing.assert_array_equal(a.matrix, np.array(k).reshape(3, 3))
    with pytest.raises(RecordingError, match=r"/info: camera info has no valid K matrix"):
        intrinsics_from_msg(SimpleNamespace(k=[0.0] * 9, width=640, height=480), "rec: /info")
