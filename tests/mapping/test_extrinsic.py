"""The map's 3-D terms: normals on a closed target, and the hold on near-ties with its gate."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tcmap_cli.errors import InputError
from tcmap_cli.mapping import MapperOptions, TargetModel
from tcmap_cli.mapping.extrinsic import hold_previous, matched_area, tracked_normals
from tcmap_cli.mapping.tc import map_first_frame, map_next_frame
from tcmap_cli.mapping.track import CarriedPoints
from tcmap_cli.mesh import Mesh
from tcmap_cli.sim.shapes import beam
from tests.conftest import make_grid

# the camera looks along +z; the beam lies 0.5 m away with its top (+z of the world) facing it
_TO_CAMERA = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


def _beam_in_view() -> Mesh:
    b = beam(0.30, 0.05, 0.02, 0.01)
    return Mesh(b.vertices @ _TO_CAMERA.T + [0.0, 0.0, 0.5], b.faces)


def _bent(mesh: Mesh, degrees: float = 60.0) -> Mesh:
    """The beam bent about the camera's y axis (its cross-sections turned with the arc)."""
    v = mesh.vertices
    radius = 0.30 / np.deg2rad(degrees)
    ang = v[:, 0] / radius
    depth = v[:, 2] - 0.5
    out = v.copy()
    out[:, 0] = radius * np.sin(ang)
    out[:, 2] = 0.5 - radius * (1.0 - np.cos(ang)) + depth * np.cos(ang)
    return Mesh(out, mesh.faces)


def _top_view(mesh: Mesh, seed: int) -> tuple[Mesh, np.ndarray]:
    """The faces the camera sees (with 0.5 mm noise) and their vertices' ids in ``mesh``."""
    tm = TargetModel(mesh, None)  # type: ignore[arg-type]  # only its normals are used
    v = mesh.vertices
    centres = v[mesh.faces].mean(axis=1)
    facing = (tm.normals[mesh.faces].mean(axis=1) * centres).sum(axis=1)
    keep = facing < -0.2 * np.linalg.norm(centres, axis=1)
    used = np.unique(mesh.faces[keep])
    remap = np.full(len(v), -1)
    remap[used] = np.arange(len(used))
    noise = np.random.default_rng(seed).normal(0.0, 5e-4, (len(used), 3))
    return Mesh(v[used] + noise, remap[mesh.faces[keep]]), used


@pytest.mark.parametrize("seed", [0, 1])
def test_normals_keep_a_beams_view_off_its_far_faces(seed):
    rest = _beam_in_view()
    view, truth = _top_view(rest, seed)
    target = _bent(rest)
    found = {}
    for weight in (0.0, 0.1):
        opts = MapperOptions(normal_weight=weight)
        model = TargetModel.from_mesh(target, opts)
        pi = map_first_frame(view, model, opts).pi_cur_to_tgt
        same_face = (model.normals[pi] * model.normals[truth]).sum(axis=1) > 0.5
        err = np.linalg.norm(target.vertices[pi] - target.vertices[truth], axis=1).mean()
        found[weight] = (same_face.mean(), err / np.sqrt(target.area))
    assert found[0.0][0] < 0.75  # positions and spectra alone match much of it to other faces
    assert found[0.1][0] > 0.9
    assert found[0.1][1] < 0.6 * found[0.0][1]  # measured: 0.59 → 0.95, 0.044 → 0.015


def test_tracked_normals_only_on_a_closed_target_and_zero_where_hidden():
    rest = _beam_in_view()
    n = rest.n_vertices
    ids = np.repeat(np.arange(n)[:, None], 3, axis=1)
    w = np.zeros((n, 3))
    w[:, 0] = 1.0
    visible = np.ones(n, bool)
    visible[:5] = False
    carried = CarriedPoints(rest.vertices, np.zeros((n, 4)), visible, ids, w)
    closed = TargetModel(rest, None)  # type: ignore[arg-type]  # only its normals are used
    got = tracked_normals(rest, carried, closed, MapperOptions())
    assert got is not None
    np.testing.assert_allclose(np.linalg.norm(got[5:], axis=1), 1.0)
    assert not got[:5].any()
    np.testing.assert_allclose(got[5:], closed.normals[5:], atol=1e-12)  # outwards
    assert tracked_normals(rest, carried, closed, MapperOptions(normal_weight=0.0)) is None
    sheet = Mesh(*make_grid(6, 5))
    open_target = TargetModel(sheet, None)  # type: ignore[arg-type]
    assert not open_target.closed
    assert tracked_normals(rest, carried, open_target, MapperOptions()) is None


