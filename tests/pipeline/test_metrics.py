"""Comparison metrics: jumps, total variation, rates."""

import numpy as np
import pytest

from tcmap_cli.pipeline.metrics import (
    CoverageCheck,
    MapStability,
    MotionCheck,
    RejectedFits,
    jump_mask,
    method_metrics,
    rate_stats,
    run_warnings,
    total_variation,
)


def test_jump_mask_threshold():
    y = np.array([[0.0, 0, 0], [0.05, 0, 0], [0.5, 0, 0]])
    pi = np.array([[0, 0], [1, 2], [1, 0]])
    jm = jump_mask(y, pi, scale=1.0)  # threshold 0.1 m
    assert jm.tolist() == [[False, True], [False, True]]
    assert jump_mask(y, pi[:1], 1.0).shape == (0, 2)


def test_total_variation_and_rates():
    assert total_variation(np.array([1.0, 3.0, 2.0])) == pytest.approx(3.0)
    assert total_variation(np.array([1.0])) == 0.0
    r = rate_stats(np.array([10.0, 20.0, 40.0, np.nan]))
    assert r["hz_median"] == pytest.approx(50.0)
    assert r["ms_median"] == pytest.approx(20.0)
    assert rate_stats(np.array([]))["hz_median"] is None


def test_method_metrics_block():
    y = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    pi = np.array([[0, 0], [0, 1], [0, 1]])
    m = method_metrics(y, pi, np.array([1.0, 2.0, 2.0]), np.array([10.0, 10.0, 10.0]), 1.0)
    assert m["map_jumps"] == 1
    assert m["map_jump_fraction"] == pytest.approx(0.25)
    assert m["frames_with_jumps"] == 1
    assert m["error_norm_total_variation_m"] == pytest.approx(1.0)
    assert m["hz_median"] == pytest.approx(100.0)


def test_jump_mask_in_blocks_equals_the_direct_formula():
    rng = np.random.default_rng(0)
    y = rng.normal(size=(50, 3))
    pi = rng.integers(0, 50, (1300, 40))  # K crosses two block boundaries
    direct = np.linalg.norm(y[pi[1:]] - y[pi[:-1]], axis=2) > 0.1 * 1.5
    np.testing.assert_array_equal(jump_mask(y, pi, 1.5), direct)


def test_map_stability_flags_frames_where_many_points_jump():
    y = np.column_stack([np.linspace(0.0, 1.0, 11), np.zeros(11), np.zeros(11)])  # 0.1 m apart
    st = MapStability(y, scale=1.0)  # a jump: > 0.1 m
    calm = np.arange(20) % 11
    st.add(0, calm)
    st.add(1, calm)
    moved = calm.copy()
    moved[:1] = (calm[:1] + 5) % 11  # 1 of 20 points jumps: 5 %, not above the threshold
    st.add(3, moved)  # (frame 2 was skipped: compared with frame 1)
    bad = moved.copy()
    bad[:4] = (moved[:4] + 3) % 11  # 4 of 20: 20 %
    st.add(4, bad)
    s = st.summary()
    assert s["unstable_frames"] == [4]
    assert s["max_frame_jump_fraction"] == pytest.approx(0.2)
    assert s["jump_fraction"] == pytest.approx(5 / 60)
    assert st.warning() == (
        "the map is unstable in 1 frame(s) (4): up to 20 % of the points' target images jumped "
        "more than 0.1 √(target area) at once (frame 4); the maps from frame 4 on are likely wrong"
    )


def test_a_stable_map_has_no_warning():
    st = MapStability(np.eye(3), scale=1.0)
    for k in range(5):
        st.add(k, np.array([0, 1, 2]))
    assert st.warning() == "" and st.summary()["unstable_frames"] == []
    assert MapStability(np.eye(3), 1.0).summary()["jump_fraction"] == 0.0


