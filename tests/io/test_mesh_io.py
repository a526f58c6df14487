import numpy as np
import pytest

from tcmap_cli.errors import MeshError
from tcmap_cli.io import load_mesh, save_mesh
from tcmap_cli.mesh import Mesh


@pytest.mark.parametrize("suffix", [".ply", ".obj", ".off", ".stl"])
def test_round_trip(tmp_path, grid_mesh, suffix):
    path = save_mesh(tmp_path / f"m{suffix}", grid_mesh)
    back = load_mesh(path)
    assert back.area == pytest.approx(grid_mesh.area, rel=1e-6)
    if suffix != ".stl":  # STL stores triangle soups: vertices are merged or duplicated
        assert back.n_vertices == grid_mesh.n_vertices
        np.testing.assert_allclose(back.vertices, grid_mesh.vertices, atol=1e-6)
    assert not list(tmp_path.glob(".*tmp*")), "temporary file left behind"


def test_missing_file(tmp_path):
    with pytest.raises(MeshError, match=r"nope\.ply: no such file"):
        load_mesh(tmp_path / "nope.ply")


def test_unsupported_format(tmp_path):
    p = tmp_path / "m.xyz"
    p.write_text("1 2 3\n")
    with pytest.raises(MeshError, match=r"m\.xyz: unsupported mesh format '\.xyz'"):
        load_mesh(p)


def test_garbage_file(tmp_path):
    p = tmp_path / "bad.ply"
    p.write_bytes(b"\x00\x01garbage" * 10)
    with pytest.raises(MeshError, match=r"bad\.ply"):
        load_mesh(p)


def test_nan_vertices_in_file(tmp_path):
    p = tmp_path / "nan.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match=r"nan\.obj: 1 of 3 vertices are NaN"):
        load_mesh(p)


def test_out_of_range_face_in_file(tmp_path):
    p = tmp_path / "oor.off"
    p.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n")
    with pytest.raises(MeshError, match=r"oor\.off"):
        load_mesh(p)


def test_points_only_file(tmp_path):
    p = tmp_path / "pts.ply"
    p.write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n"
    )
    with pytest.raises(MeshError, match=r"pts\.ply: not a triangle mesh: no faces"):
        load_mesh(p)


def test_ply_keeps_the_occlusion_flags(tmp_path):
    v = np.array([[0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 1]], dtype=float)
    f = np.array([[0, 1, 2], [1, 3, 2]])
    flags = np.array([True, False, False, True])
    mesh = Mesh(v, f, flags)
    save_mesh(tmp_path / "m.ply", mesh, vertex_colors=np.full((4, 3), 7, dtype=np.uint8))
    np.testing.assert_array_equal(load_mesh(tmp_path / "m.ply").occlusion_boundary, flags)
    save_mesh(tmp_path / "plain.ply", Mesh(v, f))
    assert load_mesh(tmp_path / "plain.ply").occlusion_boundary is None
    save_mesh(tmp_path / "m.obj", mesh)  # formats without vertex properties drop it
    assert load_mesh(tmp_path / "m.obj").occlusion_boundary is None
    with pytest.raises(MeshError, match="occlusion_boundary"):
        Mesh(v, f, flags[:3])
