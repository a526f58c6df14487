import igl
import numpy as np
import pytest
import scipy.sparse as sp

from tcmap_cli.errors import SpectralError
from tcmap_cli.mesh import Mesh
from tcmap_cli.spectral import cotangent_laplacian
from tests.conftest import make_grid


@pytest.fixture
def wavy_mesh():
    rng = np.random.default_rng(3)
    v, f = make_grid(15, 11)
    v[:, :2] += rng.uniform(-0.02, 0.02, (len(v), 2))
    v[:, 2] = 0.1 * np.sin(3 * v[:, 0]) * np.cos(2 * v[:, 1])
    return Mesh(v, f)


def test_symmetric_rows_sum_to_zero_psd(wavy_mesh):
    op = cotangent_laplacian(wavy_mesh)
    w = op.stiffness
    assert abs(w - w.T).max() < 1e-12
    np.testing.assert_allclose(np.asarray(w.sum(axis=1)).ravel(), 0.0, atol=1e-10)
    evals = np.linalg.eigvalsh(w.toarray())
    assert evals.min() > -1e-9 * evals.max()


def test_matches_libigl(wavy_mesh):
    """An independent construction: libigl's cotmatrix (negative semi-definite) and mass."""
    v = wavy_mesh.vertices
    f = wavy_mesh.faces
    op = cotangent_laplacian(wavy_mesh)
    ref_w = -igl.cotmatrix(v, f)
    ref_m = igl.massmatrix(v, f, igl.MASSMATRIX_TYPE_BARYCENTRIC).diagonal()
    assert abs(op.stiffness - ref_w).max() < 1e-10
    np.testing.assert_allclose(op.mass, ref_m, rtol=1e-12)
    assert op.area == pytest.approx(wavy_mesh.area)


def test_degenerate_triangles_do_not_blow_up(wavy_mesh):
    # A zero-area face and a needle sharing an edge with the mesh: weights stay finite.
    v = np.concatenate([wavy_mesh.vertices, wavy_mesh.vertices[[0]] + [0.0, 0.0, 0.0]])
    extra = np.array([[0, 1, len(v) - 1], [1, 2, 0]])
    f = np.concatenate([wavy_mesh.faces, extra])
    m = Mesh(v, f)
    with pytest.raises(SpectralError, match="no non-degenerate face"):
        cotangent_laplacian(m)  # the duplicated vertex has only the zero-area face
    m2 = Mesh(wavy_mesh.vertices, np.concatenate([wavy_mesh.faces, [[0, 0, 1]]]))
    op = cotangent_laplacian(m2)
    assert np.isfinite(op.stiffness.data).all()
    assert sp.linalg.norm(op.stiffness - cotangent_laplacian(wavy_mesh).stiffness) < 1e-9


def test_all_degenerate():
    m = Mesh(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], float), [[0, 1, 2]])
    with pytest.raises(SpectralError, match="no non-degenerate faces"):
        cotangent_laplacian(m)
