"""Nearest neighbours, closest points on a surface, rigid and affine fits."""

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from tcmap_cli.mapping.nn import (
    augmented,
    build_tree,
    knn_3d,
    local_argmax,
    nn_3d,
    nn_brute,
    nn_local,
)
from tcmap_cli.mapping.rigid import affine_fit, icp, kabsch
from tcmap_cli.mapping.surface import mesh_neighbours, project_to_surface, vertex_faces
from tcmap_cli.mesh import Mesh
from tests.conftest import make_grid


@pytest.mark.parametrize(("m", "n", "d"), [(10, 7, 3), (600, 520, 17), (300, 1000, 40)])
def test_brute_nn_matches_kdtree(m, n, d):
    rng = np.random.default_rng(m)
    q, p = rng.standard_normal((m, d)), rng.standard_normal((n, d))
    _, ref = cKDTree(p).query(q)
    assert np.mean(nn_brute(q, p) == ref) > 0.999  # float32 distances: ties only


def test_3d_tree_finds_what_ckdtree_finds():
    # The hot path's tree (pykdtree where installed): exact, same neighbours and distances,
    # also for strided float32 queries.
    rng = np.random.default_rng(3)
    p = rng.random((700, 3))
    q = rng.random((900, 6)).astype(np.float32)[:, ::2]
    ref_d, ref_i = cKDTree(p).query(q.astype(np.float64), k=3)
    dist, idx = knn_3d(q, p, 3, build_tree(p))
    np.testing.assert_array_equal(idx, ref_i)
    np.testing.assert_allclose(dist, ref_d, rtol=1e-12)
    assert idx.dtype == np.int64 and dist.dtype == np.float64
    np.testing.assert_array_equal(nn_3d(q, p), ref_i[:, 0])


def test_knn_k1_shape():
    dist, idx = knn_3d(np.zeros((2, 3)), np.eye(3), 1)
    assert dist.shape == idx.shape == (2, 1)


def test_projection_onto_wavy_surface():
    v, f = make_grid(30, 20, 0.3, 0.2)
    v[:, 2] = 0.02 * np.sin(10 * v[:, 0])
    mesh = Mesh(v, f)
    rng = np.random.default_rng(1)
    # Points on the surface (random barycentric points of random faces), lifted off it.
    fi = rng.integers(0, mesh.n_faces, 200)
    w = rng.dirichlet([1, 1, 1], 200)
    on = np.einsum("pk,pkd->pd", w, v[f[fi]])
    normal = mesh.face_normals_scaled[fi]
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    sp = project_to_surface(mesh, on + 1e-4 * normal)
    np.testing.assert_allclose(sp.points, on, atol=2e-6)
    np.testing.assert_allclose(sp.weights.sum(axis=1), 1.0)
    np.testing.assert_allclose(sp.interpolate(v), sp.points, atol=1e-12)
    assert (sp.weights >= 0).all()


def _closest_point_on_triangle(q, a, b, c):
    """Exact closest point of q on triangle abc (Ericson, Real-Time Collision Detection 5.1.5)."""
    ab, ac, ap = b - a, c - a, q - a
    d1, d2 = ab @ ap, ac @ ap
    if d1 <= 0 and d2 <= 0:
        return a
    bp = q - b
    d3, d4 = ab @ bp, ac @ bp
    if d3 >= 0 and d4 <= d3:
        return b
    vc = d1 * d4 - d3 * d2
    if vc <= 0 and d1 >= 0 and d3 <= 0:
        return a + d1 / (d1 - d3) * ab
    cp = q - c
    d5, d6 = ab @ cp, ac @ cp
    if d6 >= 0 and d5 <= d6:
        return c
    vb = d5 * d2 - d1 * d6
    if vb <= 0 and d2 >= 0 and d6 <= 0:
        return a + d2 / (d2 - d6) * ac
    va = d3 * d6 - d5 * d4
    if va <= 0 and (d4 - d3) >= 0 and (d5 - d6) >= 0:
        return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b)
    denom = 1.0 / (va + vb + vc)
    return a + ab * vb * denom + ac * vc * denom


