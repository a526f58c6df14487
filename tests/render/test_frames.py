"""Rendered frames: each point is drawn in its matched target vertex's colour (pixel tests)."""

from __future__ import annotations

import numpy as np
import pytest

from tcmap_cli.errors import InputError
from tcmap_cli.render import FrameRenderer, load_output, parse_size, target_palette
from tcmap_cli.render.colors import HIDDEN_RGB, position_palette
from tests.render.conftest import PI_NTC, PI_TC, points_at, tiny_target, write_map_folder

SIZE = (640, 360)


def _at(img: np.ndarray, px: np.ndarray) -> np.ndarray:
    """(n, 3) int: the pixels at (column, row) positions."""
    c, r = np.round(px).astype(int).T
    return img[r, c].astype(int)


def test_palette_is_normalised_target_coordinates():
    y = tiny_target().vertices
    pal = target_palette(y)
    assert pal.dtype == np.uint8 and pal.shape == (12, 3)
    # corner 0 is (x min, y min, z flat) -> (40, 40, mid); corner 11 (x max, y max) -> (255, 255, mid)
    assert pal[0].tolist() == [40, 40, 147] and pal[11].tolist() == [255, 255, 147]
    clipped = position_palette(np.array([[9.0, -9.0, 0.0]]), np.zeros(3), np.ones(3))
    assert clipped.tolist() == [[255, 40, 40]]


def test_points_drawn_in_their_target_colour(map_folder):
    data = load_output(map_folder)
    assert data.kind == "map" and data.index.tolist() == [0, 1, 3, 4, 5]
    r = FrameRenderer(data, SIZE)
    img = r.render(2)  # frame k = 3
    assert img.shape == (360, 640, 3) and img.dtype == np.uint8
    expect = target_palette(tiny_target().vertices)[PI_TC].astype(int)
    got = _at(img, r.pixel_of(0, points_at(3)))
    np.testing.assert_allclose(got, expect, atol=3)
    # and only there: the panel's centre, far from every point, has none of their colours
    far = _at(img, r.pixel_of(0, np.array([[0.0, 0.0, 0.5]])))[0]
    assert np.abs(far - expect).max(axis=1).min() > 40


def test_target_panel_in_the_same_colours(map_folder):
    data = load_output(map_folder)
    r = FrameRenderer(data, SIZE)
    img = r.render(0)
    t = tiny_target()
    pal = target_palette(t.vertices).astype(float)
    centroids = t.vertices[t.faces].mean(axis=1)
    got = _at(img, r.pixel_of("target", centroids))
    np.testing.assert_allclose(got, pal[t.faces].mean(axis=1), atol=4)


def test_compare_side_by_side_ntc_colours(compare_folder):
    data = load_output(compare_folder)
    assert data.kind == "compare" and [s.name for s in data.sequences] == ["TC", "NTC"]
    r = FrameRenderer(data, SIZE)
    img = r.render(1)
    pal = target_palette(tiny_target().vertices).astype(int)
    np.testing.assert_allclose(_at(img, r.pixel_of(0, points_at(1))), pal[PI_TC], atol=3)
    np.testing.assert_allclose(_at(img, r.pixel_of(1, points_at(1))), pal[PI_NTC], atol=3)


@pytest.mark.parametrize("with_flag", [False, True])
def test_hidden_points_drawn_as_grey_rings(tmp_path, with_flag):
    vis = np.ones((5, 4), dtype=bool)
    vis[:, 1] = False  # point 1 is never visible
    folder = write_map_folder(tmp_path / "m", visible=vis if with_flag else None)
    data = load_output(folder)
    assert data.sequences[0].visible.all() != with_flag
    r = FrameRenderer(data, SIZE)
    img = r.render(0)
    pal = target_palette(tiny_target().vertices).astype(int)[PI_TC]
    px = r.pixel_of(0, points_at(0))
    centre = _at(img, px)
    for m in (0, 2, 3):  # visible: filled with their colour
        np.testing.assert_allclose(centre[m], pal[m], atol=3)
    if not with_flag:
        np.testing.assert_allclose(centre[1], pal[1], atol=3)
        return
    assert np.abs(centre[1] - pal[1]).max() > 40  # hollow: not filled with the map colour
    c, rr = np.round(px[1]).astype(int)
    rad = int(np.ceil(r.marker_px / 2)) + 1
    window = img[rr - rad : rr + rad + 1, c - rad : c + rad + 1].reshape(-1, 3).astype(int)
    grey = np.array(HIDDEN_RGB) * 255
    assert np.abs(window - grey).max(axis=1).min() < 25  # a grey ring around it


