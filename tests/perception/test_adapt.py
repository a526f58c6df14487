"""Colour tests fitted to the scene: dim scenes and objects without chroma."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from tcmap_cli.cli.main import cli
from tcmap_cli.errors import ObjectChoiceError
from tcmap_cli.perception import Perceiver
from tcmap_cli.perception.adapt import (
    achromatic_colors,
    fitted_test,
    own_extent,
    weighted_distance,
)
from tcmap_cli.perception.segmentation import SegmentOptions, parse_color
from tests.perception.scenes import (
    NEAR_SCENES,
    PLAIN_SCENES,
    SCENE_FRAMES,
    first_frame,
    simulated_scene,
)


def _lab8(lab: tuple[float, float, float], n: int, spread: float, seed: int) -> np.ndarray:
    """(n, 3) uint8 OpenCV Lab pixels around ``lab`` (L* 0..100), Gaussian ``spread``."""
    rng = np.random.default_rng(seed)
    px = np.array(lab) + rng.normal(0.0, spread, (n, 3))
    enc = np.column_stack([px[:, 0] * 255 / 100, px[:, 1] + 128, px[:, 2] + 128])
    return np.clip(np.round(enc), 0, 255).astype(np.uint8)


YELLOW = (30.0, -4.0, 32.0)  # a yellow cloth under dim light ...
BROWN = (14.0, 3.0, 9.0)  # ... on a dark brown table: 24 ΔE apart with L* weighted 0.2


def test_weighted_distance_matches_the_colour_test_formula():
    px = _lab8(YELLOW, 50, 5.0, 0)
    d = weighted_distance(px, BROWN, 0.2)
    f = px.astype(np.float64)
    lab = np.column_stack([f[:, 0] * 100 / 255, f[:, 1] - 128.0, f[:, 2] - 128.0])
    want = np.sqrt(((lab - BROWN) * [0.2, 1, 1]) ** 2 @ np.ones(3))
    assert np.allclose(d, want, atol=1e-4)


def test_a_tolerance_is_fitted_into_the_gap_before_the_table():
    pixels = np.vstack([_lab8(YELLOW, 3000, 1.0, 1), _lab8(BROWN, 17000, 1.0, 2)])
    tol, weight = fitted_test(pixels, YELLOW, 0.2, 30.0, 20.0)
    assert weight == 0.2
    d_table = weighted_distance(pixels[3000:], YELLOW, 0.2)
    d_cloth = weighted_distance(pixels[:3000], YELLOW, 0.2)
    assert np.percentile(d_cloth, 99.9) < tol < d_table.min()
    assert tol < 30.0


def test_no_tolerance_when_the_colours_overlap():
    near = (30.0, -4.0, 18.0)  # 14 ΔE from the yellow, both spread by 6: no empty valley
    pixels = np.vstack([_lab8(YELLOW, 3000, 6.0, 3), _lab8(near, 17000, 6.0, 4)])
    assert fitted_test(pixels, YELLOW, 0.2, 30.0, 20.0) is None


def test_a_colour_without_chroma_counts_lightness_in_full():
    white, dark = (84.0, -1.0, 3.0), (22.0, 0.5, -1.0)
    pixels = np.vstack([_lab8(white, 3000, 2.0, 5), _lab8(dark, 17000, 2.0, 6)])
    # Nothing else within twice the tolerance: the full tolerance, with L* weight 1.
    assert fitted_test(pixels, white, 0.2, 30.0, 20.0) == (30.0, 1.0)
    # A saturated colour with nothing near it keeps the plain test (nothing to fit).
    assert fitted_test(pixels, (60.0, 40.0, 40.0), 0.2, 30.0, 20.0) is None


GREEN = (52.0, -27.0, 29.0)  # green felt ...
OLIVE = (48.0, -19.0, 41.0)  # ... and an olive sheet on it: 14 apart in a*b*


def _olive_on_green() -> np.ndarray:
    """A large table mode and a small object mode, a tenth as dense, 14 ΔE out."""
    return np.vstack([_lab8(GREEN, 20000, 1.0, 7), _lab8(OLIVE, 600, 1.5, 8)])


def test_the_table_s_own_extent_ends_before_a_nearby_object():
    pixels = _olive_on_green()
    d = weighted_distance(pixels, GREEN, 0.2)
    extent = own_extent(d, 30.0)
    assert extent is not None
    assert np.percentile(d[:20000], 99) < extent + 1 and extent < np.percentile(d[20000:], 1)
    assert own_extent(d[:0], 30.0) is None  # no pixels, no mode


def test_a_small_object_s_mode_is_found_among_its_own_pixels():
    pixels = _olive_on_green()
    # Beside the table's mode the object's is under a tenth of the highest: taken as noise.
    assert fitted_test(pixels, OLIVE, 0.2, 30.0, 20.0) is None
    own = np.zeros(len(pixels), dtype=bool)
    own[20000:] = True
    tol, weight = fitted_test(pixels, OLIVE, 0.2, 30.0, 20.0, own)
    d = weighted_distance(pixels, OLIVE, 0.2)
    assert weight == 0.2
    assert np.percentile(d[20000:], 99) < tol < d[:20000].min()


def test_achromatic_colours_are_the_lightness_peaks():
    white, dark, red = (84.0, -1.0, 3.0), (22.0, 0.5, -1.0), (50.0, 60.0, 40.0)
    pixels = np.vstack([_lab8(dark, 9000, 1.5, 7), _lab8(white, 3000, 1.5, 8),
                        _lab8(red, 5000, 1.5, 9)])  # fmt: skip
    colors = achromatic_colors(pixels, 20.0, 100)
    assert len(colors) == 2
    assert abs(colors[0][0] - 22.0) < 2 and abs(colors[1][0] - 84.0) < 2  # largest first
    assert all(np.hypot(c[1], c[2]) < 5 for c in colors)
    assert achromatic_colors(pixels[:100], 20.0, 200) == []  # too few pixels for a peak


def test_two_greys_ten_lightness_units_apart_are_two_candidates_with_a_test_between():
    # A grey table and a darker grey sheet on it, 9.4 L* apart, the sheet 12 % of the pixels
    # (as rendered in a grey sweep scene; the dip between their modes is at 0.25 of the
    # sheet's, 0.30 there): a fixed ±12 L* around the table's peak took the
    # sheet's pixels with it.
    table, sheet = (37.6, 1.0, -2.0), (28.2, 2.0, -2.0)
    pixels = np.vstack([_lab8(table, 60000, 1.0, 11), _lab8(sheet, 8000, 1.0, 12)])
    colors = achromatic_colors(pixels, 20.0, 100)
    assert len(colors) == 2
    assert abs(colors[0][0] - 37.6) < 1.5 and abs(colors[1][0] - 28.2) < 1.5
    light = pixels[:, 0] * (100.0 / 255.0)
    own = np.abs(light - colors[1][0]) <= 6.0
    tol, weight = fitted_test(pixels, colors[1], 0.2, 30.0, 20.0, own)
    d = weighted_distance(pixels, colors[1], 1.0)
    assert weight == 1.0 and 5.0 <= tol <= 8.0
    assert (d[60000:] <= tol).mean() > 0.95 and (d[:60000] <= tol).mean() < 0.02


def test_a_wide_grey_gives_one_colour_not_its_tails():
    # One grey spread by shading (σ 4 L*): what lies beyond its own extent is the same mode's
    # tail, not a second colour.
    pixels = _lab8((45.0, 0.0, 0.0), 100000, 4.0, 13)
    assert len(achromatic_colors(pixels, 20.0, 100)) == 1


@pytest.fixture(scope="module")
def plain_scenes(tmp_path_factory):
    base = tmp_path_factory.getbasetemp()
    return {name: simulated_scene(name, base) for name in PLAIN_SCENES}


def _iou(a, b):
    return (a & b).sum() / (a | b).sum()


def _chosen_automatically(folder):
    """The perceiver after segmenting the scene's first frame without --color (mask IoU ≥ 0.95)."""
    frame, truth = first_frame(folder)
    perceiver = Perceiver()
    assert _iou(perceiver.segment(frame), truth) >= 0.95
    return perceiver