def test_negative_normal_weight_is_refused():
    with pytest.raises(InputError, match="normal weights must be ≥ 0"):
        MapperOptions(normal_weight=-0.1)


def test_nearest_rotation_is_the_polar_factor_with_det_one():
    from scipy.spatial.transform import Rotation

    from tcmap_cli.mapping.rigid import nearest_rotation

    r = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    stretched = r @ np.diag([1.2, 0.9, 0.05])  # a thin view's affine fit: one tiny axis
    np.testing.assert_allclose(nearest_rotation(stretched), r, atol=1e-12)
    mirrored = nearest_rotation(r @ np.diag([1.0, 1.0, -1.0]))
    assert np.isclose(np.linalg.det(mirrored), 1.0)


def test_a_near_tie_keeps_the_previous_vertex_and_a_clear_gain_moves():
    phi = np.array([[0.0, 0.0], [5.0, 5.0], [0.0, 3.0]])  # three points, I = 2
    phi_tgt = np.array([[1.1, 0.0], [1.0, 0.0], [7.0, 5.0], [6.0, 5.0], [0.0, 0.0]])
    fmap = np.eye(2)  # the target rows as they are
    pi_prev = np.array([0, 2, 4])
    pi = np.array([1, 3, 4])  # point 0: 1.0 against 1.1 (a tie); point 1: 1.0 against 2.0
    out = hold_previous((phi, phi_tgt, None, None), fmap, pi, pi_prev, 0.2)
    np.testing.assert_array_equal(out, [0, 3, 4])
    # The extrinsic columns count: the same tie broken by 3-D distance lets point 0 move.
    ex_src = np.zeros((3, 1))
    ex_dst = np.array([[2.0], [0.0], [0.0], [0.0], [0.0]])
    out = hold_previous((phi, phi_tgt, ex_src, ex_dst), fmap, pi, pi_prev, 0.2)
    np.testing.assert_array_equal(out, [1, 3, 4])


def test_matched_area_counts_faces_with_two_matched_vertices():
    v, f = make_grid(11, 11, 0.2, 0.2)
    mesh = Mesh(v, f)
    assert matched_area(mesh, np.arange(len(v))) == pytest.approx(mesh.area)
    left = np.flatnonzero(v[:, 0] < 0.1 + 1e-9)
    assert 0.5 * mesh.area < matched_area(mesh, left) < 0.6 * mesh.area


@pytest.mark.parametrize(("hold", "ratio", "held"), [(0.0, 1.0, False), (1e6, 1.0, True),
                                                     (1e6, 2.0, False)])  # fmt: skip
def test_the_hold_runs_only_where_the_first_map_matched_the_first_view(hold, ratio, held):
    """A huge ε keeps every previous vertex, unless the first frame read as a stretch."""
    v, f = make_grid(22, 16, 0.3, 0.2)
    v[:, 2] = 0.6 + 0.03 * np.sin(6 * v[:, 0])
    mesh = Mesh(v, f)
    opts = MapperOptions(map_hold=hold, map_hold_tol=0.2)
    target = TargetModel.from_mesh(mesh, opts)
    first = map_first_frame(mesh, target, opts)
    assert first.matched_ratio == pytest.approx(1.0, abs=0.05)
    # A wrong previous map: the refinement moves most images away from it.
    shuffled = np.random.default_rng(0).permutation(first.pi_cur_to_tgt)
    prev = replace(first, pi_cur_to_tgt=shuffled, matched_ratio=ratio)
    res = map_next_frame(prev, Mesh(v + [0.002, 0.0, 0.0], f), target, opts)
    kept = np.mean(res.pi_cur_to_tgt == shuffled)
    assert kept == 1.0 if held else kept < 0.5
    assert res.matched_ratio == ratio


