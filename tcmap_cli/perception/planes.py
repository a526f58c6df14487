"""Depth-side facts of the object choice: valid pixels, dominant planes, image borders.

Split from :mod:`tcmap_cli.perception.choice`, which scores the colour candidates with them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import PerceptionError
from tcmap_cli.io.frames import RgbdFrame

__all__ = [
    "SupportPlanes",
    "border_runs",
    "borders",
    "depth_noise",
    "dominant_planes",
    "is_support",
    "support_planes",
    "valid_depth",
]

#: Points (a fixed-seed random sample of the back-projected depth) the plane RANSAC looks at.
RANSAC_POINTS = 3000


def valid_depth(frame: RgbdFrame, depth_range: tuple[float, float] | None) -> NDArray[np.bool_]:
    """(H, W) bool: pixels with finite, positive depth inside ``depth_range`` (metres).

    Raises
    ------
    PerceptionError
        If no pixel has depth, or none lies inside ``depth_range`` (saying which).
    """
    d = frame.depth
    with np.errstate(invalid="ignore"):
        has = np.isfinite(d) & (d > 0)
        if not has.any():
            msg = f"frame {frame.index}: no valid depth (every depth pixel is zero or missing)"
            raise PerceptionError(msg)
        if depth_range is None:
            return has
        near, far = depth_range
        inside = has & (d >= near) & (d <= far)
    if not inside.any():
        lo, hi = np.percentile(d[has], [1, 99])
        msg = (
            f"frame {frame.index}: no depth inside --depth-range {near:g},{far:g} m "
            f"(the depth spans {lo:.2f}–{hi:.2f} m)"
        )
        raise PerceptionError(msg)
    return inside


def depth_noise(z: NDArray[np.float32]) -> NDArray[np.float32]:
    """(…) float32 m: the sensor's depth noise bound at depth ``z`` (m), 1 cm + 1 cm · z²."""
    return np.float32(0.01) + np.float32(0.01) * z * z


def _rays(frame: RgbdFrame) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """(H, W) float32 each: x / z and y / z of every pixel's ray (camera optical frame)."""
    k = frame.intrinsics
    h, w = frame.depth.shape
    uu, vv = np.meshgrid(
        (np.arange(w, dtype=np.float32) - k.cx) / k.fx,
        (np.arange(h, dtype=np.float32) - k.cy) / k.fy,
    )
    return uu, vv


def dominant_planes(
    frame: RgbdFrame, valid: NDArray[np.bool_], max_planes: int = 2, stride: int = 2
) -> list[NDArray[np.bool_]]:
    """Pixels (H, W) bool on each dominant plane of the depth image, largest first.

    RANSAC (open3d ``segment_plane``, 100 iterations run in full, fixed seed) on the valid
    pixels back-projected at every ``stride``-th row and column (at most :data:`RANSAC_POINTS`
    of them), with an inlier distance of ``1.5 cm · max(1, median z²)`` (a Kinect's depth steps
    reach several cm at 3 m); a plane is kept if it holds ≥ 15 % of those points, then the next
    is searched among the rest.
    """
    uu, vv = _rays(frame)
    return _dominant(frame, valid, uu, vv, _valid_depth(frame, valid), max_planes, stride)


def _valid_depth(frame: RgbdFrame, valid: NDArray[np.bool_]) -> NDArray[np.float32]:
    """(H, W) float32 m: the depth where ``valid``, NaN elsewhere."""
    return np.where(valid, frame.depth, np.float32(np.nan)).astype(np.float32)


def _dominant(
    frame: RgbdFrame,
    valid: NDArray[np.bool_],
    uu: NDArray[np.float32],
    vv: NDArray[np.float32],
    depth: NDArray[np.float32],
    max_planes: int,
    stride: int,
) -> list[NDArray[np.bool_]]:
    """:func:`dominant_planes` with the pixels' rays (:func:`_rays`) and valid depth given."""
    import open3d as o3d

    k = frame.intrinsics
    h, w = valid.shape
    vs, us = np.mgrid[0:h:stride, 0:w:stride]
    sub = valid[::stride, ::stride]
    z = frame.depth[::stride, ::stride][sub].astype(np.float64)
    pts = np.column_stack([(us[sub] - k.cx) / k.fx * z, (vs[sub] - k.cy) / k.fy * z, z])
    if len(pts) < 50:
        return []
    if len(pts) > RANSAC_POINTS:  # a few thousand points locate a dominant plane just as well
        pts = pts[np.random.default_rng(0).choice(len(pts), RANSAC_POINTS, replace=False)]
    o3d.utility.random.seed(0)
    tol = depth_noise(depth)  # the per-pixel plane distances use every pixel's ray
    planes: list[NDArray[np.bool_]] = []
    rest = pts
    n_total = len(pts)
    ransac_tol = 0.015 * max(1.0, float(np.median(z)) ** 2)
    for _ in range(max_planes):
        if len(rest) < 0.15 * n_total or len(rest) < 50:
            break
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(rest))
        # probability=1: all 100 iterations run. With open3d's default its threads stop
        # early at a point that depends on their timing, and the same frame gave one plane
        # or two from call to call (and a different object with them).
        model, inliers = cloud.segment_plane(
            distance_threshold=ransac_tol, ransac_n=3, num_iterations=100, probability=1.0
        )
        if len(inliers) < 0.15 * n_total:
            break
        a, b, c, d = (np.float32(x) for x in model)
        with np.errstate(invalid="ignore"):
            dist = np.abs((a * uu + b * vv + c) * depth + d)
            on = dist <= tol
        for earlier in planes:  # a pixel belongs to the first plane that takes it
            on &= ~earlier
        planes.append(on)
        keep = np.ones(len(rest), dtype=bool)
        keep[np.asarray(inliers)] = False
        rest = rest[keep]
    return planes


