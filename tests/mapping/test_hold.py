"""Hysteresis in the map's final step (``map_hold``) and its gate (``map_hold_tol``)."""

from dataclasses import replace

import numpy as np
import pytest

from tcmap_cli.mapping import MapperOptions, TargetModel
from tcmap_cli.mapping.tc import _hold_previous, map_first_frame, map_next_frame, matched_area
from tcmap_cli.mesh import Mesh
from tests.conftest import make_grid


def test_a_near_tie_keeps_the_previous_vertex_and_a_clear_gain_moves():
    phi = np.array([[0.0, 0.0], [5.0, 5.0], [0.0, 3.0]])  # three points, I = 2
    phi_tgt = np.array([[1.1, 0.0], [1.0, 0.0], [7.0, 5.0], [6.0, 5.0], [0.0, 0.0]])
    fmap = np.eye(2)  # the target rows as they are
    pi_prev = np.array([0, 2, 4])
    pi = np.array([1, 3, 4])  # point 0: 1.0 against 1.1 (a tie); point 1: 1.0 against 2.0
    out = _hold_previous((phi, phi_tgt, None, None), fmap, pi, pi_prev, 0.2)
    np.testing.assert_array_equal(out, [0, 3, 4])
    # The extrinsic columns count: the same tie broken by 3-D distance lets point 0 move.
    ex_src = np.zeros((3, 1))
    ex_dst = np.array([[2.0], [0.0], [0.0], [0.0], [0.0]])
    out = _hold_previous((phi, phi_tgt, ex_src, ex_dst), fmap, pi, pi_prev, 0.2)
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
