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
