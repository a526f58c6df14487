"""Occlusion-aware tracking: hidden points are carried by the smooth field and flagged."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial import cKDTree

from tcmap_cli.errors import MappingError
from tcmap_cli.mapping.options import MapperOptions
from tcmap_cli.mapping.track import carry_points, low_pass
from tcmap_cli.mesh import Mesh
from tcmap_cli.spectral import laplacian_basis
from tests.conftest import make_grid

SHIFT = np.array([0.006, 0.002, 0.0])  # m, the sheet's motion between the two frames
CUT = 0.2  # m: after the motion, material beyond x = CUT is behind an occluder


@pytest.fixture(scope="module")
def occluded_step():
    """A 30 × 20 cm sheet (1 cm edges) moves by SHIFT; its part beyond x = CUT is hidden.

    The spectral matches are those a real matcher gives where material is hidden: the visible
    points' true vertices, and for the hidden ones the nearest visible vertex (on the new edge).
    """
    v, f = make_grid(31, 21, 0.3, 0.2)
    prev = Mesh(v, f)
    basis = laplacian_basis(prev, 30)
    moved = v + SHIFT
    keep = moved[f].max(axis=1)[:, 0] <= CUT + 1e-9
    cur = Mesh(moved, f).submesh(keep)
    pim = cKDTree(cur.vertices).query(moved)[1]
    truth_hidden = moved[:, 0] > CUT + 0.005
    return prev, basis, cur, pim, moved, truth_hidden


def _carry(step, **kw):
    prev, basis, cur, pim, _, _ = step
    # The plain low-pass fit (no strain term) and no speed limit: what these tests look at.
    args = {"smooth_modes": 20, "boundary_weight": 0.0, "hidden_edge": 0.5, "hidden_far": 2.0,
            "strain_weight": 0.0, "hidden_max_speed": 0.0}  # fmt: skip
    args.update(kw)
    n = prev.n_vertices
    phi_ret = laplacian_basis(cur, 30).evecs
    return carry_points(prev.vertices, basis.evecs, basis.mass, np.ones(n, dtype=bool), cur, pim,
                        phi_ret, np.eye(30), replace(MapperOptions(), **args))  # fmt: skip


def test_hidden_points_are_flagged_and_carried(occluded_step):
    _, _, _, _, moved, truth_hidden = occluded_step
    res = _carry(occluded_step)
    hidden = ~res.visible
    # Every point more than half an edge beyond the new edge is flagged, no visible one is.
    assert np.array_equal(hidden, truth_hidden)
    err = np.linalg.norm(res.points - moved, axis=1)
    assert err[hidden].max() < 1e-3  # carried by the smooth field to where the material went
    assert err[~hidden].max() < 1e-3  # on the surface where the material is
    assert np.all(res.basis[hidden] != 0) and res.basis.shape == (len(moved), 30)


def test_a_frame_where_every_point_is_hidden_is_refused(occluded_step):
    """No visible point left to carry the basis from: a MappingError (the frame is skipped),
    not a singular least-squares solve."""
    prev, basis, cur, pim, moved, truth_hidden = occluded_step
    rng = np.random.default_rng(0)
    bumpy = Mesh(cur.vertices + rng.normal(0.0, 0.002, cur.vertices.shape) * [0, 0, 1], cur.faces)
    step = (prev, basis, bumpy, pim, moved, truth_hidden)
    with pytest.raises(MappingError, match=r"every tracked point \(651\) is out of view"):
        _carry(step, hidden_far=1e-6)


def test_without_the_visibility_test_points_pile_on_the_edge(occluded_step):
    _, _, _, _, moved, truth_hidden = occluded_step
    res = _carry(occluded_step, hidden_edge=0.0, hidden_far=0.0)
    assert res.visible.all()
    err = np.linalg.norm(res.points - moved, axis=1)
    assert np.median(err[truth_hidden]) > 0.02  # snapped onto the visible edge, cm away


def test_hidden_rows_do_not_steer_the_field():
    """Points hidden at k−1 get no weight: the field follows the visible points only."""
    v, _ = make_grid(11, 11, 0.1, 0.1)
    phi = np.column_stack([v[:, 0], v[:, 1]])
    values = np.tile([1.0, 0.0, 0.0], (len(v), 1))
    values[v[:, 0] > 0.05] = [0.0, 5.0, 0.0]  # garbage where the points are hidden
    w = np.where(v[:, 0] > 0.05, 0.0, 1.0)
    fitted = low_pass(phi, w, values)
    np.testing.assert_allclose(fitted[w > 0], values[w > 0], atol=1e-9)


def test_matches_on_an_occlusion_edge_hide_their_points(occluded_step):
    """With the new edge flagged as an occlusion edge, points matched onto it are hidden."""
    prev, basis, cur, pim, moved, truth_hidden = occluded_step
    edge = cur.boundary_vertices & (cur.vertices[:, 0] > cur.vertices[:, 0].max() - 1e-6)
    flagged = Mesh(cur.vertices, cur.faces, edge)
    step = (prev, basis, flagged, pim, moved, truth_hidden)
    plain = _carry(step)
    hide = _carry(step, occlusion_hide=0.0)
    on_edge = flagged.occlusion_boundary[pim]
    assert (~hide.visible)[on_edge].all()
    # points whose material is in view and away from the edge are untouched
    np.testing.assert_array_equal(hide.visible[~on_edge & ~truth_hidden],
                                  plain.visible[~on_edge & ~truth_hidden])  # fmt: skip


def test_a_fit_much_faster_than_the_last_frames_is_rejected():
    from tcmap_cli.mapping.track import check_motion

    rows = np.ones(50, dtype=bool)
    motion = np.tile([0.004, 0.0, 0.0], (50, 1))  # the last frame: 4 mm along x
    fast = np.tile([0.0, 0.025, 0.0], (50, 1))  # this fit: 25 mm along y
    disp, move, held = check_motion(fast, rows, motion, (0.004,), 0.01, 2.0)
    assert held and np.array_equal(disp, motion) and move == pytest.approx(0.025)
    # 2 × 4 mm + half a 1 cm edge = 13 mm: a fit of 12 mm is taken
    ok = np.tile([0.012, 0.0, 0.0], (50, 1))
    disp, _, held = check_motion(ok, rows, motion, (0.004,), 0.01, 2.0)
    assert not held and disp is ok
    # no previous frame, or the check off: the fit is taken
    assert not check_motion(fast, rows, None, (), 0.01, 2.0)[2]
    assert not check_motion(fast, rows, motion, (0.004,), 0.01, 0.0)[2]


def test_a_true_speed_up_is_taken_two_frames_late_not_never():
    """The reference is the median of the last three *fitted* moves, rejected ones included."""
    from tcmap_cli.mapping.tc import _recent
    from tcmap_cli.mapping.track import check_motion

    rows = np.ones(20, dtype=bool)
    motion = np.tile([0.002, 0.0, 0.0], (20, 1))
    fast = np.tile([0.03, 0.0, 0.0], (20, 1))
    recent: tuple[float, ...] = (0.002, 0.002, 0.002)
    held = []
    for _ in range(4):  # the object now really moves 30 mm a frame
        _, move, h = check_motion(fast, rows, motion, recent, 0.01, 2.0)
        held.append(h)
        recent = _recent(recent, move)
    assert held == [True, True, False, False]