def test_a_run_ends_with_the_choice_doubt_the_instability_and_the_rejected_fits():
    doubt = "the object choice is uncertain: #153278 ..."
    source = {"segmentation": {"choice": {"doubt": doubt}}}
    st = MapStability(np.eye(3), 1.0)
    assert run_warnings(source, st, []) == [doubt]
    lines = run_warnings({"segmentation": {"choice": {"doubt": ""}}}, None, [3, 4])
    assert len(lines) == 1 and lines[0].startswith("the tracking rejected its motion estimate in 2")
    cover = CoverageCheck()
    for k, c in enumerate([0.9, 0.85, None, 0.4, 0.03]):  # None: unknown (an ingest folder)
        cover.add(k, c)
    assert cover.summary() == {"threshold": 0.5, "min": 0.03, "low_frames": [3, 4], "low_count": 2}
    lines = run_warnings({}, None, [], cover)
    assert lines == [
        "in 2 mapped frame(s) (3, 4) the mesh covers less than 50 % of the object's mask "
        "(frame 4: 3 %): no depth on much of the mask, or the mask holds separate surfaces of "
        "which the mesh kept one, so the maps of those frames rest on a part of the object and "
        "are likely wrong"
    ]
    assert CoverageCheck().summary()["min"] is None and CoverageCheck().warning() == ""
    # An ingest folder written before the doubt existed, or a source without a choice.
    assert run_warnings({"kind": "ingest"}, st, []) == []
    assert run_warnings({"segmentation": {"choice": None}}, None, []) == []


def test_a_static_object_beside_other_candidates_is_a_doubt():
    choice = {
        "source": "auto",
        "chosen": {"color_hex": "#153278", "score": 3.0},
        "candidates": [{"color_hex": "#153278", "score": 3.0}, {"color_hex": "#d25b1d", "score": 1.0},
                       {"color_hex": "#976940", "score": 0.0}],
    }  # fmt: skip
    still = MotionCheck(scale=0.2)
    pts = np.zeros((10, 3))
    for k in range(5):
        still.add(pts + 0.001 * k)  # 4 mm at most: 0.02 √area
    assert still.summary()["max_median_displacement"] == pytest.approx(0.004 * np.sqrt(3) / 0.2)
    line = still.warning(choice)
    assert line.startswith("the object (#153278) neither moved nor deformed over the 5 mapped")
    assert "in view (#d25b1d)" in line and "#976940" not in line  # background is no candidate
    assert run_warnings({"segmentation": {"choice": choice}}, None, [], None, still) == [line]
    # Not when it moved, when it was the only candidate, or when the colour was given.
    moved = MotionCheck(scale=0.2)
    moved.add(pts)
    moved.add(pts + 0.02)
    assert moved.warning(choice) == ""
    alone = {**choice, "candidates": choice["candidates"][:1]}
    given = {**choice, "source": "--color"}
    assert still.warning(alone) == still.warning(given) == ""


def _fits(moves_mm, rejected):
    fits = RejectedFits()
    for k, m in enumerate(moves_mm, start=1):
        fits.add(k, None if m is None else m / 1e3, k in rejected)
    return fits


def test_a_rejected_fit_the_next_frames_keep_up_with_is_a_speed_up():
    # A 12-frame sheet starting from rest (measured moves, mm): frames 4 and 5 were rejected
    # as more than twice the last three frames' median, but the object did speed up.
    fits = _fits([0.4, 2.0, 4.9, 9.5, 14.9, 12.0, 8.1], {4, 5})
    assert fits.speedups() == [4, 5] and fits.unexplained() == []
    assert fits.summary() == {"fits_rejected": 2, "fits_rejected_frames": [4, 5],
                              "speedup_frames": [4, 5]}  # fmt: skip


def test_a_rejected_fit_the_next_frames_do_not_follow_is_warned_about():
    # The corner lift's fold (measured): 25.7 mm in a frame, then back to 1.6 and 2.1.
    fits = _fits([2.9, 4.1, 3.3, 25.7, 1.6, 2.1, 19.4], {4, 7})
    assert fits.speedups() == []
    assert fits.unexplained() == [4, 7]  # the last frame: nothing after it to tell
    lines = run_warnings({}, None, fits.unexplained())
    assert len(lines) == 1 and "in 2 frame(s) (4, 7)" in lines[0]
    assert _fits([1.0, None, None], {1}).unexplained() == [1]  # no fit after it
    assert RejectedFits().summary() == {"fits_rejected": 0, "fits_rejected_frames": [],
                                        "speedup_frames": []}  # fmt: skip
