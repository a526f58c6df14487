"""CIELAB segmentation: accuracy against the synthetic ground truth, automatic colour, options."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tcmap_cli.errors import InputError, PerceptionError
from tcmap_cli.io.frames import RgbdFrame
from tcmap_cli.perception import (
    Perceiver,
    SegmentOptions,
    choose_object,
    lab_to_hex,
    parse_color,
    segment,
)
from tcmap_cli.perception.segmentation import color_match, rgb_to_lab
from tests.io.scene import OBJECT_RGB, make_frame


def _truth(frame: RgbdFrame) -> np.ndarray:
    return np.any(frame.color != 128, axis=2)


def _iou(a, b):
    return (a & b).sum() / (a | b).sum()


def test_parse_color_hex_and_lab():
    lab = parse_color("#ff0000")
    assert lab == pytest.approx((53.24, 80.09, 67.20), abs=0.05)  # CIELAB of sRGB red (D65)
    assert parse_color("50,10,-20") == (50.0, 10.0, -20.0)
    assert lab_to_hex(lab) == "#ff0000"
    with pytest.raises(InputError, match=r"--color 'red': expected '#RRGGBB' or 'L,a,b'"):
        parse_color("red")
    with pytest.raises(InputError, match=r"--color '150,0,0'"):
        parse_color("150,0,0")


@pytest.mark.parametrize("tolerance", [5.0, 25.0, 60.0])
def test_lut_colour_match_equals_float_delta_e_up_to_rounding(tolerance):
    import cv2

    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, size=(200, 300, 3), dtype=np.uint8)
    lab8 = cv2.cvtColor(img, cv2.COLOR_RGB2Lab)
    lab = (40.0, 30.0, -10.0)
    d = lab8.astype(np.float64) - [lab[0] * 255 / 100, lab[1] + 128, lab[2] + 128]
    d[..., 0] *= 0.5 * 100 / 255
    de = np.sqrt((d**2).sum(axis=2))
    got = color_match(lab8, lab, 0.5, tolerance)
    sure_in, sure_out = de < 0.99 * tolerance, de > 1.01 * tolerance
    assert got[sure_in].all() and not got[sure_out].any()
    assert sure_in.sum() > 10


def test_segment_matches_ground_truth_at_full_resolution():
    frame = make_frame(1, 640, 480)
    mask = segment(frame, SegmentOptions(color_lab=rgb_to_lab(OBJECT_RGB)))
    assert mask.dtype == bool and mask.shape == (480, 640)
    assert _iou(mask, _truth(frame)) > 0.995


def test_auto_color_finds_the_object_and_segment_uses_it():
    frame = make_frame(0)
    lab = choose_object(frame, SegmentOptions()).chosen.color_lab
    # shading 0.8..1.0 of the base colour: the median is close to it
    assert np.linalg.norm(np.subtract(lab, rgb_to_lab(OBJECT_RGB))) < 8
    assert _iou(Perceiver().segment(frame), _truth(frame)) > 0.99
    with pytest.raises(InputError, match="needs an object colour"):
        segment(frame, SegmentOptions())


def test_largest_component_and_speckle_removal():
    frame = make_frame(0)
    color = frame.color.copy()
    color[5:9, 5:9] = OBJECT_RGB  # a small blob far from the object: a second component
    color[60, 150] = OBJECT_RGB  # a single-pixel speckle
    noisy = replace(frame, color=color)
    mask = segment(noisy, SegmentOptions(color_lab=rgb_to_lab(OBJECT_RGB)))
    assert not mask[5:9, 5:9].any() and not mask[60, 150]
    assert _iou(mask, _truth(frame)) > 0.99


def test_depth_range_cuts_the_mask():
    frame = make_frame(0)
    opts = SegmentOptions(color_lab=rgb_to_lab(OBJECT_RGB), depth_range=(0.0, 0.76))
    mask = segment(frame, opts)
    assert mask.any()
    assert np.nanmax(frame.depth[mask]) <= 0.76
    assert mask.sum() < _truth(frame).sum()


def test_no_object_colour():
    frame = make_frame(0)
    grey = replace(frame, color=np.full_like(frame.color, 128))
    # A uniform grey image: its one colour without chroma covers everything (background-like).
    with pytest.raises(PerceptionError, match=r"nothing object-like is visible; .*--color"):
        Perceiver().segment(grey)
    assert not segment(grey, SegmentOptions(color_lab=rgb_to_lab(OBJECT_RGB))).any()


def test_bad_options():
    with pytest.raises(InputError, match="--tolerance 0: must be > 0"):
        SegmentOptions(tolerance=0)
    with pytest.raises(InputError, match=r"--depth-range 2,1: need 0 <= near < far"):
        SegmentOptions(depth_range=(2, 1))


@pytest.mark.parametrize(("lab", "weight", "tolerance"), [((40.0, 30.0, -10.0), 0.5, 25.0),
                                                          ((70.0, -40.0, 50.0), 0.2, 30.0),
                                                          ((20.0, 5.0, 5.0), 1.0, 8.0)])  # fmt: skip
def test_colour_table_answers_exactly_as_colour_match(lab, weight, tolerance):
    import cv2

    from tcmap_cli.perception.segmentation import ColorTable

    rng = np.random.default_rng(1)
    img = rng.integers(0, 256, size=(240, 320, 3), dtype=np.uint8)
    # many colours near the object's, so both answers occur
    img[:40] = np.clip(_lab_to_rgb(lab) + rng.integers(-20, 21, (40, 320, 3)), 0, 255)
    table = ColorTable(lab, weight, tolerance)
    want = color_match(cv2.cvtColor(img, cv2.COLOR_RGB2Lab), lab, weight, tolerance)
    assert want.any() and not want.all()
    np.testing.assert_array_equal(table.match(img), want)  # blocks filled on the way
    view = img[17:201, 33:290]  # a strided window, blocks already known
    np.testing.assert_array_equal(table.match(view), want[17:201, 33:290])
    frame = make_frame(2, 640, 480)
    opts = SegmentOptions(color_lab=lab, lightness_weight=weight, tolerance=tolerance)
    roi = (slice(50, 400), slice(100, 500))
    for r in (None, roi):
        np.testing.assert_array_equal(segment(frame, opts, r, table), segment(frame, opts, r))


def _lab_to_rgb(lab):
    import cv2

    px = np.asarray(lab, dtype=np.float32).reshape(1, 1, 3)
    return np.clip(cv2.cvtColor(px, cv2.COLOR_Lab2RGB)[0, 0] * 255.0, 0, 255).astype(int)


@pytest.mark.parametrize("shape", [(120, 160), (480, 640)])  # 16-bit labels, 32-bit labels
def test_largest_component_is_the_one_opencvs_statistics_pick(shape):
    import cv2

    from tcmap_cli.perception.segmentation import largest_component

    rng = np.random.default_rng(3)
    for density in (0.3, 0.55, 0.7):  # many small components, a few large ones
        m = (rng.random(shape) < density).astype(np.uint8)
        _, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
        want = labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        np.testing.assert_array_equal(largest_component(m), want)
    tie = np.zeros(shape, np.uint8)
    tie[10:20, 10:20] = 1
    tie[40:50, 40:50] = 1  # the same area: the first one wins
    assert largest_component(tie)[15, 15] and not largest_component(tie)[45, 45]
    assert not largest_component(np.zeros(shape, np.uint8)).any()