def test_a_hat_and_a_square_are_turn_ambiguous_a_long_sheet_is_not():
    import trimesh

    from tcmap_cli.sim.shapes import hat, sheet

    opts = MapperOptions()
    assert TargetModel.from_mesh(hat(), opts).turn_ambiguous(opts.symmetric_tol)
    # a hat as the camera sees it: the perceived mesh splits the pair by 6.7 %
    seen = trimesh.load(
        Path(__file__).parents[1] / "fixtures/meshes/hat_perceived.ply", process=False
    )
    seen_model = TargetModel.from_mesh(Mesh(seen.vertices, seen.faces), opts)
    assert seen_model.turn_ambiguous(opts.symmetric_tol)
    assert not seen_model.turn_ambiguous(0.05)
    assert TargetModel.from_mesh(sheet(0.2, 0.2), opts).turn_ambiguous(opts.symmetric_tol)
    assert not TargetModel.from_mesh(sheet(0.3, 0.2), opts).turn_ambiguous(opts.symmetric_tol)


@pytest.mark.parametrize(
    ("isometric", "ambiguous", "weight"),
    [(True, False, 1.5), (True, True, 6.0), (False, True, 6.0), (False, False, 3.0)],
)
def test_the_maps_extrinsic_weight_follows_the_deformation_and_the_target(
    isometric, ambiguous, weight
):
    opts = MapperOptions(extrinsic_weight_isometric=1.5, extrinsic_weight_symmetric=6.0)
    assert opts.map_extrinsic_weight(isometric, ambiguous) == weight
    # the pipeline's default: 6 on a turn-ambiguous target, else the one extrinsic_weight
    assert MapperOptions().map_extrinsic_weight(isometric, ambiguous) == (6.0 if ambiguous else 3.0)
    unset = MapperOptions(extrinsic_weight_symmetric=None)
    assert unset.map_extrinsic_weight(isometric, ambiguous) == 3.0
    # 0 is off, whatever the kind (the paper's preset has no extrinsic term)
    assert MapperOptions(extrinsic_weight=0.0).map_extrinsic_weight(isometric, ambiguous) == 0
    assert MapperOptions.literal().map_extrinsic_weight(isometric, ambiguous) == 0


@pytest.mark.parametrize(
    ("changes", "match"),
    [({"extrinsic_weight_isometric": -1.0}, r"weights must be ≥ 0"),
     ({"extrinsic_weight_symmetric": -0.1}, r"weights must be ≥ 0"),
     ({"symmetric_tol": -0.01}, r"symmetric_tol must be ≥ 0 \(a fraction\), got -0\.01")],
)  # fmt: skip
def test_negative_kind_weights_and_tolerance_are_refused(changes, match):
    with pytest.raises(InputError, match=match):
        MapperOptions(**changes)


@pytest.mark.parametrize("shape", ["hat", "sheet"])
def test_the_next_frames_map_takes_the_weight_of_its_targets_kind(shape):
    """On a hat the symmetric weight is the map's extrinsic weight; on a long sheet it is not."""
    from tcmap_cli.sim.shapes import hat, sheet

    mesh = hat() if shape == "hat" else sheet(0.3, 0.2)
    mesh = Mesh(mesh.vertices + [0.0, 0.0, 0.6], mesh.faces)
    moved = Mesh(mesh.vertices + [0.002, 0.0, 0.0], mesh.faces)

    def next_pi(opts):
        target = TargetModel.from_mesh(mesh, opts)
        first = map_first_frame(mesh, target, opts)
        shuffled = np.random.default_rng(0).permutation(first.pi_cur_to_tgt)
        prev = replace(first, pi_cur_to_tgt=shuffled)  # the 3-D term decides many matches
        return map_next_frame(prev, moved, target, opts).pi_cur_to_tgt

    kinds = next_pi(MapperOptions(extrinsic_weight_symmetric=1e-9))  # ≈ off on a hat only
    plain = next_pi(MapperOptions(extrinsic_weight_symmetric=None))
    off = next_pi(MapperOptions(extrinsic_weight=0.0))
    assert not np.array_equal(plain, off)  # the weight matters here
    np.testing.assert_array_equal(kinds, off if shape == "hat" else plain)
