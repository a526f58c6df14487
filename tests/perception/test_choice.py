"""Object choice on scenes it was not tuned on: saturated tables, distractors, shading, real rooms."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

from tcmap_cli.errors import FrameSkipped, ObjectChoiceError, PerceptionError
from tcmap_cli.io.frames import CameraIntrinsics, RgbdFrame
from tcmap_cli.perception import Perceiver, SegmentOptions, choose_object, parse_color
from tests.perception.scenes import (
    CLOSE_SCENES,
    SCENES,
    SIZE_SCENES,
    first_frame,
    simulated_scene,
)

TABLES = {"#456d50", "#a57346", "#3c7850"}


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    base = tmp_path_factory.getbasetemp()
    return {name: first_frame(simulated_scene(name, base)) for name in SCENES}


def _iou(a, b):
    return (a & b).sum() / (a | b).sum()


def _chroma(rgb):
    lab = cv2.cvtColor(np.uint8([[rgb]]), cv2.COLOR_RGB2Lab).astype(float)[0, 0]
    return float(np.hypot(lab[1] - 128, lab[2] - 128))


def test_scenes_are_hard_saturated_tables_covering_the_view(scenes):
    for name, (frame, truth) in scenes.items():
        table = ~truth & np.isfinite(frame.depth)
        assert table.sum() >= 4 * truth.sum(), name
        hexes = SCENES[name]["table"]["color"]
        rgb = [int(hexes[i : i + 2], 16) for i in (1, 3, 5)]
        assert _chroma(rgb) >= 20, name
        # As rendered (shaded), most table pixels still pass the chroma threshold.
        lab = cv2.cvtColor(frame.color, cv2.COLOR_RGB2Lab).astype(float)
        chroma = np.hypot(lab[..., 1] - 128, lab[..., 2] - 128)
        assert np.median(chroma[table]) >= 16, name
    kinds = {n: SCENES[n] for n in SCENES}
    assert sum("distractors" in s for s in kinds.values()) >= 2
    assert {"#456d50", "#a57346"} <= {s["table"]["color"] for s in kinds.values()}


@pytest.mark.parametrize("name", sorted(SCENES))
def test_automatic_choice_finds_the_object(scenes, name):
    frame, truth = scenes[name]
    perceiver = Perceiver()
    mask = perceiver.segment(frame)
    assert _iou(mask, truth) >= 0.9
    choice = perceiver.choice
    assert choice.source == "auto" and not choice.problem
    assert choice.chosen.object_like and not choice.chosen.background
    # The table is listed, flagged as background, and never chosen.
    table = [c for c in choice.candidates if c.share > 0.5]
    assert all(c.background for c in table)
    assert choice.chosen.share < 0.2


def test_a_flat_sheet_beats_a_smaller_box_standing_behind_it_and_the_doubt_is_said(
    tmp_path_factory, scenes
):
    frame, truth = first_frame(
        simulated_scene("wood-sheet-big-box", tmp_path_factory.getbasetemp())
    )
    perceiver = Perceiver()
    assert _iou(perceiver.segment(frame), truth) >= 0.9  # the sheet, not the box (IoU 0)
    choice = perceiver.choice
    box = [c for c in choice.candidates if c.object_like and c is not choice.chosen]
    assert box and box[0].on_plane < 0.5 < choice.chosen.on_plane
    # The two differ by size only: the choice says so and names the box's colour.
    assert choice.doubt.startswith("the object choice is uncertain: " + box[0].color_hex)
    assert f"--color '{box[0].color_hex}'" in choice.doubt
    assert choice.as_dict()["doubt"] == choice.doubt
    # A distractor well smaller than the object raises no doubt, nor one of its colour.
    for name, (f, _) in scenes.items():
        choice = Perceiver().choose(f)
        assert choice.doubt == "" and choice.regions == (), name
    assert SIZE_SCENES  # the scene above


def test_two_regions_of_the_chosen_colour_are_a_doubt(tmp_path_factory):
    frame, _ = first_frame(
        simulated_scene("wood-sheet-same-colour-box", tmp_path_factory.getbasetemp())
    )
    choice = Perceiver().choose(frame)
    big, second = choice.regions
    assert second >= 0.9 * big  # the box and the sheet, nearly equal in the image
    assert choice.doubt.startswith(
        f"the object choice is uncertain: the colour {choice.chosen.color_hex} matches two "
        "separate regions of similar size"
    )
    assert choice.as_dict()["regions"] == [round(big, 4), round(second, 4)]
    assert not choice.cut  # the table between them lies behind both


@pytest.fixture(scope="module")
def close_scenes(tmp_path_factory):
    base = tmp_path_factory.getbasetemp()
    return {name: first_frame(simulated_scene(name, base)) for name in CLOSE_SCENES}


@pytest.mark.parametrize("name", sorted(CLOSE_SCENES))
def test_close_views_choose_the_object_not_a_bar_or_a_box(close_scenes, name):
    # Before: a box (the sheet a plane's half and over 40 % of the pixels), the grey bar (the
    # beam's plain test took it in), and the bar or the sheet depending on RANSAC's run.
    frame, truth = close_scenes[name]
    choice = choose_object(frame, SegmentOptions())
    mask, want = choice.chosen.mask, truth[::2, ::2]
    assert (mask & want).sum() >= 0.97 * mask.sum()  # nothing but the object
    assert (mask & want).sum() >= 0.5 * want.sum()  # the larger part when a bar cuts it
    if name != "lifted-sheet-close":  # the bar's cut is said
        assert choice.cut and choice.doubt.startswith("the object looks cut in two by something")
        assert choice.as_dict()["cut"] is True
    else:
        assert not choice.cut


def test_off_centre_object_touches_an_image_border_and_is_still_chosen(scenes):
    frame, truth = scenes["wood-offcentre"]
    cols = np.flatnonzero(truth.any(axis=0))
    assert cols[0] <= 2  # the sheet runs out of the image on the left
    assert Perceiver().choose(frame).chosen.borders >= 1


def test_given_table_colour_is_refused_with_the_candidates_and_force_goes_on(scenes):
    frame, _ = scenes["green-sheet"]
    table = SegmentOptions(color_lab=parse_color(SCENES["green-sheet"]["table"]["color"]))
    with pytest.raises(ObjectChoiceError, match="where: frame 0: the --color mask looks like") as e:
        Perceiver(table, where="where").segment(frame)
    msg = str(e.value)
    assert "covers 9" in msg and "touches 4 image borders" in msg and "lies on the dominant" in msg
    auto = choose_object(frame, SegmentOptions()).chosen
    assert f"candidates for --color: {auto.color_hex}" in msg and "--force" in msg
    forced = Perceiver(table, force=True)
    assert forced.segment(frame).mean() > 0.5  # it goes on with the table, as told
    assert forced.describe()["forced"] is True
    assert forced.describe()["choice"]["chosen"]["background"]


def test_colour_is_chosen_once_and_kept(scenes):
    frame, truth = scenes["green-beam-distractor"]
    perceiver = Perceiver()
    first = perceiver.perceive(frame)
    assert "choose" in first.timings_ms
    # Later frames where the object is hidden and only the distractor box is saturated: the
    # colour stays the beam's (the box is not picked up instead).
    hidden = frame.color.copy()
    hidden[truth] = (70, 110, 80)
    later = replace(frame, index=1, color=hidden)
    with pytest.raises(FrameSkipped, match="no pixel matches the object colour #"):
        perceiver.perceive(later)
    assert perceiver.color_lab == first.color_lab
    assert "choose" not in perceiver.perceive(frame).timings_ms


def _frame(color, depth_m, k):
    return RgbdFrame(0, 0.0, np.ascontiguousarray(color), depth_m.astype(np.float32), k, "cam")


def _real_frames(realdata_dir):
    """The TUM, NYU and SUN frames (rooms, desks, corridors; no manipulated object)."""
    d = realdata_dir / "open3d_other_formats"
    rgb = lambda p: cv2.imread(str(d / p))[..., ::-1]  # noqa: E731
    raw = lambda p: cv2.imread(str(d / p), cv2.IMREAD_UNCHANGED)  # noqa: E731
    kinect = CameraIntrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
    tum = raw("TUM_depth.png") / 5000.0
    disp = raw("NYU_disparity.png").astype(np.float64)
    nyu = np.where(disp < 2047, 351.3 / (1092.5 - disp), np.nan)
    v = raw("SUN_depth.png").astype(np.uint16)
    sun = ((v >> 3) | (v << 13)) / 1000.0
    return {
        "TUM": _frame(rgb("TUM_color.png"), np.where(tum > 0, tum, np.nan), kinect),
        "NYU": _frame(rgb("NYU_color.png"), nyu, kinect),
        "SUN": _frame(rgb("SUN_color.jpg"), np.where(sun > 0, sun, np.nan), kinect),
    }


def test_real_rooms_give_a_compact_object_or_say_nothing_is_visible(realdata_dir):
    from tcmap_cli.io import open_recording

    frames = _real_frames(realdata_dir)
    for name in ("tum_fr1_slambook2_ch7.mcap", "slambook2_ch5_compressed.mcap",
                 "kinect_pairs_foxglove.mcap"):  # fmt: skip
        with open_recording(realdata_dir / name) as rec:
            frames[name] = next(iter(rec.frames()))
    outcome = {}
    for name, frame in frames.items():
        choice = choose_object(frame, SegmentOptions())
        floorish = [c for c in choice.candidates if c.background]
        assert floorish, name  # the floor/walls/desk are seen and flagged
        if choice.chosen is None:
            with pytest.raises(ObjectChoiceError, match="nothing object-like is visible"):
                Perceiver().segment(frame)
            outcome[name] = None
        else:
            c = choice.chosen
            # A compact thing (the globe, a red box), not a support surface.
            assert c.share < 0.1 and c.solidity >= 0.65 and c.borders <= 1, name
            assert c.on_plane < 0.5 and not c.background, name
            outcome[name] = c.color_hex
    assert sum(v is None for v in outcome.values()) >= 3  # most say nothing is there


def test_depth_problems_are_named_as_such(scenes):
    frame, _ = scenes["green-sheet"]
    dry = replace(frame, depth=np.full_like(frame.depth, np.nan))
    with pytest.raises(PerceptionError, match=r"frame 0: no valid depth \(every depth pixel is"):
        choose_object(dry, SegmentOptions())
    far = SegmentOptions(depth_range=(2.0, 3.0))
    with pytest.raises(PerceptionError, match=r"no depth inside --depth-range 2,3 m \(the depth"):
        choose_object(frame, far)
    # The Perceiver skips such a frame (the reason is the depth problem) and chooses later.
    perceiver = Perceiver()
    with pytest.raises(FrameSkipped, match=r"^no valid depth"):
        perceiver.segment(dry)
    assert perceiver.choice is None and perceiver.segment(frame).any()
