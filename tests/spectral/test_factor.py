"""Factorisations of the shifted Laplacian: the envelope LDLᵀ, SuperLU, and the choice."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from tcmap_cli.mesh import Mesh
from tcmap_cli.spectral import factor
from tcmap_cli.spectral.factor import factor_shifted
from tcmap_cli.spectral.laplacian import cotangent_laplacian
from tests.conftest import make_grid


@pytest.fixture
def curved_grid_op():
    v, f = make_grid(23, 17)
    v[:, 2] = 0.05 * np.sin(3 * v[:, 0])
    return cotangent_laplacian(Mesh(v, f))


@pytest.mark.parametrize("envelope", [True, False])
def test_block_solve_matches_a_sparse_direct_solve(curved_grid_op, envelope):
    # σ inside the spectrum: an indefinite matrix, as in the warm eigensolver.
    op = curved_grid_op
    sigma = 30.0
    a = (op.stiffness - sigma * sp.diags(op.mass)).tocsc()
    assert (np.linalg.eigvalsh(a.toarray()) < 0).sum() >= 3  # really indefinite
    b = np.random.default_rng(3).standard_normal((a.shape[0], 12))
    fac = factor_shifted(op.stiffness, op.mass, sigma, envelope=envelope)
    assert fac.kind == ("envelope" if envelope else "superlu")
    x = fac.solve(b)
    np.testing.assert_allclose(x, sla.spsolve(a, b), rtol=1e-8, atol=1e-11 * np.abs(x).max())
    assert np.abs(a @ x - b).max() < 1e-9 * np.abs(b).max()


def test_large_envelope_goes_to_superlu(curved_grid_op, monkeypatch):
    monkeypatch.setattr(factor, "ENVELOPE_MAX_WORK", 10)
    assert factor_shifted(curved_grid_op.stiffness, curved_grid_op.mass, 30.0).kind == "superlu"


def test_zero_pivot_gives_up_the_envelope_for_superlu():
    # [[0, 1], [1, 0]]: the first pivot of an LDLᵀ without pivoting is 0; SuperLU pivots.
    w = sp.csr_matrix(np.array([[0.0, 1.0], [1.0, 0.0]]))
    fac = factor_shifted(w, np.ones(2), 0.0)
    assert fac.kind == "superlu"
    np.testing.assert_allclose(fac.solve(np.array([[1.0], [2.0]])), [[2.0], [1.0]])


def test_singular_matrix_raises():
    w = sp.csr_matrix(np.array([[1.0, -1.0], [-1.0, 1.0]]))  # null vector (1, 1)
    with pytest.raises(RuntimeError, match="singular"):
        factor_shifted(w, np.ones(2), 0.0)