def borders(mask: NDArray[np.bool_], valid: NDArray[np.bool_]) -> int:
    """Borders (0–4) of the image's valid-depth area the mask touches."""
    return sum(int(run > 0) for run in border_runs(mask, valid))


def border_runs(mask: NDArray[np.bool_], valid: NDArray[np.bool_]) -> list[int]:
    """Pixels the mask touches along each border (top, bottom, left, right) of the depth area.

    The area is the box of rows and columns that are at least 20 % valid (depth sensors lose a
    band along the image edges); touching means coming within 2 % of its size of an edge.
    """
    rows = np.flatnonzero(valid.mean(axis=1) >= 0.2)
    cols = np.flatnonzero(valid.mean(axis=0) >= 0.2)
    if not len(rows) or not len(cols):
        rows, cols = np.array([0, mask.shape[0] - 1]), np.array([0, mask.shape[1] - 1])
    r0, r1, c0, c1 = int(rows[0]), int(rows[-1]), int(cols[0]), int(cols[-1])
    mr = max(2, int(0.02 * (r1 - r0 + 1)))
    mc = max(2, int(0.02 * (c1 - c0 + 1)))
    return [
        int(mask[: r0 + mr].any(axis=0).sum()),
        int(mask[max(r1 + 1 - mr, 0) :].any(axis=0).sum()),
        int(mask[:, : c0 + mc].any(axis=1).sum()),
        int(mask[:, max(c1 + 1 - mc, 0) :].any(axis=1).sum()),
    ]


def is_support(plane: NDArray[np.bool_], valid: NDArray[np.bool_]) -> bool:
    """Whether a plane looks like a support surface or a wall (not like a flat object).

    It does when it holds over half of the valid-depth pixels or touches three image borders.
    """
    return bool(plane.sum() > 0.5 * valid.sum() or borders(plane, valid) >= 3)


@dataclass(frozen=True)
class SupportPlanes:
    """The support planes of one frame, and its points, to test a candidate mask against them.

    Attributes
    ----------
    masks : tuple of (H, W) bool, the pixels on each support plane (largest first), as
        :func:`dominant_planes` gives them.
    xyz : (H, W, 3) float32, metres, camera optical frame: each pixel's back-projected point
        (NaN where the depth is not valid).
    """

    masks: tuple[NDArray[np.bool_], ...]
    xyz: NDArray[np.float32]

    def __len__(self) -> int:
        return len(self.masks)

    def around(self, mask: NDArray[np.bool_]) -> tuple[NDArray[np.bool_], float]:
        """Where ``mask`` lies on the supports its surroundings define, and the most it covers.

        Returns ((H, W) bool: the pixels of ``mask`` on a support plane refitted to that plane's
        pixels outside ``mask``; the largest fraction of a refitted plane's pixels in
        ``mask``). A RANSAC plane can run through a flat object lifted off the table and a band
        of table beyond it (the tolerance grows with depth); the plane of the table around the
        object then leaves the object a few centimetres above it. A plane with too few pixels
        outside ``mask`` to refit is the mask's own (a table's colour given as the object's):
        the mask lies on it as it is.
        """
        on = np.zeros_like(mask)
        cover = 0.0
        inside = self.xyz[mask]
        tol = depth_noise(inside[:, 2])
        for plane in self.masks:
            rest = plane & ~mask
            n_rest = int(rest.sum())
            if n_rest < max(50, int(0.05 * plane.sum())):  # the mask is the support itself
                on |= mask & plane
                cover = max(cover, float((mask & plane).sum() / max(1, int(plane.sum()))))
                continue
            # Total least squares through the rest's points: they are RANSAC inliers already
            # (within the on-plane tolerance), so a plain fit is robust enough here.
            pts = self.xyz[rest].astype(np.float64)
            centre = pts.mean(axis=0)
            _, vecs = np.linalg.eigh(np.cov((pts - centre).T))
            with np.errstate(invalid="ignore"):
                here = np.abs((inside - centre) @ vecs[:, 0]) <= tol
            on[mask] |= here
            k = int(here.sum())
            cover = max(cover, k / max(1, n_rest + k))
        return on, cover


def support_planes(frame: RgbdFrame, valid: NDArray[np.bool_]) -> SupportPlanes:
    """The frame's dominant planes that look like a support or a wall, with its 3-D points."""
    uu, vv = _rays(frame)
    depth = _valid_depth(frame, valid)
    planes = _dominant(frame, valid, uu, vv, depth, max_planes=2, stride=2)
    masks = tuple(p for p in planes if is_support(p, valid))
    return SupportPlanes(masks, np.stack([uu * depth, vv * depth, depth], axis=-1))
