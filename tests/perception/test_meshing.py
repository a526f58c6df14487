"""Grid meshing: size, geometry against the analytic surface, mesh quality, skips."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tcmap_cli.errors import FrameSkipped, InputError
from tcmap_cli.perception import MeshOptions, mask_coverage, mesh_from_depth
from tests.io.scene import WALL_DEPTH_M, make_frame


def _truth_mask(frame):
    return np.any(frame.color != 128, axis=2)


def _surface_depth(frame, u, v):
    """Analytic depth of the scene's sheet at pixel (u, v) (tests/io/scene.py)."""
    w, h = frame.width, frame.height
    x = (u - w / 2) / (w / 2)
    y = (v - h / 2) / (h / 2)
    bend = 0.05 + 0.02 * frame.index
    return 0.8 - bend * (1 - x**2) + 0.03 * y


def _quality(mesh):
    f = mesh.faces
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    v = mesh.vertices[f]
    lengths = np.linalg.norm(v - np.roll(v, 1, axis=1), axis=2)
    # radius ratio style quality: 4√3·area / Σ l²  (1 for equilateral)
    q = 4 * np.sqrt(3) * mesh.face_areas / (lengths**2).sum(axis=1)
    return counts, q


@pytest.mark.parametrize("nodes", [150, 500, 1500])
def test_vertex_count_within_15_percent_and_geometry(nodes):
    frame = make_frame(2, 320, 240)
    mesh = mesh_from_depth(frame, _truth_mask(frame), MeshOptions(nodes=nodes))
    assert abs(mesh.n_vertices - nodes) <= 0.15 * nodes
    k = frame.intrinsics
    x, y, z = mesh.vertices.T
    u = k.fx * x / z + k.cx
    v = k.fy * y / z + k.cy
    assert np.allclose(u, np.round(u), atol=1e-6) and np.allclose(v, np.round(v), atol=1e-6)
    # median-of-window depth on a smooth sheet: within a few mm of the analytic surface
    err = np.abs(z - _surface_depth(frame, u, v))
    assert np.max(err) < 2e-3 and np.median(err) < 5e-4  # depth is quantised to 1 mm


def test_mesh_quality_single_component_oriented_towards_camera():
    frame = make_frame(1, 640, 480)
    mesh = mesh_from_depth(frame, _truth_mask(frame), MeshOptions())
    assert mesh.n_components == 1
    counts, q = _quality(mesh)
    assert counts.max() <= 2  # every edge borders at most two faces
    assert np.median(q) > 0.85 and q.min() > 0.75  # right-isoceles grid triangles: 0.866
    assert (mesh.face_areas > 0).all()
    normals = mesh.face_normals_scaled
    assert (normals[:, 2] < 0).all()  # counter-clockwise seen from the camera
    # the sheet's area: within 10 % of the mask's back-projected area (boundary shrinks ≤ 1 stride)
    k = frame.intrinsics
    z = frame.depth[_truth_mask(frame)]
    pixel_area = (z / k.fx) * (z / k.fy)
    assert 0.92 < mesh.area / pixel_area.sum() < 1.0


def test_depth_discontinuity_is_cut_and_largest_part_kept():
    frame = make_frame(0, 320, 240)
    depth = frame.depth.copy()
    depth[:, :110] = WALL_DEPTH_M  # the left part of the sheet jumps back to the wall
    jumped = replace(frame, depth=depth)
    mask = _truth_mask(frame)
    mesh = mesh_from_depth(jumped, mask, MeshOptions(nodes=400))
    z = mesh.vertices[:, 2]
    assert z.max() < 1.0  # only the near part survives, no triangle bridges the jump
    assert mesh.n_components == 1


