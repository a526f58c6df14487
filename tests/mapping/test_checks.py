"""The per-frame run checks (no ground truth): their summaries and warning lines."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from tcmap_cli.mapping.checks import (
    CONTROL_WORDING,
    FACING_FRAMES,
    FACING_HIDDEN,
    FACING_LOSS,
    HIDDEN_FRAMES,
    HIGH_HIDDEN,
    LARGE_SURFACE,
    SLIDE_FRAMES,
    SLIDE_SPEED,
    SMALL_SURFACE,
    HiddenShareCheck,
    RunChecks,
    SlideSpeedCheck,
    SurfaceAreaCheck,
    facing_of_hidden,
    slide_speed,
)
from tcmap_cli.mesh import Mesh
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
        "small_threshold": SMALL_SURFACE,
        "applies": True,
    }
    line = check.warning()
    assert line.startswith(
        "in 2 mapped frame(s) (11, 12) the retrieved surface is larger than the whole target "
        "(1.05× its area in frame 12), while it holds only the object's visible side"
    )
    small = SurfaceAreaCheck()
    small.add(0, 0.97)  # the largest of the correct runs
    assert small.warning() == ""
    assert SurfaceAreaCheck().summary()["max"] is None
    # Against a recording's frame (a visible side too) nothing is counted.
    frame_target = RunChecks(target_area=0.001, whole_target=False)
    frame_target.add(0, _frame(_grid(0.0), 0))  # 10× the target's area
    summary = frame_target.summary()["surface_area"]
    assert summary["applies"] is False and summary["per_frame"] == []
    assert frame_target.warnings() == []


def test_a_surface_small_in_every_frame_is_named():
    # A 4 cm box taken for a 29 × 19 cm sheet (random scene): 0.16 of the target at most.
    check = SurfaceAreaCheck()
    for k, ratio in enumerate([0.156, 0.158, None, 0.155]):
        check.add(k + 3, ratio)
    line = check.warning()
    assert line.startswith(
        "the retrieved surface stays under 22 % of the target's area in every mapped frame "
        "(at most 16 %, frame 4), while the object's visible side is at least 26 %"
    )
    assert "a distractor taken for the object" in line
    beam = SurfaceAreaCheck()  # a closed beam seen from one side: small frames, not all
    for k, ratio in enumerate([0.2, 0.21, 0.27]):
        beam.add(k, ratio)
    assert beam.warning() == ""
    assert SurfaceAreaCheck().warning() == ""  # nothing measured, nothing said
    control = SurfaceAreaCheck(words=CONTROL_WORDING)
    control.add(0, 0.1)
    assert "the actions taken on it" in control.warning()
    off = SurfaceAreaCheck(applies=False)  # against a recording's frame: never
    off.add(0, 0.1)
    assert off.warning() == ""


def test_most_points_hidden_for_several_frames_is_said():
    check = HiddenShareCheck()
    shares = [0.0, 0.35, 0.45, 0.2, 0.5, 0.53]  # a sheet under a plate reaches 0.35
    for k, share in enumerate(shares):
        check.add(k, share)
    s = check.summary()
    assert s["flagged_frames"] == [2, 4, 5] and s["min_frames"] == HIDDEN_FRAMES == 3
    assert s["threshold"] == HIGH_HIDDEN and s["per_frame"] == shares
    assert check.warning() == (
        "in 3 mapped frame(s) (2, 4, 5) more than 40 % of the tracked points were out of view "
        "(up to 53 %, frame 5): their positions and maps there are estimates carried from the "
        "frames before, not measured (`visible` is False on those rows of maps.npz), and drift "
        "as the hidden part deforms: check those frames before relying on the hidden points"
    )
    # Fewer frames (a passing occluder) say nothing.
    brief = HiddenShareCheck()
    for k, share in enumerate([0.1, 0.6, 0.7, 0.1]):
        brief.add(k, share)
    assert brief.summary()["flagged_count"] == 2 and brief.warning() == ""


def _grid(tilt_deg: float) -> Mesh:
    """A 10 × 10 cm grid of 5 × 5 vertices 0.5 m in front of the camera, tilted about x."""
    u, v = np.meshgrid(np.linspace(-0.05, 0.05, 5), np.linspace(-0.05, 0.05, 5))
    a = np.radians(tilt_deg)
    pts = np.column_stack([u.ravel(), v.ravel() * np.cos(a), 0.5 + v.ravel() * np.sin(a)])
    quads = [(r * 5 + c, r * 5 + c + 1, r * 5 + c + 5, r * 5 + c + 6)
             for r in range(4) for c in range(4)]  # fmt: skip
    faces = [f for a_, b, c, d in quads for f in ((a_, b, d), (a_, d, c))]
    return Mesh.from_arrays(pts, faces)


def _frame(mesh: Mesh, hidden: int, n: int = 10, motion=None) -> SimpleNamespace:
    """A mapper result stub: ``n`` tracked points on ``mesh``, the first ``hidden`` hidden.

    Point m lies on face m (of the grid's 32) and moved by ``motion`` (3,) m in this frame.
    """
    visible = np.arange(n) >= hidden
    ids = mesh.faces[np.arange(n) % mesh.n_faces]
    move = None if motion is None else np.tile(np.asarray(motion, float), (n, 1))
    return SimpleNamespace(retrieved=mesh, visible_mask=visible, track_vertices=ids, motion=move)


def test_points_lost_beside_surface_facing_the_camera_are_named():
    """Lost beside a surface facing the camera (the colour test), not where it turns away."""
    facing, grazing = _grid(0.0), _grid(85.0)
    f = _frame(facing, 4)
    assert facing_of_hidden(f.retrieved, f.visible_mask, f.track_vertices) > 0.99
    g = _frame(grazing, 4)
    assert facing_of_hidden(g.retrieved, g.visible_mask, g.track_vertices) < 0.1
    few = _frame(facing, 0)  # nothing hidden; then an occluder's edge explains the loss
    assert facing_of_hidden(few.retrieved, few.visible_mask, few.track_vertices) is None
    occluded = facing.with_occlusion_boundary(facing.boundary_vertices)
    o = _frame(occluded, 4)
    assert facing_of_hidden(o.retrieved, o.visible_mask, o.track_vertices) is None
    checks = RunChecks(target_area=0.02)  # twice the grid's area
    for k in range(FACING_FRAMES):
        checks.add(k, _frame(facing, 5))
    checks.add(9, _frame(grazing, 5))
    s = checks.summary()["hidden_facing"]
    assert s["flagged_frames"] == [0, 1, 2] and s["per_frame"][3] < 0.1
    assert s["min_hidden"] == FACING_HIDDEN and s["threshold"] == FACING_LOSS
    f5 = _frame(facing, 5)
    cos = facing_of_hidden(f5.retrieved, f5.visible_mask, f5.track_vertices)
    line = (
        "in 3 mapped frame(s) (0, 1, 2) tracked points went out of view (up to 50 %) beside "
        f"surface that faces the camera (|cos| {cos:.2f} in frame 0), with no occluder or image "
        "border near: the colour test likely dropped a shaded or differently lit part of the "
        "object, so those points are carried estimates and their maps drift: check those "
        "frames' meshes (--ply) and the light, or widen --tolerance"
    )
    hidden = checks.hidden.warning()  # 50 % hidden in 4 frames
    assert checks.warnings() == [line, hidden] and hidden.startswith("in 4 mapped frame(s)")
    assert run_warnings({}, None, [], None, None, checks) == [line, hidden]
    assert checks.summary()["surface_area"]["max"] == pytest.approx(0.5)
    grazed = RunChecks(target_area=0.02)
    for k in range(5):
        grazed.add(k, _frame(grazing, 4))
    assert grazed.facing.warning() == "" and grazed.summary()["hidden_facing"]["max"] < 0.1


def test_a_sustained_fast_slide_is_reported():
    """Moves along the surface count, moves along its normal (a bend lifting it) do not."""
    grid = _grid(0.0)  # spacing √(area / vertices) = 2 cm
    assert slide_speed(_frame(grid, 0)) is None  # the first frame: no move yet
    assert slide_speed(_frame(grid, 2, motion=[0.016, 0.0, 0.0])) == pytest.approx(0.8)
    assert slide_speed(_frame(grid, 2, motion=[0.0, 0.0, 0.03])) < 1e-6
    check = SlideSpeedCheck()
    for k, v in enumerate([None, 0.9, 0.8, 0.75, 0.2, 1.1, 1.2, 0.9, 0.8, 0.71, 0.3]):
        check.add(k, v)
    s = check.summary()
    assert s["longest_run"] == SLIDE_FRAMES == 5 and s["threshold"] == SLIDE_SPEED
    assert s["flagged_frames"] == [1, 2, 3, 5, 6, 7, 8, 9] and s["per_frame"][0] is None
    assert check.warning().startswith(
        "in 5 consecutive mapped frame(s) (5, 6, 7, 8, 9) the surface slid along itself by "
        "0.7–1.2 mesh grid spacings per frame (above 0.7): the tracking falls behind"
    )
    spurts = SlideSpeedCheck()  # fast frames, never five in a row (the U closing)
    for k, v in enumerate([0.9, 0.9, 0.2, 0.9, 0.9, 0.9, 0.9, 0.5]):
        spurts.add(k, v)
    assert spurts.summary()["longest_run"] == 4 and spurts.warning() == ""
