import numpy as np
import pytest

from tcmap_cli.errors import SpectralError
from tcmap_cli.mesh import Mesh
from tcmap_cli.spectral import laplacian_basis
from tests.conftest import make_grid


def neumann_eigenvalues(w: float, h: float, k: int) -> np.ndarray:
    vals = sorted(np.pi**2 * (m * m / w**2 + n * n / h**2) for m in range(12) for n in range(12))
    return np.array(vals[1 : k + 1])


def test_rectangle_neumann_eigenvalues():
    w, h = 1.0, 0.7
    mesh = Mesh(*make_grid(41, 29, w, h))
    basis = laplacian_basis(mesh, 10)
    ref = neumann_eigenvalues(w, h, 10)
    rel = np.abs(basis.evals / ref - 1)
    assert rel.max() < 0.02, rel  # within a few % (measured: 0.5 %)
    gram = basis.evecs.T @ (basis.mass[:, None] * basis.evecs)
    np.testing.assert_allclose(gram, np.eye(10), atol=1e-8)
    assert np.all(np.diff(basis.evals) >= 0)


def test_warm_start_matches_arpack():
    v, f = make_grid(27, 19)
    b0 = laplacian_basis(Mesh(v, f), 30)
    v2 = v.copy()
    v2[:, 2] = 0.03 * np.sin(3 * v[:, 0])
    m2 = Mesh(v2, f)
    warm = laplacian_basis(m2, 30, warm_start=b0.subspace)
    ref = laplacian_basis(m2, 30)
    assert warm.solver == "warm"
    assert warm.iterations <= 6
    assert np.abs(warm.evals / ref.evals - 1).max() < 1e-4
    # Same subspace for the first 25 vectors (near-degenerate pairs may rotate).
    s = np.linalg.svd(warm.evecs[:, :25].T @ (ref.mass[:, None] * ref.evecs), compute_uv=False)
    assert s.min() > 0.9999


def test_warm_start_wrong_shape(grid_mesh):
    with pytest.raises(SpectralError, match="warm_start must have shape"):
        laplacian_basis(grid_mesh, 10, warm_start=np.ones((5, 11)))


def test_too_small_mesh():
    m = Mesh(*make_grid(3, 3))
    with pytest.raises(SpectralError, match="too few for 30 eigenvectors"):
        laplacian_basis(m, 30)
    with pytest.raises(SpectralError, match="k must be"):
        laplacian_basis(m, 0)


def test_disconnected_mesh(grid_mesh):
    v = np.concatenate([grid_mesh.vertices, grid_mesh.vertices + [3.0, 0, 0]])
    f = np.concatenate([grid_mesh.faces, grid_mesh.faces + grid_mesh.n_vertices])
    with pytest.raises(SpectralError, match="not connected"):
        laplacian_basis(Mesh(v, f), 10)


def test_reproducible_signs(grid_mesh):
    a = laplacian_basis(grid_mesh, 12)
    b = laplacian_basis(Mesh(grid_mesh.vertices.copy(), grid_mesh.faces.copy()), 12)
    np.testing.assert_array_equal(a.evecs, b.evecs)
    big = a.evecs[np.abs(a.evecs).argmax(axis=0), np.arange(12)]
    assert (big > 0).all()
