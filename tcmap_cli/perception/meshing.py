"""Mesh the visible surface of the segmented object from the depth image.

The masked depth is sampled on a regular pixel grid (stride ``s``), each sample's depth is the
median of the valid masked depth in a small window around it (robust to sensor noise and to the
mixed pixels on the silhouette), the samples are back-projected with the pinhole intrinsics, and
every grid cell becomes two triangles (the shorter 3D diagonal) or one (three valid corners).
A regular grid gives the homogeneously sampled, well-shaped triangles that the cotangent
Laplacian needs (measured: best triangles, 0.4 ms; decimating a full-resolution mesh takes
300–700 ms). Triangles spanning a depth discontinuity — steeper than ``max_slope_deg`` with
respect to the image plane — are dropped, then vertices where two fans touch at a single point
(bow-ties) and their faces, then everything but the largest connected component and degenerate
faces. Where that leaves out :data:`SPLIT_SHARE` or more of the vertices, the slope limit cut
through the object itself, at a strip turning to a grazing angle, and the cells are meshed
again at ``grazing_slope_deg`` (86°); a true discontinuity (a fold over itself, an object in
front of another) is steeper than that and stays cut.

Boundary vertices are then told apart (``Mesh.occlusion_boundary``): a boundary vertex with a
clearly nearer non-object surface within about a grid step of it in the depth image lies on an
*occlusion edge* (the object goes on behind an occluder), as does one at the image border (the
object goes on out of the view); the others are the object's own edges (its silhouette against
a farther background or the table).

The stride is chosen so that the final vertex count lands within ``node_tolerance`` of
``nodes``: start from ``sqrt(valid pixels / nodes)`` and correct it by ``sqrt(n / nodes)``
a few times (fractional strides are allowed; grid lines are rounded to pixels).

Output: :class:`~tcmap_cli.mesh.Mesh` in the camera optical frame, metres (x right, y down,
z forward), faces counter-clockwise seen from the camera.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import FrameSkipped, InputError, MeshError
from tcmap_cli.io.frames import CameraIntrinsics, RgbdFrame
from tcmap_cli.mesh import Mesh, component_roots, largest_component_faces
from tcmap_cli.perception._kernels import (
    grid_faces_kernel,
    median_depth_kernel,
    nearest_mesh_depth_kernel,
    nearest_other_kernel,
)

__all__ = [
    "MAX_NODES",
    "MIN_NODES",
    "MeshOptions",
    "grid_mesh",
    "mask_coverage",
    "mesh_from_depth",
    "occlusion_edges",
]

#: ``nodes`` range: below MIN_NODES every frame would be skipped (a frame needs ``min_vertices``
#: vertices); above MAX_NODES a frame maps at well under 1 Hz and most objects have fewer
#: pixels than that anyway (the count would silently stop at the pixel count).
MIN_NODES = 30
MAX_NODES = 20000


@dataclass(frozen=True)
class MeshOptions:
    """Meshing settings.

    Attributes
    ----------
    nodes : int, target number of vertices.
    node_tolerance : float, accepted relative deviation from ``nodes`` (0.15 = ±15 %).
    stride : float, pixels, optional; a fixed grid stride instead of the automatic one.
    depth_window : int, pixels; the side of the window whose median depth a sample takes
        (capped at the stride; 1 = the sample pixel only).
    max_slope_deg : float, degrees; triangles whose depth rises faster than this against the
        image plane are treated as spanning a depth discontinuity and dropped.
    grazing_slope_deg : float, degrees; when dropping those triangles splits the mesh and
        the pieces left out hold :data:`SPLIT_SHARE` or more of its vertices, the frame is
        meshed again with this limit instead, and that mesh is kept if its largest piece holds
        more vertices: the split was a strip of the object turning to a grazing angle, not a
        discontinuity (0 = never; else in (0, 90), above ``max_slope_deg`` to have an effect).
    min_vertices : int; a frame with fewer vertices after cleaning is skipped.
    max_iterations : int; stride corrections tried to reach ``nodes``.
    occluder_margin : float, metres; a non-object pixel beside a boundary vertex (within
        ``occluder_reach`` grid steps) that is nearer than the vertex by more than this
        (or ``occluder_rel`` × its depth, whichever is larger) makes it an occlusion edge.
        0 = never (every edge is the object's own).
    occluder_rel : float, the relative part of that margin.
    occluder_reach : float, grid steps (strides) searched around a boundary vertex.
    border_occludes : bool; a boundary vertex within ``occluder_reach`` steps of the image
        border is an occlusion edge too (the object goes on out of the view).
    occluder_below_mesh : bool; the nearer pixel must also be nearer than every mesh vertex
        within the same reach (a steep part of the object itself whose pixels failed the
        colour test lies between its neighbours' depths; an occluder lies in front of them).
    """

    nodes: int = 500
    node_tolerance: float = 0.15
    stride: float | None = None
    depth_window: int = 5
    max_slope_deg: float = 80.0
    grazing_slope_deg: float = 86.0
    min_vertices: int = 30
    max_iterations: int = 6
    occluder_margin: float = 0.015
    occluder_rel: float = 0.03
    occluder_reach: float = 1.5
    border_occludes: bool = True
    occluder_below_mesh: bool = True

    def __post_init__(self) -> None:
        if not MIN_NODES <= self.nodes <= MAX_NODES:
            msg = f"--nodes {self.nodes}: must be in {MIN_NODES}–{MAX_NODES}"
            raise InputError(msg)
        if self.nodes < self.min_vertices:
            msg = (
                f"--nodes {self.nodes}: below min_vertices ({self.min_vertices}); "
                "every frame would be skipped"
            )
            raise InputError(msg)
        if self.stride is not None and not self.stride >= 1:
            msg = f"stride {self.stride}: must be >= 1 pixel"
            raise InputError(msg)
        if not 0 < self.max_slope_deg < 90:
            msg = f"max slope {self.max_slope_deg}: must be in (0, 90) degrees"
            raise InputError(msg)
        if not (self.grazing_slope_deg == 0 or 0 < self.grazing_slope_deg < 90):
            msg = f"grazing slope {self.grazing_slope_deg}: must be 0 (off) or in (0, 90) degrees"
            raise InputError(msg)


def _axis(lo: int, hi: int, s: float) -> NDArray[np.int64]:
    """Grid lines from lo to hi (inclusive) with stride s, centred in the span."""
    span = hi - lo
    n = math.floor(span / s) + 1
    start = lo + (span - (n - 1) * s) / 2.0
    x = np.round(start + s * np.arange(n)).astype(np.int64)  # non-decreasing
    return x[np.concatenate(([True], x[1:] != x[:-1]))]


def _sample_depth(
    depth: NDArray[np.float32], valid: NDArray[np.bool_], rr: NDArray[np.int64],
    cc: NDArray[np.int64], window: int,
) -> NDArray[np.float64]:  # fmt: skip
    """Median of the valid depth in a window around each sample.

    Window pixels past the image edge are clamped to it. A compiled loop: ≈ 0.1 ms for 500
    samples, against ≈ 1 ms for the gathered (samples × window) arrays it replaced.
    """
    if window <= 1:
        return depth[rr, cc].astype(np.float64)
    out: NDArray[np.float64] = median_depth_kernel()(depth, valid, rr, cc, window // 2)
    return out


def _drop_bowties(faces: NDArray[np.int64], n: int) -> NDArray[np.int64]:
    """Remove the faces around vertices with more than two boundary edges (non-manifold)."""
    for _ in range(3):
        e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
        key = e[:, 0] * n + e[:, 1]
        uniq, counts = np.unique(key, return_counts=True)
        b = uniq[counts == 1]
        nb = np.bincount(np.concatenate([b // n, b % n]), minlength=n)
        bad = nb > 2
        if not bad.any():
            break
        faces = faces[~bad[faces].any(axis=1)]
        if len(faces) == 0:
            break
    return faces


def grid_mesh(
    frame: RgbdFrame, valid: NDArray[np.bool_], stride: float, opts: MeshOptions
) -> Mesh | None:
    """Mesh the valid pixels of a frame on a grid of the given stride (see module docstring).

    Parameters
    ----------
    frame : RgbdFrame (depth and intrinsics are used).
    valid : (H, W) bool, the mask restricted to pixels with finite depth.
    stride : float, pixels.
    opts : MeshOptions.

    Returns
    -------
    Mesh, or None if no triangle survives.
    """
    r0, r1, c0, c1 = _extent(valid)
    rows = _axis(r0, r1, stride)
    cols = _axis(c0, c1, stride)
    sub = valid[np.ix_(rows, cols)]
    ids = np.full(sub.shape, -1, dtype=np.int64)
    ri, ci = np.nonzero(sub)
    if len(ri) < 3:
        return None
    ids[ri, ci] = np.arange(len(ri))
    rr, cc = rows[ri], cols[ci]
    k = frame.intrinsics
    z = _sample_depth(frame.depth, valid, rr, cc, min(opts.depth_window, max(1, int(stride)) | 1))
    verts = np.column_stack([(cc - k.cx) * z / k.fx, (rr - k.cy) * z / k.fy, z])

    step = (ids, verts, math.sqrt(2.0) * stride, min(k.fx, k.fy))
    found = _surface(*step, opts.max_slope_deg)
    if found is None:
        return None
    faces, every = found
    kept = _n_used(faces, len(verts))
    if opts.grazing_slope_deg > opts.max_slope_deg and kept < (1.0 - SPLIT_SHARE) * _n_used(
        every, len(verts)
    ):
        relaxed = _surface(*step, opts.grazing_slope_deg)
        if relaxed is not None and _n_used(relaxed[0], len(verts)) > kept:
            faces = relaxed[0]
    used = np.unique(faces)
    remap = np.full(len(verts), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    try:
        return Mesh(verts[used], remap[faces]).without_degenerate_faces()
    except MeshError:
        return None


#: Share of a frame mesh's vertices (grid samples) in pieces left out by the slope test from
#: which the frame is meshed again at ``MeshOptions.grazing_slope_deg``. A bending sheet seen
#: from the side whose strip turned past 80° lost 18–22 % of its visible area that way (the
#: piece beyond the strip; its points then went hidden and the map drifted 0.14 √area); a fold
#: over itself (corner lift) 30–35 %, where the gap is a true discontinuity that the relaxed
#: limit leaves cut. Correct runs of the stress and held-out scenarios leave out at most 5 %
#: of their area (the U seed 1 4.9 %, others ≤ 3 %).
SPLIT_SHARE = 0.05


def _surface(
    ids: NDArray[np.int64],
    verts: NDArray[np.float64],
    diag: float,
    focal: float,
    slope_deg: float,
) -> tuple[NDArray[np.int64], NDArray[np.int64]] | None:
    """(Faces of the largest piece, every face) of the grid cells at a slope limit, or None.

    Cell triangles, then depth discontinuities dropped (|dz| over the in-plane spacing, ≈ s·z/f
    per grid step, steeper than ``slope_deg``), then bow-ties.
    """
    faces = grid_faces_kernel()(ids, verts, diag, focal, math.tan(math.radians(slope_deg)))
    if len(faces) == 0:
        return None
    faces = _drop_bowties(faces, len(verts))
    if len(faces) == 0:
        return None
    return _largest_component(verts, faces), faces


def _n_used(faces: NDArray[np.int64], n_vertices: int) -> int:
    """Grid samples (vertices) ``faces`` use.

    The visible surface a piece holds, counted in samples rather than m², which steep
    triangles would inflate.
    """
    return int(np.count_nonzero(np.bincount(faces.ravel(), minlength=n_vertices)))


def _largest_component(verts: NDArray[np.float64], faces: NDArray[np.int64]) -> NDArray[np.int64]:
    """Faces of the connected component with the largest area (the first one on a tie).

    ``Mesh.largest_component`` without building the Mesh (its areas and vertex clean-up) first.
    """
    components = component_roots(faces, len(verts))
    if components[0] == 1:
        return faces
    v = verts
    area = 0.5 * np.linalg.norm(
        np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]]), axis=1
    )
    return faces[largest_component_faces(faces, area, components)]


def _extent(valid: NDArray[np.bool_]) -> tuple[int, int, int, int]:
    """First and last row, first and last column (inclusive) holding a True pixel."""
    x, y, w, h = cv2.boundingRect(valid.view(np.uint8))
    return y, y + h - 1, x, x + w - 1


def _n_samples(valid: NDArray[np.bool_], extent: tuple[int, int, int, int], stride: float) -> int:
    r0, r1, c0, c1 = extent
    rows = _axis(r0, r1, stride)
    cols = _axis(c0, c1, stride)
    return int(np.count_nonzero(valid[np.ix_(rows, cols)]))


def _stride_for(valid: NDArray[np.bool_], target: int, iterations: int) -> float:
    """Stride whose grid has about ``target`` valid samples (cheap: counts, no meshing)."""
    extent = _extent(valid)
    stride = max(1.0, math.sqrt(np.count_nonzero(valid) / target))
    best, best_err = stride, math.inf
    for _ in range(iterations):
        n = _n_samples(valid, extent, stride)
        err = abs(n - target) / target
        if err < best_err:
            best, best_err = stride, err
        if err <= 0.03 or n == 0:
            break
        new = max(1.0, stride * math.sqrt(n / target))
        if new == stride:
            break
        stride = new
    return best


def mesh_from_depth(frame: RgbdFrame, mask: NDArray[np.bool_], opts: MeshOptions) -> Mesh:
    """Mesh of the object's visible surface, with about ``opts.nodes`` vertices.

    Parameters
    ----------
    frame : RgbdFrame.
    mask : (H, W) bool, the object's pixels (from :func:`~tcmap_cli.perception.segment`).
    opts : MeshOptions.

    Returns
    -------
    Mesh, metres, camera optical frame; one connected component, no degenerate faces, vertex
    count within ``node_tolerance`` of ``nodes`` unless the object has too few pixels.

    Raises
    ------
    FrameSkipped
        Empty mask, no valid depth inside it, or fewer than ``min_vertices`` after cleaning.
    """
    if mask.shape != frame.depth.shape:
        msg = f"mask shape {mask.shape} differs from the frame's {frame.depth.shape}"
        raise InputError(msg)
    n_mask = int(np.count_nonzero(mask))
    if n_mask == 0:
        msg = "empty mask: no pixel matched the object colour"
        raise FrameSkipped(msg)
    valid = mask & np.isfinite(frame.depth)
    n_valid = int(np.count_nonzero(valid))
    if n_valid < 3:
        msg = f"no valid depth inside the mask ({n_mask} mask pixels, {n_valid} with depth)"
        raise FrameSkipped(msg)
    target = opts.nodes
    stride = opts.stride or _stride_for(valid, target, opts.max_iterations)
    best: Mesh | None = None
    best_stride = stride
    for _ in range(1 if opts.stride else opts.max_iterations):
        mesh = grid_mesh(frame, valid, stride, opts)
        if mesh is None:
            break
        if best is None or abs(mesh.n_vertices - target) < abs(best.n_vertices - target):
            best, best_stride = mesh, stride
        if abs(mesh.n_vertices - target) <= opts.node_tolerance * target:
            break
        new = max(1.0, stride * math.sqrt(mesh.n_vertices / target))
        if new == stride:  # at stride 1: the object has fewer pixels than nodes
            break
        stride = new
    if best is None or best.n_vertices < opts.min_vertices:
        got = 0 if best is None else best.n_vertices
        msg = (
            f"no usable mesh: {got} vertices after dropping depth discontinuities "
            f"(need {opts.min_vertices}; {n_valid} masked pixels with depth)"
        )
        raise FrameSkipped(msg)
    return best.with_occlusion_boundary(occlusion_edges(frame, mask, best, best_stride, opts))


def mask_coverage(mesh: Mesh, k: CameraIntrinsics, mask_pixels: int) -> float:
    """Share of the object's mask the mesh covers: its triangles' image area / mask pixels.

    About 0.9 when the mask has depth throughout (the grid stops half a stride inside the
    silhouette); low when much of the mask has no depth or the mesh kept one piece of several
    (a surface seen at a grazing angle). ``mask_pixels`` counts every mask pixel, with depth or
    not; 0 gives 0.
    """
    if mask_pixels <= 0:
        return 0.0
    v = mesh.vertices
    px = k.fx * v[:, 0] / v[:, 2] + k.cx
    py = k.fy * v[:, 1] / v[:, 2] + k.cy
    a, b, c = mesh.faces[:, 0], mesh.faces[:, 1], mesh.faces[:, 2]
    cross = (px[b] - px[a]) * (py[c] - py[a]) - (px[c] - px[a]) * (py[b] - py[a])
    return float(0.5 * np.abs(cross).sum() / mask_pixels)


def _nearest_mesh_depth(
    mesh: Mesh, k: CameraIntrinsics, bnd: NDArray[np.int64], rows: NDArray[np.int64],
    cols: NDArray[np.int64], reach: int,
) -> NDArray[np.float64]:  # fmt: skip
    """Smallest depth of the mesh vertices within ``reach`` pixels of each boundary vertex."""
    v = mesh.vertices
    px = k.fx * v[:, 0] / v[:, 2] + k.cx
    py = k.fy * v[:, 1] / v[:, 2] + k.cy
    z = np.ascontiguousarray(v[:, 2])
    out: NDArray[np.float64] = nearest_mesh_depth_kernel()(px, py, z, bnd, cols, rows, float(reach))
    return out


def occlusion_edges(
    frame: RgbdFrame, mask: NDArray[np.bool_], mesh: Mesh, stride: float, opts: MeshOptions
) -> NDArray[np.bool_]:
    """(n,) bool: the boundary vertices of ``mesh`` that lie on an occlusion edge.

    A boundary vertex is on an occlusion edge when a pixel outside ``mask`` within
    ``occluder_reach`` grid steps of its own pixel has valid depth nearer than the vertex by
    more than the margin (something in front of the object hides its continuation), or, with
    ``border_occludes``, when that neighbourhood reaches the image border. Pixels without
    depth say nothing either way.

    Parameters
    ----------
    frame : RgbdFrame the mesh was made from (depth, intrinsics).
    mask : (H, W) bool, the object's pixels.
    mesh : the frame's mesh, metres, camera optical frame.
    stride : float, pixels, the grid step the mesh was sampled with.
    opts : MeshOptions.
    """
    out = np.zeros(mesh.n_vertices, dtype=bool)
    bnd = np.flatnonzero(mesh.boundary_vertices)
    if len(bnd) == 0 or (opts.occluder_margin <= 0 and not opts.border_occludes):
        return out
    k = frame.intrinsics
    v = mesh.vertices[bnd]
    z = v[:, 2]
    cols = np.rint(k.fx * v[:, 0] / z + k.cx).astype(np.int64)
    rows = np.rint(k.fy * v[:, 1] / z + k.cy).astype(np.int64)
    h, w = frame.depth.shape
    reach = max(2, math.ceil(opts.occluder_reach * stride))
    if opts.border_occludes:
        at_border = (rows < reach) | (cols < reach) | (rows >= h - reach) | (cols >= w - reach)
        out[bnd[at_border]] = True
    if opts.occluder_margin > 0:
        # A 9 × 9 sample of the window is enough: an occluder thinner than a quarter of the
        # reach (a few pixels) does not hide enough of the object to matter.
        off = np.unique(np.rint(np.linspace(-reach, reach, 9)).astype(np.int64))
        nearest = nearest_other_kernel()(frame.depth, mask, rows, cols, off)
        margin = np.maximum(opts.occluder_margin, opts.occluder_rel * z)
        front = z
        if opts.occluder_below_mesh:
            front = np.minimum(z, _nearest_mesh_depth(mesh, k, bnd, rows, cols, reach))
        out[bnd[nearest < front - margin]] = True
    return out
