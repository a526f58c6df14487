"""The choice's look at later frames: which candidate moved, on synthetic and simulated frames."""

from __future__ import annotations

import numpy as np
import pytest

from tcmap_cli.io import open_recording
from tcmap_cli.io.frames import CameraIntrinsics, RgbdFrame
from tcmap_cli.perception import SegmentOptions, choose_object, parse_color
from tcmap_cli.perception.motion import (
    MOVING,
    SAMPLE_S,
    SAMPLES,
    STILL,
    LaterFrame,
    later_frames,
    later_stamps,
    motion_share,
)
from tests.perception.scenes import MOTION_SCENES, first_frame, simulated_scene

RED = (200, 40, 60)
GREY = (150, 150, 150)


def _frame(boxes, index=0, stamp=0.0):
    """A 120×160 frame of a grey table at 0.6 m with (colour, rows, cols, depth) boxes on it."""
    color = np.full((120, 160, 3), GREY, dtype=np.uint8)
    depth = np.full((120, 160), 0.6, dtype=np.float32)
    for rgb, rows, cols, z in boxes:
        color[rows, cols] = rgb
        depth[rows, cols] = z
    k = CameraIntrinsics(150.0, 150.0, 80.0, 60.0, 160, 120)
    return RgbdFrame(index, stamp, color, depth, k, "cam")


def _share(first, *later):
    opts = SegmentOptions(color_lab=parse_color("#c8283c"))
    first_lab = LaterFrame(first)
    return motion_share(first, first_lab.lab8, [LaterFrame(f) for f in later],
                        opts.color_lab, opts)  # fmt: skip


BOX = (RED, slice(40, 70), slice(50, 80), 0.55)


def test_a_box_that_stays_put_has_no_motion():
    assert _share(_frame([BOX]), _frame([BOX], 1, 0.3)) == 0.0


def test_a_box_that_slides_moved():
    slid = (RED, slice(40, 70), slice(62, 92), 0.55)
    assert _share(_frame([BOX]), _frame([slid], 1, 0.3)) >= MOVING


def test_a_box_that_rises_in_place_moved_by_its_depth():
    raised = (RED, slice(40, 70), slice(50, 80), 0.50)
    assert _share(_frame([BOX]), _frame([raised], 1, 0.3)) >= MOVING


def test_a_box_hidden_by_something_passing_in_front_stood_still():
    cloth = (GREY, slice(30, 70), slice(30, 70), 0.45)  # nearer than the box, over half of it
    assert _share(_frame([BOX]), _frame([BOX, cloth], 1, 0.3)) < STILL
    # ... and when it comes out from behind it again
    assert _share(_frame([BOX, cloth]), _frame([BOX], 1, 0.3)) < STILL


def test_a_colour_that_matches_nothing_has_no_motion():
    assert _share(_frame([]), _frame([], 1, 0.3)) == 0.0


def test_later_stamps_spread_their_samples_over_the_whole_recording():
    wanted = later_stamps(10.0, 60.0)  # a minute at 30 frames a second
    stamps = 10.0 + np.arange(1, 1801) / 30.0
    taken = [t for t in stamps if wanted(t)]
    steps = 10.0 + 5.0 * np.arange(1, SAMPLES + 1)
    assert len(taken) == SAMPLES
    assert all(t >= s and t - s < 1 / 30.0 for t, s in zip(taken, steps, strict=True))


def test_a_short_recording_is_sampled_every_quarter_second():
    wanted = later_stamps(0.0, 0.9)
    taken = [t for t in np.arange(1, 28) / 30.0 if wanted(t)]
    assert np.allclose(taken, [8 / 30, 15 / 30, 23 / 30])  # the first at or past 0.25, 0.5, 0.75
    assert SAMPLE_S == 0.25


def test_later_stamps_skip_sample_times_a_gap_in_the_recording_jumped_over():
    wanted = later_stamps(0.0, 3.0)
    # 0.9 stands for 0.25, 0.5 and 0.75; 1.2 is before the next time, 1.25; 5.0 is past 3.0
    # but the first frame at or past 1.25
    assert [t for t in (0.1, 0.9, 1.0, 1.2, 5.0) if wanted(t)] == [0.9, 1.0, 5.0]