def test_visible_of_wrong_shape_is_an_input_error(tmp_path):
    folder = write_map_folder(tmp_path / "m", visible=np.ones((5, 3), dtype=bool))
    with pytest.raises(
        InputError, match=r"maps.npz: visible has shape \(5, 3\), expected \(5, 4\)"
    ):
        load_output(folder)


def test_control_run_frames(tmp_path):
    from tests.render.conftest import write_control_folder

    data = load_output(write_control_folder(tmp_path / "run"))
    assert data.kind == "control" and data.index.tolist() == [0, 1, 2, 3, 4]
    r = FrameRenderer(data, SIZE)
    img = r.render(4)
    seq = data.sequences[0]
    np.testing.assert_allclose(_at(img, r.pixel_of(0, seq.points[4])), seq.colors[4], atol=3)
    # four distinct matched positions -> four distinct colours
    assert len({tuple(c) for c in seq.colors[4]}) == 4


@pytest.mark.parametrize(
    ("text", "match"),
    [("13x4", "both even"), ("1280", "WIDTHxHEIGHT"), ("641x480", "both even"), ("axb", "WIDTHx")],
)
def test_parse_size_errors(text, match):
    with pytest.raises(InputError, match=match):
        parse_size(text)


def test_parse_size():
    assert parse_size("1280x720") == (1280, 720)
    assert parse_size("640X480") == (640, 480)


def test_trace_breaks_at_skipped_frames(map_folder):
    r = FrameRenderer(load_output(map_folder), SIZE)  # frames 0, 1, 3, 4, 5 (2 skipped)
    x, y, end = r.traces[0]
    assert np.isnan(x[2]) and np.isnan(y[2])
    np.testing.assert_array_equal(x[~np.isnan(x)], [0, 1, 3, 4, 5])
    assert end.tolist() == [1, 2, 4, 5, 6]  # row 2 (k = 3) draws up to and including k = 3


def test_control_exploration_span_from_iterations_jsonl(tmp_path):
    import json

    from tests.render.conftest import write_control_folder

    run = write_control_folder(tmp_path / "run")
    assert load_output(run).explore is None  # no iterations.jsonl: nothing shaded
    phases = ["explore", "explore", "control", "control"]
    lines = [json.dumps({"k": k, "phase": p, "error_norm": 0.1}) for k, p in enumerate(phases)]
    (run / "iterations.jsonl").write_text("\n".join(lines) + "\n{cut mid-wri")
    data = load_output(run)
    assert data.explore == (0, 2)  # observations 0..2 precede the first control move
    r = FrameRenderer(data, SIZE)
    (span,) = [p for p in r.trace_ax.patches if p.get_label() == "exploration"]
    assert span.get_x() == 0 and span.get_width() == 2


def test_no_mapped_frames(tmp_path):
    from tcmap_cli.io.export import FrameRow, MapExport, write_json
    from tcmap_cli.render import render_output

    exp = MapExport(tmp_path / "m", tiny_target(), flush_every_s=1e9)
    exp.add(FrameRow(0, 1.0, "skipped", "empty mask"))
    exp.close()
    write_json(tmp_path / "m" / "summary.json", {"method": "tc"})
    with pytest.raises(InputError, match="m: no mapped frames to render"):
        render_output(tmp_path / "m")