def _grazing_frame(slope_deg=83.0):
    """A flat object at 0.8 m whose middle columns (300–329) turn to ``slope_deg`` against the
    image plane and go on flat, farther back: one surface, with a grazing strip."""
    from tcmap_cli.io.frames import CameraIntrinsics, RgbdFrame

    h, w = 480, 640
    k = CameraIntrinsics(600.0, 600.0, w / 2, h / 2, w, h)
    mask = np.zeros((h, w), dtype=bool)
    mask[150:330, 150:490] = True
    # dz per pixel column = tan(slope) × the in-plane size of a pixel (z / f), integrated
    rate = np.tan(np.radians(slope_deg)) / k.fx
    z = np.full(w, 0.8)
    for c in range(300, 330):
        z[c + 1 :] = z[c] * (1 + rate)  # each column's step grows with its depth
    depth = np.full((h, w), 2.0, dtype=np.float32)
    depth[mask] = np.broadcast_to(z[None, :], (h, w))[mask]
    color = np.zeros((h, w, 3), dtype=np.uint8)
    color[mask] = (235, 80, 20)
    return RgbdFrame(0, 0.0, color, depth, k, "cam"), mask


def test_a_strip_turning_to_a_grazing_angle_keeps_the_surface_in_one_piece():
    frame, mask = _grazing_frame(83.0)
    strict = mesh_from_depth(frame, mask, MeshOptions(grazing_slope_deg=0.0))
    kept = mesh_from_depth(frame, mask, MeshOptions())
    z_strict, z_kept = strict.vertices[:, 2], kept.vertices[:, 2]
    # At 80° the strip splits the surface and only one side is kept ...
    assert z_strict.max() - z_strict.min() < 0.2
    # ... while the default meshes it again at 86°: both sides, one piece.
    assert z_kept.min() < 0.81 and z_kept.max() > 1.0 and kept.n_components == 1
    assert kept.area > 1.5 * strict.area


def test_a_step_steeper_than_the_grazing_limit_stays_cut():
    frame, mask = _grazing_frame(88.0)
    mesh = mesh_from_depth(frame, mask, MeshOptions())
    z = mesh.vertices[:, 2]
    assert z.max() - z.min() < 0.2 and mesh.n_components == 1


def test_mask_coverage_drops_where_the_mask_has_no_depth():
    frame = make_frame(0, 320, 240)
    mask = _truth_mask(frame)
    n = int(mask.sum())
    full = mesh_from_depth(frame, mask, MeshOptions(nodes=400))
    assert 0.85 < mask_coverage(full, frame.intrinsics, n) <= 1.0
    # Depth lost on the upper 70 % of the object's rows (a surface turned to a grazing angle):
    # the mesh is a strip, its coverage of the whole mask about 0.3.
    rows = np.flatnonzero(mask.any(axis=1))
    cut = rows[0] + int(0.7 * (rows[-1] - rows[0]))
    depth = frame.depth.copy()
    depth[:cut] = np.nan
    part = mesh_from_depth(replace(frame, depth=depth), mask, MeshOptions(nodes=400))
    assert 0.2 < mask_coverage(part, frame.intrinsics, n) < 0.35
    assert mask_coverage(part, frame.intrinsics, 0) == 0.0


def test_small_object_gives_what_it_has():
    frame = make_frame(0, 32, 24)
    mesh = mesh_from_depth(frame, _truth_mask(frame), MeshOptions(nodes=2000))
    assert 30 <= mesh.n_vertices < 2000


def test_skips_with_reasons():
    frame = make_frame(0)
    mask = _truth_mask(frame)
    with pytest.raises(FrameSkipped, match="empty mask: no pixel matched the object colour"):
        mesh_from_depth(frame, np.zeros_like(mask), MeshOptions())
    zero = replace(frame, depth=np.full_like(frame.depth, np.nan))
    with pytest.raises(FrameSkipped, match=r"no valid depth inside the mask \(\d+ mask pixels, 0"):
        mesh_from_depth(zero, mask, MeshOptions())
    tiny = np.zeros_like(mask)
    tiny[60:63, 80:83] = True
    with pytest.raises(FrameSkipped, match=r"no usable mesh: \d+ vertices .*need 30"):
        mesh_from_depth(frame, tiny, MeshOptions())
    with pytest.raises(InputError, match="mask shape"):
        mesh_from_depth(frame, mask[:10], MeshOptions())


