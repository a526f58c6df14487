"""The strain fit of an isometric sequence, in a frame without an occlusion edge.

Interior matches count along the surface normal, and the strain term costs nothing for a
motion that keeps every edge length: a slide of the surface along itself (a flat sheet moving
in its plane, a U turning about its own axis) is seen only by the object's own edges. When no
tracked point can pin it there (here: none is known to be on the tracked boundary), the
matches' tangential part, weighted ``isometric_tangential``, is what anchors the slide.
"""

import numpy as np
import pytest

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
        smooth_modes=10, boundary_weight=0.0, hidden_edge=0.5, hidden_far=2.0,
        strain_weight=10.0, edges=prev.edges, own_boundary=np.zeros(m, bool),
        always_strain=True, isometric_tangential=tau,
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
