"""The strain fit of an isometric sequence, in a frame without an occlusion edge.

Interior matches count along the surface normal, and the strain term costs nothing for a
motion that keeps every edge length: a slide of the surface along itself (a flat sheet moving
in its plane, a U turning about its own axis) is seen only by the object's own edges. When no
tracked point can pin it there (here: none is known to be on the tracked boundary), the
matches' tangential part, weighted ``isometric_tangential``, is what anchors the slide. And
there the surface's position comes from the closest point of each tracked point on the new
surface (``isometric_closest``), not from its match, which may have slid along it.
"""

from dataclasses import replace

import numpy as np
import pytest

from tcmap_cli.mapping.options import MapperOptions
from tcmap_cli.mapping.track import carry_points
from tcmap_cli.mesh import Mesh
from tcmap_cli.spectral import laplacian_basis

SHIFT = np.array([0.003, 0.0, 0.0])  # m, the sheet's motion in its own plane


def _grid(nx=16, ny=11, h=0.01, depth=0.5):
    x, y = np.meshgrid(np.arange(nx) * h, np.arange(ny) * h)
    v = np.column_stack([x.ravel(), y.ravel(), np.full(nx * ny, depth)])
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    return Mesh(v, np.concatenate([np.column_stack([a, b, d]), np.column_stack([a, d, c])]))


def _carry(tau):
    """Mean in-plane move of the interior tracked points when the sheet slides by SHIFT."""
    prev = _grid()
    moved = Mesh(prev.vertices + SHIFT, prev.faces)  # matched vertex by vertex (pim = id)
    basis = laplacian_basis(prev, 12)
    m = prev.n_vertices
    out = carry_points(
        prev.vertices, basis.evecs, basis.mass, np.ones(m, bool), moved,
        np.arange(m, dtype=np.int64), basis.evecs, np.eye(12),
        replace(MapperOptions(), smooth_modes=10, boundary_weight=0.0, hidden_edge=0.5,
                hidden_far=2.0, strain_weight=10.0, isometric_tangential=tau,
                isometric_closest=False, hidden_max_speed=0.0),
        edges=prev.edges, own_boundary=np.zeros(m, bool), always_strain=True,
    )  # fmt: skip
    inner = ~prev.boundary_vertices
    return (out.points - prev.vertices)[inner].mean(axis=0)


def test_without_the_tangential_part_the_slide_is_not_seen():
    move = _carry(0.0)
    assert abs(move[0]) < 0.2 * SHIFT[0]


@pytest.mark.parametrize("tau", [0.01, 0.03, 0.1])
def test_a_little_of_the_tangential_part_anchors_the_slide(tau):
    move = _carry(tau)
    np.testing.assert_allclose(move, SHIFT, atol=0.1 * SHIFT[0])


