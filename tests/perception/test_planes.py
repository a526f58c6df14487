"""Support planes: deterministic RANSAC, and a candidate tested against the plane around it."""

from __future__ import annotations

import numpy as np

from tcmap_cli.io.frames import CameraIntrinsics, RgbdFrame
from tcmap_cli.perception import SegmentOptions, choose_object
from tcmap_cli.perception.planes import (
    SupportPlanes,
    dominant_planes,
    support_planes,
    valid_depth,
)
from tests.perception.scenes import first_frame, simulated_scene


def _table_frame(lift: float) -> tuple[RgbdFrame, np.ndarray]:
    """A 320×240 view of a table 0.5 m below the camera, tilted, with a square patch ``lift`` m
    nearer the camera than the table (a flat object held over it); the patch's mask."""
    h, w = 240, 320
    k = CameraIntrinsics(fx=300.0, fy=300.0, cx=159.5, cy=119.5, width=w, height=h)
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    ray = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1)
    normal = np.array([0.0, -0.6, -0.8])  # plane n·x = d, seen from above at ≈ 37°
    depth = -0.5 / (ray @ normal)
    patch = np.zeros((h, w), dtype=bool)
    patch[80:200, 90:230] = True
    depth[patch] = (-0.5 + lift) / (ray[patch] @ normal)
    color = np.full((h, w, 3), 128, dtype=np.uint8)
    frame = RgbdFrame(index=0, stamp=0.0, color=color, depth=depth.astype(np.float32),
                      intrinsics=k, frame_id="cam")  # fmt: skip
    return frame, patch


def test_a_patch_over_the_table_is_off_the_plane_the_table_around_it_defines():
    frame, patch = _table_frame(lift=0.03)
    planes = support_planes(frame, valid_depth(frame, None))
    # A plane mask that runs through the patch and a band of table (RANSAC's tilted plane in
    # a close view) makes the patch half of it; refitted to the rest, the patch is 3 cm off.
    through = patch.copy()
    through[:40] = True
    mixed = SupportPlanes((through,), planes.xyz)
    assert (mixed.masks[0] & patch).sum() / mixed.masks[0].sum() >= 0.5
    on, cover = mixed.around(patch)
    assert on.sum() == 0 and cover == 0.0


def test_a_patch_on_the_table_stays_on_it_and_the_table_itself_is_its_own_plane():
    frame, patch = _table_frame(lift=0.0)
    valid = valid_depth(frame, None)
    planes = support_planes(frame, valid)
    assert len(planes) == 1 and planes.masks[0].mean() > 0.95
    on, cover = planes.around(patch)
    assert on[patch].mean() > 0.99 and 0.2 < cover < 0.3
    on, cover = planes.around(valid)  # nothing left outside: the mask is the plane
    assert on[valid].mean() > 0.95 and cover > 0.95


def test_planes_and_the_choice_are_the_same_on_every_call(tmp_path_factory):
    # open3d's RANSAC stopped early at a probability, at a point that depended on its threads:
    # on this frame the second plane came and went between calls, and the chosen object with it.
    frame, _ = first_frame(simulated_scene("bar-across-view", tmp_path_factory.getbasetemp()))
    valid = valid_depth(frame, None)
    first = dominant_planes(frame, valid)
    for _ in range(3):
        again = dominant_planes(frame, valid)
        assert len(again) == len(first)
        assert all((a == b).all() for a, b in zip(again, first, strict=True))
    choices = [choose_object(frame, SegmentOptions()) for _ in range(4)]
    assert {c.n_planes for c in choices} == {2}
    assert len({tuple(k.as_dict().items().__repr__() for k in c.candidates) for c in choices}) == 1