@pytest.mark.parametrize("name", sorted(PLAIN_SCENES))
def test_plain_scenes_are_chosen_with_a_fitted_test(plain_scenes, name):
    # The plain test cannot do it: without chroma there is no candidate, and the dim cloth's
    # mask floods the table.
    perceiver = _chosen_automatically(plain_scenes[name])
    chosen = perceiver.choice.chosen
    assert chosen.object_like and not perceiver.choice.problem
    assert chosen.tolerance is not None and chosen.tolerance <= 30.0
    # The perceiver segments every later frame with the fitted test.
    assert perceiver.seg_opts.tolerance == chosen.tolerance
    assert perceiver.seg_opts.lightness_weight == chosen.lightness_weight


@pytest.fixture(scope="module")
def near_scenes(tmp_path_factory):
    base = tmp_path_factory.getbasetemp()
    return {name: simulated_scene(name, base) for name in NEAR_SCENES}


@pytest.mark.parametrize("name", sorted(NEAR_SCENES))
def test_an_object_close_to_the_table_s_colour_is_chosen(near_scenes, name):
    # Inside the table's plain test: before, two of these were refused and in three a small
    # box or cylinder was chosen instead.
    choice = _chosen_automatically(near_scenes[name]).choice
    assert choice.source == "auto" and not choice.problem and not choice.doubt
    assert choice.chosen.tolerance is not None and choice.chosen.tolerance < 30.0
    assert any(c.background for c in choice.candidates)  # the table, still listed as such


