"""Basis tracking (III-B) on its own: the tracked points carried onto the next retrieved mesh."""

import numpy as np
import pytest

from tcmap_cli.mapping import MapperOptions, TargetModel
from tcmap_cli.mapping.basis_tracking import align_basis, subset, track_frame
from tcmap_cli.mapping.tc import frame_basis, map_first_frame
from tcmap_cli.mapping.track import limit_hidden_speed
from tcmap_cli.mesh import Mesh
from tests.conftest import make_grid


def _first(opts):
    v, f = make_grid(22, 16, 0.3, 0.2)
    v[:, 2] = 0.6 + 0.03 * np.sin(6 * v[:, 0])  # a gently curved sheet 0.6 m from the camera
    mesh = Mesh(v, f)
    return mesh, map_first_frame(mesh, TargetModel.from_mesh(mesh, opts), opts)


@pytest.mark.parametrize("tracking", ["smooth", "vertex"])
def test_a_translated_sheet_is_tracked_by_the_translation(tracking):
    opts = MapperOptions(tracking=tracking)
    mesh, prev = _first(opts)
    shift = np.array([0.004, -0.003, 0.002])  # 5 mm: less than half an edge (≈ 14 mm)
    moved = Mesh(mesh.vertices + shift, mesh.faces)
    basis = frame_basis(moved, opts, (prev.retrieved, prev.retrieved_basis))
    tr = track_frame(prev, moved, basis, opts)
    err = np.linalg.norm(tr.carried.points - (prev.tracked_points + shift), axis=1)
    assert np.median(err) < 1e-3 and err.max() < 5e-3, (np.median(err), err.max())
    assert tr.carried.visible.all()
    assert tr.areas.sum() == pytest.approx(moved.area)
    # The aligned basis reproduces the tracked one at the same material (same mesh, moved).
    assert (
        np.abs(tr.carried.basis[:, :10] - prev.basis[:, :10]).max()
        < 0.05 * np.abs(prev.basis).max()
    )


def test_points_carried_off_the_retrieved_surface_are_hidden():
    opts = MapperOptions()
    mesh, prev = _first(opts)
    # The next frame shows only the left 60 % of the sheet, cut by an occluder (perception marks
    # the cut as an occlusion edge): the right part's material left the view, so its points
    # are carried by the smooth field and flagged instead of being pulled onto the new edge.
    x_cut = 0.6 * 0.3 + 1e-9
    keep_v = mesh.vertices[:, 0] <= x_cut
    keep_f = keep_v[mesh.faces].all(axis=1)
    new_index = np.cumsum(keep_v) - 1
    v_cut = mesh.vertices[keep_v]
    cut = Mesh(v_cut, new_index[mesh.faces[keep_f]]).with_occlusion_boundary(
        v_cut[:, 0] > x_cut - 0.01
    )
    basis = frame_basis(cut, opts)
    tr = track_frame(prev, cut, basis, opts)
    far = prev.tracked_points[:, 0] > 0.6 * 0.3 + 0.03  # more than two edges beyond the cut
    assert (~tr.carried.visible[far]).mean() > 0.9
    assert tr.carried.visible[prev.tracked_points[:, 0] < 0.1].all()
    # Nothing moved: the visible points stay put, the hidden ones are carried by the field.
    moved = np.linalg.norm(tr.carried.points - prev.tracked_points, axis=1)
    assert (
        np.median(moved[tr.carried.visible]) < 1e-3 and np.median(moved[~tr.carried.visible]) < 5e-3
    )


def test_alignment_recovers_signs_and_rotations():
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.standard_normal((6, 6)))
    assert np.allclose(align_basis(q.T, "procrustes"), q)
    signs = np.diag([1.0, -1.0, 1.0, -1.0, 1.0, 1.0])
    assert np.array_equal(align_basis(0.9 * signs, "sign"), signs)


def test_subset_is_all_rows_below_its_size_and_fixed_by_its_seed():
    assert subset(100, 200, 3) is None
    assert subset(100, 0, 3) is None
    a, b = subset(1000, 50, 7), subset(1000, 50, 7)
    assert a is not None and b is not None and np.array_equal(a, b)
    assert len(np.unique(a)) == 50 and np.all(np.diff(a) > 0)


def test_hidden_points_move_at_most_a_multiple_of_the_visible_ones():
    rng = np.random.default_rng(1)
    x_prev = rng.standard_normal((200, 3))
    move = np.zeros((200, 3))
    move[:, 0] = rng.uniform(0.001, 0.005, 200)  # visible: 1–5 mm along x
    visible = np.ones(200, dtype=bool)
    visible[:20] = False
    move[:10] = [0.05, 0.02, 0.0]  # hidden and carried far: cut, direction kept
    move[10:20] = [0.002, 0.0, 0.0]  # hidden, moved like the visible ones: kept
    out = limit_hidden_speed(x_prev, x_prev + move, visible, 1.5)
    limit = 1.5 * np.percentile(np.linalg.norm(move[visible], axis=1), 95)
    cut = out[:10] - x_prev[:10]
    assert np.allclose(np.linalg.norm(cut, axis=1), limit)
    assert np.allclose(
        cut / np.linalg.norm(cut, axis=1, keepdims=True), move[0] / np.linalg.norm(move[0])
    )
    assert np.array_equal(out[10:], x_prev[10:] + move[10:])
    assert np.array_equal(limit_hidden_speed(x_prev, x_prev + move, visible, 0.0), x_prev + move)


