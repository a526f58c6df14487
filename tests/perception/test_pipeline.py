"""perceive(): segment + mesh with timings; automatic colour; skip propagation."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tcmap_cli.errors import FrameSkipped
from tcmap_cli.perception import MeshOptions, SegmentOptions, choose_object, perceive
from tests.io.scene import make_frame


def test_perceive_returns_mesh_mask_colour_and_timings():
    frame = make_frame(1, 320, 240)
    p = perceive(frame, SegmentOptions(), MeshOptions(nodes=300))
    assert p.color_lab == pytest.approx(choose_object(frame, SegmentOptions()).chosen.color_lab)
    assert p.mask.shape == (240, 320) and p.mask.dtype == bool
    assert abs(p.mesh.n_vertices - 300) <= 45
    assert set(p.timings_ms) == {"choose", "segment", "mesh", "total"}
    assert p.timings_ms["total"] >= p.timings_ms["mesh"] > 0
    # every vertex projects into the mask
    k = frame.intrinsics
    x, y, z = p.mesh.vertices.T
    u = np.rint(k.fx * x / z + k.cx).astype(int)
    v = np.rint(k.fy * y / z + k.cy).astype(int)
    assert p.mask[v, u].all()


def test_perceive_skips_frames_without_depth():
    frame = make_frame(0)
    dry = replace(frame, depth=np.full_like(frame.depth, np.nan))
    with pytest.raises(FrameSkipped, match=r"no valid depth \(every depth pixel is zero") as info:
        perceive(dry, SegmentOptions(color_lab=(50.0, 60.0, 40.0)), MeshOptions())
    assert info.value.reason.startswith("no valid depth")


def test_perceiver_looks_near_the_last_mask_and_falls_back_to_the_whole_image():
    from tcmap_cli.perception import Perceiver, segment

    frames = [make_frame(k, 320, 240) for k in range(3)]
    perceiver = Perceiver()
    perceiver.segment(frames[0])
    opts = perceiver.seg_opts
    for f in frames[1:]:  # the sheet bends in place: the window gives the full-image mask
        np.testing.assert_array_equal(perceiver.segment(f), segment(f, opts))
    assert perceiver._roi(240, 320) is not None
    # The object jumps 60 px right and shrinks: it leaves the window, the whole image is searched.
    f = frames[2]
    moved = replace(f, color=np.roll(f.color, 60, axis=1), depth=np.roll(f.depth, 60, axis=1))
    full = segment(moved, opts)
    np.testing.assert_array_equal(perceiver.segment(moved), full)
    small = moved.color.copy()
    small[:, :200] = 128  # only the right part of the sheet is left, far from the old window
    gone = replace(moved, color=small)
    perceiver._box = (0, 0, 40, 40)  # a window in the top-left corner, away from the object
    np.testing.assert_array_equal(perceiver.segment(gone), segment(gone, opts))