@pytest.fixture(scope="module")
def motion_dirs(tmp_path_factory):
    base = tmp_path_factory.getbasetemp()
    return {name: simulated_scene(name, base) for name in MOTION_SCENES}


def test_a_recording_decodes_only_the_frames_asked_for(motion_dirs):
    with open_recording(motion_dirs["grey-cloth-red-box"] / "recording.mcap") as rec:
        every = list(rec.frames())
        some = list(rec.frames(wanted=lambda t: every[2].stamp <= t <= every[4].stamp))
        first = next(iter(rec.frames()))
        later = later_frames(rec, first)
    assert [f.index for f in some] == [2, 3, 4]  # indices as in a full pass
    np.testing.assert_array_equal(some[0].depth, every[2].depth)
    assert [f.index for f in later] == [3, 5]  # 10 frames a second: 0.3 s and 0.5 s


def test_a_recording_that_cannot_be_read_again_gives_no_later_frames(motion_dirs, tmp_path):
    copy = tmp_path / "recording.mcap"
    copy.write_bytes((motion_dirs["grey-cloth-red-box"] / "recording.mcap").read_bytes())
    with open_recording(copy) as rec:
        first = next(iter(rec.frames()))
        copy.unlink()  # the open reader keeps its file; a second one cannot open it
        assert later_frames(rec, first) == []
        choice = choose_object(first, SegmentOptions(), [])
    assert choice.still is None and choice.looked_s == 0.0  # the first frame's choice, as before


def _choices(folder):
    frame, truth = first_frame(folder)
    with open_recording(folder / "recording.mcap") as rec:
        later = later_frames(rec, frame)
    return (
        choose_object(frame, SegmentOptions()),
        choose_object(frame, SegmentOptions(), later),
        truth,
    )


@pytest.mark.parametrize(
    "name",
    [
        "grey-cloth-red-box",
        "dark-sheet-yellow-cylinder",
        "brown-cloth-dark-felt",  # no candidate holds its colour: the moving surface's is taken
        "small-sheet-big-box-moving",
    ],
)
def test_the_candidate_that_moves_is_chosen_over_one_that_stands_still(motion_dirs, name):
    first_only, choice, truth = _choices(motion_dirs[name])
    want = truth[::2, ::2]
    assert (first_only.chosen.mask & want).sum() < 0.1 * first_only.chosen.mask.sum()  # before
    mask = choice.chosen.mask
    assert (mask & want).sum() >= 0.95 * mask.sum() and (mask & want).sum() >= 0.8 * want.sum()
    assert choice.chosen.motion >= MOVING
    assert choice.still is not None and choice.still.color_hex == first_only.chosen.color_hex
    assert choice.still.motion < STILL
    assert choice.doubt.startswith("the object was chosen by its motion: the most object-like")
    assert f"pass --color '{choice.still.color_hex}'" in choice.doubt
    d = choice.as_dict()
    assert d["chosen_by_motion"] is True and d["looked_s"] == pytest.approx(0.5)
    assert d["candidates"][0]["color_hex"] == choice.chosen.color_hex


def test_when_nothing_moves_the_first_frame_choice_stands(motion_dirs):
    first_only, choice, _ = _choices(motion_dirs["grey-cloth-red-box-still"])
    assert choice.chosen.color_hex == first_only.chosen.color_hex
    assert choice.still is None and choice.chosen.motion < STILL
    assert choice.as_dict()["chosen_by_motion"] is False


def test_a_coloured_object_that_moves_is_kept_without_looking_further(motion_dirs):
    # The grey cloth scene with its colours swapped round would need a new scene; the sliding
    # sheet beside its big box is the same question once the sheet is chosen with --color.
    frame, _ = first_frame(motion_dirs["small-sheet-big-box-moving"])
    with open_recording(motion_dirs["small-sheet-big-box-moving"] / "recording.mcap") as rec:
        later = later_frames(rec, frame)
    given = SegmentOptions(color_lab=parse_color("#e6641e"))
    choice = choose_object(frame, given, later)  # a given colour is checked, never replaced
    assert choice.source == "--color" and choice.still is None and choice.chosen.motion is None