def test_hidden_max_speed_must_not_be_negative():
    from tcmap_cli.errors import InputError

    with pytest.raises(InputError, match=r"hidden_max_speed -1\.0: must be >= 0"):
        MapperOptions(hidden_max_speed=-1.0)


@pytest.mark.parametrize("weight", [0.0, 1.0])
def test_hidden_rows_weigh_track_hidden_weight_in_the_tracking_match(weight):
    """With weight 0 a row hidden at k − 1 has no area in C: its basis row changes nothing.

    With full area (1) the same change to the hidden rows moves the visible points' matches.
    """
    from dataclasses import replace

    # isometric_tol 0: the plain displacement fit (the strain fit couples every row); at the
    # default 3-D weight (6) the 3-D term alone decides this small translation's matches
    opts = MapperOptions(isometric_tol=0.0, track_hidden_weight=weight, track_extrinsic_weight=3.0)
    mesh, prev = _first(opts)
    hidden = prev.tracked_points[:, 0] > 0.2
    prev = replace(prev, visible=~hidden)
    rng = np.random.default_rng(1)
    scrambled = prev.basis.copy()
    scrambled[hidden] = rng.permutation(scrambled[hidden]) * 3.0
    moved = Mesh(mesh.vertices + [0.004, -0.003, 0.002], mesh.faces)
    basis = frame_basis(moved, opts, (prev.retrieved, prev.retrieved_basis))
    a = track_frame(prev, moved, basis, opts).carried.points
    b = track_frame(replace(prev, basis=scrambled), moved, basis, opts).carried.points
    same = np.allclose(a[~hidden], b[~hidden], atol=1e-9)
    assert same == (weight == 0.0)


def _noisy_sheet(sigma, seed=0):
    v, f = make_grid(22, 16, 0.3, 0.2)
    v[:, 2] = 0.6 + 0.03 * np.sin(6 * v[:, 0])
    v[:, 2] += np.random.default_rng(seed).normal(0.0, sigma, len(v))
    return Mesh(v, f)


def test_surface_noise_measures_depth_noise_relative_to_size():
    """ν of a curved sheet follows the depth noise (σ / √area), not the curvature."""
    from tcmap_cli.mapping.basis_tracking import surface_noise

    smooth = surface_noise(_noisy_sheet(0.0))
    sqrt_a = np.sqrt(_noisy_sheet(0.0).area)
    for sigma in (0.0005, 0.001, 0.002):
        nu = surface_noise(_noisy_sheet(sigma))
        # median |offset from the umbrella| of iid noise: 0.674 σ √(1 + 1/6) ≈ 0.73 σ
        assert 0.6 * sigma / sqrt_a < nu < 0.9 * sigma / sqrt_a, (sigma, nu * sqrt_a)
        assert smooth < 0.2 * nu


def test_tracking_weight_is_lowered_where_the_frame_is_noisy():
    """Full weight up to ν_ref, then × (ν_ref / ν)²: a noisy frame's 3-D term weighs less."""
    from tcmap_cli.mapping.basis_tracking import surface_noise, tracking_weight

    opts = MapperOptions()
    quiet, noisy = _noisy_sheet(0.0002), _noisy_sheet(0.004)
    assert tracking_weight(quiet, opts) == opts.track_extrinsic_weight
    nu = surface_noise(noisy)
    assert nu > 2 * opts.track_noise_ref
    assert tracking_weight(noisy, opts) == pytest.approx(
        opts.track_extrinsic_weight * (opts.track_noise_ref / nu) ** 2
    )
    off = MapperOptions(track_noise_ref=0.0)
    assert tracking_weight(noisy, off) == off.track_extrinsic_weight


def test_a_noisy_frame_moves_the_tracking_less_by_its_3d_term():
    """On a noisy frame the tracking's result is that of the lowered weight, not the full one."""
    from dataclasses import replace

    from tcmap_cli.mapping.basis_tracking import tracking_weight

    opts = MapperOptions()
    _, prev = _first(opts)
    noisy = _noisy_sheet(0.004, seed=3)
    noisy = Mesh(noisy.vertices + [0.004, -0.003, 0.0], noisy.faces)
    basis = frame_basis(noisy, opts, (prev.retrieved, prev.retrieved_basis))
    w = tracking_weight(noisy, opts)
    assert w < 0.5 * opts.track_extrinsic_weight
    got = track_frame(prev, noisy, basis, opts).carried.points
    lowered = replace(opts, track_extrinsic_weight=w, track_noise_ref=0.0)
    full = replace(opts, track_noise_ref=0.0)
    assert np.allclose(got, track_frame(prev, noisy, basis, lowered).carried.points)
    assert not np.allclose(got, track_frame(prev, noisy, basis, full).carried.points)


def test_the_map_hysteresis_runs_on_open_targets_that_do_not_stretch_only():
    """A closed target (a solid's surface) or a matched ratio off by map_hold_tol: no hold."""
    from types import SimpleNamespace

    from tcmap_cli.mapping.tc import _hold

    opts = MapperOptions()
    assert opts.map_hold > 0
    sheet, solid = SimpleNamespace(closed=False), SimpleNamespace(closed=True)
    assert _hold(SimpleNamespace(matched_ratio=1.05), sheet, opts) == opts.map_hold
    assert _hold(SimpleNamespace(matched_ratio=1.05), solid, opts) == 0.0
    assert _hold(SimpleNamespace(matched_ratio=1.5), sheet, opts) == 0.0