def test_projection_matches_exhaustive_closest_point():
    v, f = make_grid(12, 9, 0.3, 0.2)
    v[:, 2] = 0.03 * np.sin(12 * v[:, 0]) * np.cos(9 * v[:, 1])
    mesh = Mesh(v, f)
    rng = np.random.default_rng(4)
    q = rng.uniform([0.02, 0.02, -0.01], [0.28, 0.18, 0.01], (150, 3))
    sp = project_to_surface(mesh, q)
    exact = np.array(
        [min((_closest_point_on_triangle(p, *v[t]) for t in f), key=lambda c, p=p: ((c - p) ** 2).sum())
         for p in q]
    )  # fmt: skip
    d_ours = np.linalg.norm(sp.points - q, axis=1)
    d_exact = np.linalg.norm(exact - q, axis=1)
    # Searched around the 2 nearest vertices only: never closer than the truth, and equal
    # (to rounding) for almost every query on this gently curved surface.
    assert (d_ours >= d_exact - 1e-12).all()
    assert np.mean(np.abs(d_ours - d_exact) < 1e-9) > 0.95
    np.testing.assert_allclose(sp.interpolate(v), sp.points, atol=1e-12)


def test_vertex_faces_padding():
    mesh = Mesh(*make_grid(3, 3))
    inc = vertex_faces(mesh)
    for vid in range(mesh.n_vertices):
        faces = inc[vid][inc[vid] >= 0]
        np.testing.assert_array_equal(faces, np.flatnonzero((mesh.faces == vid).any(axis=1)))


def test_kabsch_icp_and_affine_recover_motion():
    rng = np.random.default_rng(2)
    pts = rng.uniform(-0.1, 0.1, (300, 3)) * [1.0, 0.6, 0.2]
    r = Rotation.from_rotvec([0.05, -0.1, 0.08]).as_matrix()
    t = np.array([0.01, -0.02, 0.015])
    moved = pts @ r.T + t
    fit = kabsch(pts, moved)
    np.testing.assert_allclose(fit.rotation, r, atol=1e-10)
    np.testing.assert_allclose(fit.translation, t, atol=1e-10)
    fit = icp(pts, moved[rng.permutation(300)], iterations=60)
    np.testing.assert_allclose(fit.apply(pts), moved, atol=1e-6)
    a = np.diag([1.2, 1.0, 0.9]) @ r
    fit = affine_fit(pts, pts @ a.T + t)
    np.testing.assert_allclose(fit.rotation, a, atol=1e-10)


def test_oriented_normals_outward_when_closed_towards_camera_when_open():
    from tcmap_cli.mapping.rigid import oriented_normals
    from tcmap_cli.sim.shapes import beam

    b = beam(0.2, 0.04, 0.03, 0.01)
    v = b.vertices + [0.0, 0.0, 0.5]  # in front of a camera at the origin
    for faces in (b.faces, b.faces[:, ::-1]):  # either winding
        n = oriented_normals(Mesh(v, faces))
        assert np.mean(np.einsum("pd,pd->p", n, v - v.mean(axis=0)) > 0) > 0.95  # outwards
    g, f = make_grid(10, 8, 0.2, 0.1)
    g = g + [0.0, 0.0, 0.5]
    for faces in (f, f[:, ::-1]):
        n = oriented_normals(Mesh(g, faces))
        assert np.all(n[:, 2] < -0.99)  # a view: towards the camera (−z)


def _by_distance(xyz, k):
    """(n, k) table: every point's k nearest points in 3-D, itself first."""
    _, idx = cKDTree(xyz).query(xyz, k)
    return np.ascontiguousarray(idx.astype(np.int64))