def _arc(nx=21, ny=9, h=0.01, radius=0.1, depth=0.5):
    """A cylinder arc (axis along y), convex towards the camera, on an h-spaced grid."""
    u, y = np.meshgrid((np.arange(nx) - nx // 2) * h, np.arange(ny) * h)
    v = np.column_stack([radius * np.sin(u.ravel() / radius), y.ravel(),
                         depth + radius * (1 - np.cos(u.ravel() / radius))])  # fmt: skip
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    return Mesh(v, np.concatenate([np.column_stack([a, b, d]), np.column_stack([a, d, c])])), nx


@pytest.mark.parametrize("closest", [False, True])
def test_the_surface_under_a_point_not_its_slid_match_says_where_the_surface_is(closest):
    """The arc moves 2 mm away from the camera; every match slid 3 cm along it.

    The match's normal part is then off by the arc's sagitta over 3 cm (≈ 4.5 mm); the closest
    point of X(k−1) on the new surface gives the 2 mm.
    """
    from tcmap_cli.mapping.track import _occluded_fit

    prev, nx = _arc()
    depth_move = np.array([0.0, 0.0, 0.002])
    moved = Mesh(prev.vertices + depth_move, prev.faces)
    m = prev.n_vertices
    col = np.arange(m) % nx
    pim = np.where(col + 3 < nx, np.arange(m) + 3, np.arange(m))  # slid 3 columns along the arc
    basis = laplacian_basis(prev, 12)
    disp = _occluded_fit(prev.vertices, basis.evecs[:, :10], basis.mass, moved, pim,
                         np.zeros(m, bool), prev.edges, 10.0, 0.03, closest)  # fmt: skip
    n = prev.vertex_normals
    inner = ~prev.boundary_vertices & (col + 3 < nx)
    normal_err = np.abs(np.einsum("md,md->m", disp - depth_move, n))[inner]
    if closest:  # measured 0.3 mm (the 10-mode field of the slide and the move)
        assert np.median(normal_err) < 6e-4
    else:  # measured 2.9 mm
        assert np.median(normal_err) > 2e-3


def _carry_subset(track_fit_points):
    """Moves of the points carried by the strain fit, every third point with a match to fit.

    The arc bends (radius 10 → 8 cm, edge lengths kept) and moves by SHIFT.
    """
    prev, _ = _arc()
    bent, _ = _arc(radius=0.08)
    moved = Mesh(bent.vertices + SHIFT, prev.faces)
    basis = laplacian_basis(prev, 12)
    m = prev.n_vertices
    with_data = np.arange(m) % 3 == 0  # the tracking's matched subset (others: weight 0)
    out = carry_points(
        prev.vertices, basis.evecs, basis.mass, with_data, moved,
        np.arange(m, dtype=np.int64), basis.evecs, np.eye(12),
        replace(MapperOptions(), smooth_modes=10, hidden_max_speed=0.0,
                track_fit_points=track_fit_points),
        edges=prev.edges, own_boundary=prev.boundary_vertices, always_strain=True, seed=3,
    )  # fmt: skip
    truth = moved.vertices - prev.vertices
    return out.points - prev.vertices, truth


def test_the_fit_on_the_matched_rows_and_an_edge_subset_moves_points_as_the_full_fit():
    """Above ``track_fit_points`` the fit uses the rows with data and a share of the edges."""
    full, truth = _carry_subset(0)  # every row and edge
    sub, _ = _carry_subset(50)  # 189 points: the 63 matched rows, a third of the edges
    err_full = np.linalg.norm(full - truth, axis=1)
    err_sub = np.linalg.norm(sub - truth, axis=1)
    # measured: moves 4.1 mm (median), error of the full fit 0.46 mm, of the subset's 0.41 mm
    assert np.median(err_full) < 0.2 * np.median(np.linalg.norm(truth, axis=1))
    assert np.median(err_sub) < 1.2 * np.median(err_full) + 1e-4


def test_the_fit_subset_keeps_the_rows_with_data_and_edges_in_proportion():
    from tcmap_cli.mapping.track import _fit_subset

    w = np.where(np.arange(1000) % 5 == 0, 1.0, 0.0)
    i = np.arange(1000)
    edges = np.concatenate([np.column_stack([i, (i + s) % 1000]) for s in (1, 2, 3)])
    rows, sub = _fit_subset(w, edges, 500, seed=1)
    assert rows is not None
    np.testing.assert_array_equal(rows, np.flatnonzero(w))
    assert len(sub) == 600 and len(np.unique(sub, axis=0)) == 600
    assert _fit_subset(w, edges, 1000, seed=1)[0] is None  # small enough: everything
    assert _fit_subset(np.zeros(1000), edges, 500, seed=1)[0] is None  # no data: everything


def test_the_fit_on_the_rows_with_data_is_the_full_fit():
    """Rows of weight 0 add nothing to the normal equations: dropping them is exact."""
    from tcmap_cli.mapping.track import aperture_fit

    prev, _ = _arc()
    m = prev.n_vertices
    rng = np.random.default_rng(0)
    phi = laplacian_basis(prev, 8).evecs
    w = np.where(np.arange(m) % 4 == 0, 1e-4, 0.0)
    values = rng.normal(scale=1e-3, size=(m, 3))
    metric = np.tile(np.eye(3), (m, 1, 1))
    full = aperture_fit(phi, w, values, metric, prev.vertices, prev.edges, 10.0)
    rows = np.flatnonzero(w > 0)
    part = aperture_fit(phi, w[rows], values[rows], metric[rows], prev.vertices, prev.edges,
                        10.0, rows)  # fmt: skip
    np.testing.assert_allclose(part, full, rtol=1e-9, atol=1e-12)