def test_bad_options():
    with pytest.raises(InputError, match="--nodes 3: must be in 30–20000"):
        MeshOptions(nodes=3)
    with pytest.raises(InputError, match="--nodes 10000000: must be in 30–20000"):
        MeshOptions(nodes=10_000_000)
    with pytest.raises(InputError, match=r"--nodes 40: below min_vertices \(50\)"):
        MeshOptions(nodes=40, min_vertices=50)
    with pytest.raises(InputError, match=r"stride 0\.5: must be >= 1 pixel"):
        MeshOptions(stride=0.5)
    with pytest.raises(InputError, match=r"grazing slope 95\.0: must be 0 \(off\) or in"):
        MeshOptions(grazing_slope_deg=95.0)


def test_cotangent_spectrum_matches_a_fine_mesh():
    """The ≈500-vertex mesh feeds a cotangent-Laplacian eigensolver: its area-normalised
    eigenvalues match those of an 8000-vertex mesh of the same surface (the coarse boundary
    shrinks by up to a stride, hence the area normalisation)."""
    import igl
    import scipy.sparse.linalg as sla

    frame = make_frame(2, 640, 480)
    mask = _truth_mask(frame)

    def spectrum(nodes):
        m = mesh_from_depth(frame, mask, MeshOptions(nodes=nodes))
        lap = -igl.cotmatrix(m.vertices, m.faces)
        mass = igl.massmatrix(m.vertices, m.faces, igl.MASSMATRIX_TYPE_VORONOI)
        w = np.sort(sla.eigsh(lap, 10, M=mass, sigma=-1e-2, which="LM")[0])
        return w * m.area

    coarse, fine = spectrum(500), spectrum(8000)
    assert abs(coarse[0]) < 1e-6 and (coarse[1:] > 0).all()
    np.testing.assert_allclose(coarse[1:6], fine[1:6], rtol=0.03)
    np.testing.assert_allclose(coarse[1:], fine[1:], rtol=0.06)


def _occluded_frame(bar_cols=(300, 340), object_cols=(200, 450)):
    """A flat object at 0.8 m (cols 200–449, rows 150–329) over a 1.2 m background, with a
    nearer bar (0.6 m, not the object's colour) across it, and the object reaching the
    image's bottom border in cols 420–449."""
    from tcmap_cli.io.frames import CameraIntrinsics, RgbdFrame

    h, w = 480, 640
    depth = np.full((h, w), 1.2, dtype=np.float32)
    mask = np.zeros((h, w), dtype=bool)
    mask[150:330, object_cols[0] : object_cols[1]] = True
    mask[330:, 420:450] = True  # a strip running out of the image at the bottom
    depth[mask] = 0.8
    bar = np.zeros((h, w), dtype=bool)
    bar[100:300, bar_cols[0] : bar_cols[1]] = True
    depth[bar] = 0.6
    mask &= ~bar
    color = np.zeros((h, w, 3), dtype=np.uint8)
    color[mask] = (235, 80, 20)
    k = CameraIntrinsics(600.0, 600.0, w / 2, h / 2, w, h)
    return RgbdFrame(0, 0.0, color, depth, k, "cam"), mask


def test_occlusion_edges_are_told_from_the_objects_own_edges():
    frame, mask = _occluded_frame()
    mesh = mesh_from_depth(frame, mask, MeshOptions(nodes=600))
    occ = mesh.occlusion_boundary
    assert occ is not None and occ.shape == (mesh.n_vertices,)
    b = mesh.boundary_vertices
    assert not (occ & ~b).any()  # only boundary vertices are ever flagged
    k = frame.intrinsics
    v = mesh.vertices
    u = k.fx * v[:, 0] / v[:, 2] + k.cx
    row = k.fy * v[:, 1] / v[:, 2] + k.cy
    beside_bar = b & (row < 300) & (np.abs(u - 300) < 12) | b & (row < 300) & (np.abs(u - 340) < 12)
    beside_bar |= b & (row > 290) & (row < 312) & (u > 295) & (u < 345)
    at_border = b & (row > 470)
    own = b & ~beside_bar & ~at_border
    assert occ[beside_bar].mean() > 0.9
    assert occ[at_border].all()
    assert not occ[own & (row < 460)].any()  # silhouette against the farther background
    no_border = mesh_from_depth(frame, mask, MeshOptions(nodes=600, border_occludes=False))
    assert not no_border.occlusion_boundary[no_border.vertices[:, 1] / no_border.vertices[:, 2]
                                            * k.fy + k.cy > 470].any()  # fmt: skip
    off = mesh_from_depth(frame, mask, MeshOptions(nodes=600, occluder_margin=0.0,
                                                    border_occludes=False))  # fmt: skip
    assert not off.occlusion_boundary.any()