@pytest.mark.slow
def test_map_of_an_olive_sheet_on_green_felt_without_color(near_scenes, tmp_path):
    folder = near_scenes["olive-on-green"]
    r = CliRunner().invoke(cli, ["map", str(folder / "recording.mcap"), "--groundtruth",
                                 str(folder / "groundtruth.npz"), "-o", str(tmp_path), "-q"])  # fmt: skip
    assert r.exit_code == 0, r.output
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["frames"]["mapped"] == SCENE_FRAMES
    assert summary["groundtruth"]["map_error_mean"] < 0.06  # the box gave 0.32


def test_a_given_white_is_fitted_instead_of_refused(plain_scenes):
    frame, truth = first_frame(plain_scenes["white-on-dark"])
    perceiver = Perceiver(SegmentOptions(color_lab=parse_color("#e6e6e0")))
    mask = perceiver.segment(frame)
    assert _iou(mask, truth) >= 0.95
    assert perceiver.choice.source == "--color" and perceiver.seg_opts.lightness_weight == 1.0


def test_a_given_table_colour_is_still_refused(plain_scenes):
    frame, _ = first_frame(plain_scenes["white-on-dark"])
    perceiver = Perceiver(SegmentOptions(color_lab=parse_color("#3a3a3c")))
    with pytest.raises(ObjectChoiceError, match=r"the --color mask looks like background"):
        perceiver.segment(frame)


@pytest.mark.slow
def test_map_of_a_white_sheet_without_color(plain_scenes, tmp_path):
    folder = plain_scenes["white-on-dark"]
    out = tmp_path / "auto"
    r = CliRunner().invoke(cli, ["map", str(folder / "recording.mcap"), "--groundtruth",
                                 str(folder / "groundtruth.npz"), "-o", str(out), "-q"])  # fmt: skip
    assert r.exit_code == 0, r.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"]["mapped"] == SCENE_FRAMES
    assert summary["groundtruth"]["map_error_mean"] < 0.06
    seg = summary["inputs"]["source"]["segmentation"]
    assert seg["lightness_weight"] == 1.0 and seg["choice"]["chosen"]["tolerance"] == 30.0


def test_a_given_colour_that_matches_nothing_is_refused(plain_scenes):
    # The cloth's nominal colour: under the scene's dim light no pixel is within ΔE 30 of it.
    frame, _ = first_frame(plain_scenes["dim-yellow"])
    given = SegmentOptions(color_lab=parse_color("#d2be28"))
    with pytest.raises(ObjectChoiceError, match=r"the --color matches no pixel with depth; .*#"):
        Perceiver(given).segment(frame)
    assert not Perceiver(given, force=True).segment(frame).any()  # --force goes on