@pytest.mark.parametrize(("m", "n", "d"), [(40, 30, 3), (300, 200, 24)])
def test_local_search_over_the_whole_set_is_brute_force(m, n, d):
    # K = n: the first neighbourhood holds every point, so the best is the global best, and the
    # second search (centred there, itself first) stops. Any guess will do.
    rng = np.random.default_rng(m)
    q, p = rng.standard_normal((m, d)), rng.standard_normal((n, d))
    table = _by_distance(rng.random((n, 3)), n)
    guess = rng.integers(0, n, m)
    _, ref = cKDTree(p).query(q)
    assert np.mean(nn_local(q, p, guess, table) == ref) > 0.999  # float32 distances: ties only
    qa, pa = augmented(q, p)
    idx, passed = local_argmax(qa, pa, d + 1, guess, table)
    assert passed
    np.testing.assert_array_equal(idx, nn_local(q, p, guess, table))


def test_local_search_walks_to_the_nearest_point_from_a_far_guess():
    # Points on a bent sheet; features = the positions: the descent over the 16 nearest must end
    # at the true nearest point even when it starts half the sheet away.
    v, _ = make_grid(30, 30, 1.0)
    xyz = v + np.c_[np.zeros((len(v), 2)), 0.2 * v[:, :1] ** 2]
    rng = np.random.default_rng(5)
    queries = xyz[rng.integers(0, len(xyz), 400)] + 0.01 * rng.standard_normal((400, 3))
    guess = rng.integers(0, len(xyz), 400)
    table = _by_distance(xyz, 16)
    np.testing.assert_array_equal(nn_local(queries, xyz, guess, table), nn_brute(queries, xyz))


def test_local_search_falls_back_to_brute_force():
    # One search per row from a far guess: every row whose best is not its guess is searched
    # among all points, so the result is still the nearest point.
    xyz, _ = make_grid(20, 20, 1.0)
    rng = np.random.default_rng(6)
    queries = xyz[rng.integers(0, len(xyz), 200)] + 0.01 * rng.standard_normal((200, 3))
    qa, pa = augmented(queries, xyz)
    guess = np.zeros(200, dtype=np.int64)
    idx, passed = local_argmax(qa, pa, 4, guess, _by_distance(xyz, 8), rounds=1)
    assert passed
    np.testing.assert_array_equal(idx, nn_brute(queries, xyz))


def test_checked_rows_catch_a_search_stuck_in_the_wrong_part():
    # Two sheets 1 m apart: a neighbourhood never reaches the other one, so rows guessed on
    # the wrong sheet stay there; the rows searched among all points too reveal it.
    xyz, _ = make_grid(10, 10, 1.0)
    pts = np.concatenate([xyz, xyz + [0.0, 0.0, 1.0]])
    rng = np.random.default_rng(7)
    queries = pts[100 + rng.integers(0, 100, 64)] + 0.01 * rng.standard_normal((64, 3))
    qa, pa = augmented(queries, pts)
    guess = rng.integers(0, 100, 64)  # all on the first sheet
    table = _by_distance(pts, 8)
    stuck, passed = local_argmax(qa, pa, 4, guess, table, check_every=0)
    assert passed and np.all(stuck < 100)  # unchecked: wrong, and nothing says so
    idx, passed = local_argmax(qa, pa, 4, guess, table)
    assert not passed
    np.testing.assert_array_equal(idx, nn_brute(queries, pts))


def test_mesh_neighbours_put_each_vertex_first():
    v0, f0 = make_grid(6, 5, 1.0)
    v = np.concatenate([v0, v0[[0, 1, 6]]])  # three duplicated vertices
    f = np.concatenate([f0, [[30, 31, 32]]])
    mesh = Mesh(v, f)
    table = mesh_neighbours(mesh, 7)
    assert table.shape == (33, 7) and table.dtype == np.int64
    np.testing.assert_array_equal(table[:, 0], np.arange(33))
    assert all(len(set(row)) == 7 for row in table)
    assert table[30, 1] == 0 and table[0, 1] == 30  # the twin comes next
    assert mesh_neighbours(mesh, 7) is table  # cached per mesh
    ref, _ = cKDTree(v).query(v, 7)  # the same distances (the grid has ties)
    np.testing.assert_allclose(np.linalg.norm(v[table] - v[:, None], axis=2), ref, atol=1e-12)
