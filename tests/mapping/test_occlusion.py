"""A sheet sliding under a wall: occlusion edges make the tracking follow the material.

A 30 × 20 cm grid slides 6 mm per frame along x towards a wall at x = 0.3 m; material beyond
the wall is out of sight. Each frame's retrieved mesh is the visible part re-sampled on a fresh
1 cm lattice (as a camera would), so vertices do not follow the material. Without knowing which
edge is the wall, the retrieved part is matched as a shrinking sheet (each edge onto an edge)
and the tracked points stay behind their material; with the wall's edge flagged as an
occlusion edge they slide with it and the points that went under the wall are flagged hidden.
"""

import itertools

import numpy as np
import pytest

from tcmap_cli.mapping import MapperOptions, TargetModel, TimeConsistentMapper
from tcmap_cli.mapping.tc import _limit_hidden_moves
from tcmap_cli.mapping.track import aperture_fit
from tcmap_cli.mesh import Mesh

WIDTH, HEIGHT, WALL, STEP, DEPTH = 0.3, 0.2, 0.3, 0.006, 0.5
FRAMES = 12


def _lattice(x0, x1, h=0.01):
    nx = round((x1 - x0) / h) + 1
    ny = round(HEIGHT / h) + 1
    x, y = np.meshgrid(np.linspace(x0, x1, nx), np.linspace(0, HEIGHT, ny))
    v = np.column_stack([x.ravel(), y.ravel(), np.full(nx * ny, DEPTH)])
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    return v, np.concatenate([np.column_stack([a, b, d]), np.column_stack([a, d, c])])


def _frame(k, flag):
    v, f = _lattice(k * STEP, min(WALL, WIDTH + k * STEP))
    mesh = Mesh(v, f)
    return Mesh(v, f, mesh.boundary_vertices & (v[:, 0] > WALL - 1e-9)) if flag else mesh


def _slide(flag, **opts):
    """Tracking error (visible points, √area) and hidden flags after FRAMES frames."""
    tv, tf = _lattice(0.0, WIDTH, 0.0095)
    # isometric_tol 0: the strain fit only where an occlusion edge is seen (the grid is
    # isometric to its target, so by default it would run in every frame)
    mapper = TimeConsistentMapper(Mesh(tv, tf), MapperOptions(**{"isometric_tol": 0.0, **opts}))
    results = [mapper.step(_frame(k, flag)) for k in range(FRAMES)]
    res = results[-1]
    x1 = _frame(0, flag).vertices  # X(1) = the first retrieved vertices
    material = res.tracked_points - [(FRAMES - 1) * STEP, 0, 0]
    err = np.linalg.norm(material - x1, axis=1) / np.sqrt(WIDTH * HEIGHT)
    truly_hidden = x1[:, 0] + (FRAMES - 1) * STEP > WALL + 0.003
    return err, res.visible_mask, truly_hidden, results


@pytest.fixture(scope="module")
def flagged():
    return _slide(True)


def test_unflagged_wall_leaves_the_points_behind():
    err, visible, _, _ = _slide(False)
    assert np.median(err[visible]) > 0.1  # ≈ 4 cm behind after 6.6 cm of sliding


def test_occlusion_edge_lets_the_points_slide_with_the_material(flagged):
    err, visible, truly_hidden, _ = flagged
    assert np.median(err[visible]) < 0.015
    assert np.percentile(err[visible], 90) < 0.02
    assert not (~visible & ~truly_hidden).any()  # no point in view is flagged hidden
    assert (~visible)[truly_hidden].mean() > 0.8  # most that went under are


def test_strain_fit_without_the_flag_trusts_the_wall_as_an_edge():
    err, visible, _, _ = _slide(False, isometric_tol=0.25)
    assert np.median(err[visible]) > 0.08  # the wall's edge pins the grid back


def test_without_the_strain_fit_the_flag_alone_does_not_help():
    err, visible, _, _ = _slide(True, strain_weight=0.0)
    assert np.median(err[visible]) > 0.1


def test_hidden_points_can_keep_their_target_image():
    results = _slide(True, hidden_keep_map=True)[3]
    hidden_seen = 0
    for prev, cur in itertools.pairwise(results):
        hidden = ~cur.visible_mask
        hidden_seen += int(hidden.sum())
        np.testing.assert_array_equal(cur.pi_cur_to_tgt[hidden], prev.pi_cur_to_tgt[hidden])
    assert hidden_seen > 100


def test_aperture_fit_fills_free_directions_from_pinned_points():
    """Only the first column pins x; the strain term carries its motion over the grid."""
    v, f = _lattice(0.0, 0.1, 0.01)
    mesh = Mesh(v, f)
    n = len(v)
    phi = np.column_stack([v[:, 0], v[:, 1], v[:, 0] * v[:, 1]])
    metric = np.tile(np.diag([0.0, 0.0, 1.0]), (n, 1, 1))  # the surface's normal only
    pinned = v[:, 0] < 1e-9
    metric[pinned] = np.eye(3)
    values = np.zeros((n, 3))
    values[pinned, 0] = 0.004
    d = aperture_fit(phi, np.full(n, 1e-4), values, metric, v, mesh.edges, 100.0)
    np.testing.assert_allclose(d[:, 0], 0.004, atol=2e-5)
    np.testing.assert_allclose(d[:, 1:], 0.0, atol=2e-5)


def test_hidden_points_images_move_at_most_the_limit():
    """hidden_max_move cuts a hidden point's far move short; visible points move freely."""
    tv, tf = _lattice(0.0, WIDTH, 0.01)
    target = TargetModel.from_mesh(Mesh(tv, tf))
    scale = np.sqrt(target.mesh.area)  # ≈ 0.245 m
    far = int(np.argmin(np.linalg.norm(tv - [0.25, 0.1, DEPTH], axis=1)))
    start = int(np.argmin(np.linalg.norm(tv - [0.05, 0.1, DEPTH], axis=1)))
    pi_prev = np.array([start, start, start])
    pi = np.array([far, far, start + 1])
    visible = np.array([False, True, False])
    out = _limit_hidden_moves(pi, pi_prev, visible, target, 0.1)
    aim = tv[start] + [0.1 * scale, 0.0, 0.0]  # 0.1 √area towards the far image
    assert np.linalg.norm(tv[out[0]] - aim) < 0.0075  # the lattice vertex nearest the aim
    assert out[1] == far and out[2] == start + 1  # visible, and hidden but near: unchanged


def test_the_limit_holds_over_a_sliding_sequence():
    results = _slide(True, hidden_max_move=0.02)[3]
    y = TargetModel.from_mesh(Mesh(*_lattice(0.0, WIDTH, 0.0095))).vertices
    scale = np.sqrt(WIDTH * HEIGHT)
    for prev, cur in itertools.pairwise(results):
        hidden = ~cur.visible_mask
        moves = np.linalg.norm(y[cur.pi_cur_to_tgt] - y[prev.pi_cur_to_tgt], axis=1) / scale
        assert np.all(moves[hidden] <= 0.02 + 0.0095 / scale)  # the limit + one target edge
