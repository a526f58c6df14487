"""The choice's look at later frames: which candidate moved, on synthetic and simulated frames."""

from __future__ import annotations

import numpy as np
import pytest

from tcmap_cli.io import open_recording
from tcmap_cli.io.frames import CameraIntrinsics, RgbdFrame
from tcmap_cli.perception import Perceiver, SegmentOptions, choose_object, parse_color
from tcmap_cli.perception.motion import (
    MOVING,
    SAMPLE_S,
    SAMPLES,
    STILL,
    LaterFrame,
    later_frames,
    motion_share,
    sample_times,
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
    first_lab = LaterFrame.of(first)
    return motion_share(first, first_lab.lab8, [LaterFrame.of(f) for f in later],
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


def test_a_box_whose_edge_flickers_stood_still():
    ring = _frame([BOX, (GREY, slice(40, 70), slice(50, 51), 0.55)], 1, 0.3)  # its left column
    ring.color[69, 50:80] = GREY  # and its bottom row went to the table's colour
    grown = _frame([(RED, slice(39, 71), slice(49, 81), 0.55)], 1, 0.3)  # a pixel more all round
    assert _share(_frame([BOX]), ring) == 0.0
    assert _share(_frame([BOX]), grown) == 0.0


def test_a_larger_region_of_the_colour_elsewhere_does_not_move_the_box():
    other = (RED, slice(80, 118), slice(100, 158), 0.5)  # bigger than the box, far from it
    assert _share(_frame([BOX]), _frame([BOX, other], 1, 0.3)) == 0.0


def test_a_colour_that_matches_nothing_has_no_motion():
    assert _share(_frame([]), _frame([], 1, 0.3)) == 0.0


def test_samples_spread_over_the_whole_recording():
    start = 10 * 10**9
    times = sample_times(start, start + 60 * 10**9)  # a minute
    assert len(times) == SAMPLES
    assert np.allclose(np.diff([start, *times]), 5e9)  # 60 s / 12


def test_a_short_recording_is_sampled_every_quarter_second():
    assert sample_times(0, 900_000_000) == [250_000_000, 500_000_000, 750_000_000]
    assert sample_times(0, 100_000_000) == []  # nothing to look at after the first frame
    assert SAMPLE_S == 0.25


@pytest.fixture(scope="module")
def motion_dirs(tmp_path_factory):
    base = tmp_path_factory.getbasetemp()
    return {name: simulated_scene(name, base) for name in MOTION_SCENES}


def test_a_recording_reads_the_frames_logged_in_a_window(motion_dirs):
    with open_recording(motion_dirs["grey-cloth-red-box"] / "recording.mcap") as rec:
        every = list(rec.frames())
        start, _ = rec.log_span
        ms = 1_000_000  # 10 frames a second: 0.15–0.45 s holds frames 2, 3 and 4
        some = list(rec.frames(between=(start + 150 * ms, start + 450 * ms)))
        later = later_frames(rec, every[0])
    assert [f.stamp for f in some] == [f.stamp for f in every[2:5]]
    np.testing.assert_array_equal(some[0].depth, every[2].depth)
    # 0.25 s and 0.5 s in: the first frames logged after them, 0.3 s and 0.5 s
    assert [f.stamp - every[0].stamp for f in later] == pytest.approx([0.3, 0.5])


def test_a_recording_that_cannot_be_read_again_gives_no_later_frames(motion_dirs, tmp_path):
    copy = tmp_path / "recording.mcap"
    copy.write_bytes((motion_dirs["grey-cloth-red-box"] / "recording.mcap").read_bytes())
    with open_recording(copy) as rec:
        first = next(iter(rec.frames()))
        copy.unlink()  # the open reader keeps its file; a second one cannot open it
        assert later_frames(rec, first) == []
        perceiver = Perceiver(later=lambda f: later_frames(rec, f))
        mask = perceiver.segment(first)  # the first frame's choice, as without later frames
    _, truth = first_frame(motion_dirs["grey-cloth-red-box"])
    assert perceiver.choice.still is None and perceiver.choice.looked_s == 0.0
    assert (mask & truth).sum() < 0.1 * mask.sum()  # the box, as colour and shape alone choose


def test_the_perceiver_asks_for_later_frames_only_when_it_chooses(motion_dirs):
    asked = []
    folder = motion_dirs["grey-cloth-red-box"]
    frame, truth = first_frame(folder)
    with open_recording(folder / "recording.mcap") as rec:
        auto = Perceiver(later=lambda f: asked.append(f.index) or later_frames(rec, f))
        mask = auto.segment(frame)
        auto.segment(frame)  # chosen once: not asked again
        given = Perceiver(SegmentOptions(color_lab=parse_color("#9a9a96")),
                          later=lambda f: asked.append(-1) or [])  # fmt: skip
        given.segment(frame)
    assert asked == [0]
    assert (mask & truth).sum() >= 0.95 * mask.sum() and auto.choice.still is not None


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


def test_a_first_choice_that_moves_stays_chosen(motion_dirs):
    first_only, choice, truth = _choices(motion_dirs["beam-beside-box-moving"])
    assert choice.chosen.color_hex == first_only.chosen.color_hex  # the red beam, not the box
    assert (choice.chosen.mask & truth[::2, ::2]).sum() >= 0.95 * choice.chosen.mask.sum()
    assert choice.chosen.motion >= STILL and choice.still is None
    assert choice.candidates[1].motion is None  # nothing else needed looking at
    assert not choice.doubt.startswith("the object was chosen by its motion")


def test_a_given_colour_is_checked_never_replaced_by_motion(motion_dirs):
    frame, _ = first_frame(motion_dirs["small-sheet-big-box-moving"])
    with open_recording(motion_dirs["small-sheet-big-box-moving"] / "recording.mcap") as rec:
        later = later_frames(rec, frame)
    box = SegmentOptions(color_lab=parse_color("#2050c0"))  # the static box, given
    choice = choose_object(frame, box, later)
    assert choice.source == "--color" and choice.still is None and choice.chosen.motion is None


def _cand(hex_, share, score):
    from tcmap_cli.perception import Candidate

    lab = (50.0, 0.0, 0.0)
    return Candidate(lab, hex_, 1000, share, 0, 0.0, 0.0, 0.9, score, ())


def test_a_choice_by_motion_still_says_the_object_is_cut_in_two():
    from tcmap_cli.perception import ObjectChoice

    grey, box = _cand("#8c8d89", 0.16, 400.0), _cand("#b62537", 0.01, 900.0)
    choice = ObjectChoice("auto", grey, (grey, box), 1, 0, (0.10, 0.04), True, box, 2.0)
    line = choice.doubt
    assert line.startswith("the object was chosen by its motion: the most object-like colour "
                           "#b62537 stood still over the 2.0 s after frame 0")  # fmt: skip
    assert "; and the object looks cut in two by something in front of it" in line
    assert "nearly as object-like" not in line  # the box outscores it: that is why it was first
    alone = ObjectChoice("auto", grey, (grey, box), 1, 0, (), False, box, 2.0)
    assert "; and" not in alone.doubt