def test_occlusion_flag_survives_submesh_and_transform():
    frame, mask = _occluded_frame()
    mesh = mesh_from_depth(frame, mask, MeshOptions(nodes=300))
    keep = np.ones(mesh.n_faces, dtype=bool)
    keep[: mesh.n_faces // 3] = False
    sub = mesh.submesh(keep)
    used = np.unique(mesh.faces[keep])
    np.testing.assert_array_equal(sub.occlusion_boundary, mesh.occlusion_boundary[used])
    moved = mesh.transformed(np.eye(3), [0.1, 0, 0])
    np.testing.assert_array_equal(moved.occlusion_boundary, mesh.occlusion_boundary)


def _median_reference(depth, valid, rr, cc, window):
    """The vectorised gather the compiled depth median replaced."""
    h = window // 2
    off = np.arange(-h, h + 1)
    r = np.clip(rr[:, None, None] + off[None, :, None], 0, depth.shape[0] - 1)
    c = np.clip(cc[:, None, None] + off[None, None, :], 0, depth.shape[1] - 1)
    r = np.broadcast_to(r, (len(rr), len(off), len(off))).reshape(len(rr), -1)
    c = np.broadcast_to(c, (len(rr), len(off), len(off))).reshape(len(rr), -1)
    vals = np.where(valid[r, c], depth[r, c], np.inf)
    vals.sort(axis=1)
    k = valid[r, c].sum(axis=1)
    lo = vals[np.arange(len(rr)), (k - 1) // 2]
    hi = vals[np.arange(len(rr)), k // 2]
    return 0.5 * (lo.astype(np.float64) + hi.astype(np.float64))


@pytest.mark.parametrize("window", [3, 5, 7])
def test_compiled_depth_median_equals_the_gathered_one(window):
    from tcmap_cli.perception.meshing import _sample_depth

    rng = np.random.default_rng(window)
    depth = rng.uniform(0.4, 1.2, (60, 80)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.3] = np.nan
    depth[:, :3] = 0.7  # repeated values: ties
    valid = np.isfinite(depth) & (rng.random(depth.shape) < 0.8)
    rr, cc = np.nonzero(valid)  # every sample pixel is valid; edges and corners included
    got = _sample_depth(depth, valid, rr.astype(np.int64), cc.astype(np.int64), window)
    np.testing.assert_array_equal(got, _median_reference(depth, valid, rr, cc, window))


def test_compiled_nearest_mesh_depth_equals_a_kd_tree_search():
    from scipy.spatial import cKDTree

    from tcmap_cli.perception.meshing import _nearest_mesh_depth

    frame = make_frame(1, 640, 480)
    mesh = mesh_from_depth(frame, _truth_mask(frame), MeshOptions(nodes=400))
    k = frame.intrinsics
    v = mesh.vertices
    pix = np.column_stack([k.fx * v[:, 0] / v[:, 2] + k.cx, k.fy * v[:, 1] / v[:, 2] + k.cy])
    bnd = np.flatnonzero(mesh.boundary_vertices)
    cols, rows = np.rint(pix[bnd]).astype(np.int64).T
    for reach in (2, 9, 40):
        near = cKDTree(pix).query_ball_point(np.column_stack([cols, rows]).astype(float), r=reach)
        want = np.array([v[i, 2].min() if i else v[b, 2] for i, b in zip(near, bnd, strict=True)])
        got = _nearest_mesh_depth(mesh, k, bnd, rows, cols, reach)
        np.testing.assert_array_equal(got, want)
