"""The per-frame run checks (no ground truth): their summaries and warning lines."""

from __future__ import annotations

from tcmap_cli.pipeline.checks import (
    HIDDEN_FRAMES,
    HIGH_HIDDEN,
    LARGE_SURFACE,
    HiddenShareCheck,
    SurfaceAreaCheck,
)
from tcmap_cli.pipeline.metrics import run_warnings


def test_a_surface_larger_than_the_target_is_named_with_its_frames():
    check = SurfaceAreaCheck()
    for k, ratio in enumerate([0.93, 1.042, 1.05, 0.97]):
        check.add(k + 10, ratio)
    assert check.summary() == {
        "threshold": LARGE_SURFACE,
        "max": 1.05,
        "flagged_frames": [11, 12],
        "flagged_count": 2,
        "per_frame": [0.93, 1.042, 1.05, 0.97],
    }
    line = check.warning()
    assert line.startswith(
        "in 2 mapped frame(s) (11, 12) the retrieved surface is larger than the whole target "
        "(1.05× its area in frame 12), while it holds only the object's visible side"
    )
    assert run_warnings({}, None, [], surface=check) == [line]
    small = SurfaceAreaCheck()
    small.add(0, 0.97)  # the largest of the correct runs
    assert small.warning() == "" and run_warnings({}, None, [], surface=small) == []
    assert SurfaceAreaCheck().summary()["max"] is None


def test_most_points_hidden_for_several_frames_is_said():
    check = HiddenShareCheck()
    shares = [0.0, 0.35, 0.45, 0.2, 0.5, 0.53]  # a sheet under a plate reaches 0.35
    for k, share in enumerate(shares):
        check.add(k, share)
    s = check.summary()
    assert s["flagged_frames"] == [2, 4, 5] and s["min_frames"] == HIDDEN_FRAMES == 3
    assert s["threshold"] == HIGH_HIDDEN and s["per_frame"] == shares
    assert run_warnings({}, None, [], hidden=check) == [
        "in 3 mapped frame(s) (2, 4, 5) more than 40 % of the tracked points were out of view "
        "(up to 53 %, frame 5): their positions and maps there are estimates carried from the "
        "frames before, not measured (`visible` is False on those rows of maps.npz), and drift "
        "as the hidden part deforms: check those frames before relying on the hidden points"
    ]
    # Fewer frames (a passing occluder) say nothing.
    brief = HiddenShareCheck()
    for k, share in enumerate([0.1, 0.6, 0.7, 0.1]):
        brief.add(k, share)
    assert brief.summary()["flagged_count"] == 2 and brief.warning() == ""
