import numpy as np
import pytest

from tcmap_cli.errors import MeshError, TcmapError
from tcmap_cli.mesh import Mesh


def test_area_and_lumped_mass(grid_mesh):
    assert grid_mesh.area == pytest.approx(0.7)
    assert grid_mesh.vertex_areas.sum() == pytest.approx(0.7)
    assert grid_mesh.n_components == 1


def test_arrays_are_read_only_copies(grid_mesh):
    with pytest.raises(ValueError, match="read-only"):
        grid_mesh.vertices[0, 0] = 1.0


@pytest.mark.parametrize(
    ("vertices", "faces", "match"),
    [
        (np.zeros((0, 3)), np.zeros((0, 3), int), "no vertices"),
        (np.zeros((3, 3)), np.zeros((0, 3), int), "no faces"),
        (np.zeros((3, 2)), [[0, 1, 2]], r"shape \(n, 3\)"),
        ([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]], [[0, 1, 2]], "NaN or infinite"),
        ([[0, 0, 0], [1, 0, 0], [np.inf, 1, 0]], [[0, 1, 2]], "NaN or infinite"),
        (np.eye(3), [[0, 1, 3]], "only 3 vertices"),
        (np.eye(3), [[0, 1, -1]], "only 3 vertices"),
        (np.eye(3), [[0, 1]], r"shape \(f, 3\)"),
        (np.eye(3), [[0.5, 1, 2]], "integer"),
    ],
)
def test_invalid_meshes_raise(vertices, faces, match):
    with pytest.raises(MeshError, match=match):
        Mesh.from_arrays(vertices, faces)
    assert issubclass(MeshError, TcmapError)


def test_components_and_largest(grid_mesh):
    v2 = grid_mesh.vertices[:3] + [5.0, 0, 0]
    both = Mesh(
        np.concatenate([grid_mesh.vertices, v2]),
        np.concatenate([grid_mesh.faces, [[0, 1, 2]] + np.int64(grid_mesh.n_vertices)]),
    )
    assert both.n_components == 2
    big = both.largest_component()
    assert big.n_vertices == grid_mesh.n_vertices
    assert big.area == pytest.approx(grid_mesh.area)


def test_degenerate_faces_dropped():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]], float)
    m = Mesh(v, [[0, 1, 2], [0, 1, 3]])  # the second face is collinear (zero area)
    clean = m.without_degenerate_faces()
    assert clean.n_faces == 1
    assert clean.n_vertices == 3


def test_submesh_rejects_empty_selection(grid_mesh):
    with pytest.raises(MeshError, match="no faces selected"):
        grid_mesh.submesh(np.zeros(grid_mesh.n_faces, bool))


def test_transformed_is_rigid(grid_mesh):
    r = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]], float)
    moved = grid_mesh.transformed(r, [1, 2, 3])
    assert moved.area == pytest.approx(grid_mesh.area)
    np.testing.assert_allclose(moved.vertices[0], [1, 2, 3])


def test_boundary_vertices(grid_mesh):
    b = grid_mesh.boundary_vertices
    v = grid_mesh.vertices
    on_edge = np.isclose(v[:, 0], 0) | np.isclose(v[:, 0], 1) | np.isclose(v[:, 1], 0)
    on_edge |= np.isclose(v[:, 1], 0.7)
    np.testing.assert_array_equal(b, on_edge)


def test_boundary_edges_and_vertex_normals_of_two_triangles() -> None:
    # a unit square split along its diagonal 0-2, in the z = 0 plane, counter-clockwise
    mesh = Mesh(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float),
                np.array([[0, 1, 2], [0, 2, 3]]))  # fmt: skip
    assert sorted(map(tuple, mesh.boundary_edges.tolist())) == [(0, 1), (0, 3), (1, 2), (2, 3)]
    assert mesh.boundary_vertices.all()
    np.testing.assert_allclose(mesh.vertex_normals, np.tile([0.0, 0.0, 1.0], (4, 1)))
