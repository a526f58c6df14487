import numpy as np
import pytest
import trimesh

from tcmap_cli.errors import MeshError, SimulationError
from tcmap_cli.io import save_mesh
from tcmap_cli.sim import beam, grip_by_ids, grip_by_point, hat, mesh_file, sheet


def _tm(m):
    return trimesh.Trimesh(m.vertices, m.faces, process=False)


def test_sheet_size_resolution_and_orientation():
    m = sheet(0.30, 0.20, resolution=(16, 11))
    assert m.n_vertices == 16 * 11
    assert m.n_faces == 2 * 15 * 10
    assert m.area == pytest.approx(0.06, rel=1e-12)
    assert (m.face_normals_scaled[:, 2] > 0).all()  # normals up
    np.testing.assert_allclose(m.vertices.min(axis=0), [-0.15, -0.10, 0.0])
    default = sheet()
    assert 450 <= default.n_vertices <= 600  # ≈ 500 nodes as in the paper
    edge = np.linalg.norm(
        default.vertices[default.edges[:, 0]] - default.vertices[default.edges[:, 1]], axis=1
    )
    assert edge.min() == pytest.approx(0.0111, abs=3e-4)
    cambered = sheet(camber=0.004)
    assert cambered.vertices[:, 2].max() == pytest.approx(0.004, abs=1e-4)
    assert cambered.vertices[:, 2].min() == pytest.approx(0.0, abs=1e-9)


def test_beam_is_a_closed_outward_box():
    m = beam(0.36, 0.06, 0.05, spacing=0.015)
    tm = _tm(m)
    assert tm.is_watertight and tm.is_winding_consistent
    assert tm.volume == pytest.approx(0.36 * 0.06 * 0.05, rel=1e-9)  # > 0: normals outwards
    assert m.n_components == 1
    np.testing.assert_allclose(m.vertices.min(axis=0), [-0.18, -0.03, 0.0])


def test_hat_is_a_disk_with_a_central_bump():
    m = hat(radius=0.14, bump_height=0.04, bump_radius=0.06, spacing=0.011)
    r = np.linalg.norm(m.vertices[:, :2], axis=1)
    assert r.max() == pytest.approx(0.14, abs=1e-9)
    assert m.vertices[np.argmin(r), 2] == pytest.approx(0.04)
    assert np.all(m.vertices[r >= 0.06, 2] == 0)
    assert (m.face_normals_scaled[:, 2] > 0).all()
    flat_area = _tm(m).area_faces @ np.ones(m.n_faces)
    assert flat_area > np.pi * 0.14**2 * 0.98  # the polygonal disk plus the bump
    with pytest.raises(SimulationError, match="bump_radius"):
        hat(radius=0.1, bump_radius=0.2)


def test_mesh_file_is_centred_and_on_the_table(tmp_path):
    src = sheet(0.1, 0.1, resolution=(5, 5)).transformed(np.eye(3), [1.0, 2.0, 3.0])
    path = save_mesh(tmp_path / "m.ply", src)
    m = mesh_file(path, scale=2.0)
    np.testing.assert_allclose(
        m.vertices.min(axis=0), [-0.1, -0.1, 0.0], atol=1e-6
    )  # PLY stores float32
    with pytest.raises(MeshError, match="no such file"):
        mesh_file(tmp_path / "missing.ply")


def test_grippers_by_point_and_ids():
    m = sheet(0.30, 0.20, resolution=(31, 21))  # 1 cm grid
    ids = grip_by_point(m, [-0.15, 0, 0], 0.0201)
    assert np.all(np.linalg.norm(m.vertices[ids] - [-0.15, 0, 0], axis=1) <= 0.0201)
    assert len(ids) == 9  # a half disk of radius 2 cm on a 1 cm grid
    with pytest.raises(SimulationError, match="holds 0 vertices"):
        grip_by_point(m, [1.0, 1.0, 0], 0.01)
    with pytest.raises(SimulationError, match="3 finite numbers"):
        grip_by_point(m, [0, 0], 0.01)
    np.testing.assert_array_equal(grip_by_ids(m, [5, 3, 4, 3]), [3, 4, 5])
    with pytest.raises(SimulationError, match="out of range"):
        grip_by_ids(m, [0, 1, m.n_vertices])
    with pytest.raises(SimulationError, match="at least 3"):
        grip_by_ids(m, [0, 1])


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: sheet(-1.0, 0.2), "width must be a positive"),
        (lambda: sheet(resolution=(1, 5)), "at least 2x2"),
        (lambda: sheet(camber=-0.1), "camber"),
        (lambda: beam(spacing=0.0), "spacing must be a positive"),
    ],
)
def test_bad_shape_parameters(call, match):
    with pytest.raises(SimulationError, match=match):
        call()
