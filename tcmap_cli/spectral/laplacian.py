"""Cotangent Laplacian and lumped mass of a triangle mesh (vectorised).

``W`` is the positive semi-definite stiffness matrix of piecewise-linear functions: for an edge
(i, j) with opposite angles α, β, ``W[i, j] = -(cot α + cot β) / 2`` and every row sums to zero.
It is the negative of libigl's ``cotmatrix``. The mass is lumped: a third of each incident face's
area per vertex. Faces whose area is below a tolerance contribute neither stiffness nor mass, so
degenerate (zero-area or needle) triangles from depth meshing cannot blow the weights up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from tcmap_cli.errors import SpectralError
from tcmap_cli.mesh import Mesh

__all__ = ["LaplaceOperator", "cotangent_laplacian"]

#: Faces with area below this fraction of the mean face area are treated as degenerate.
DEGENERATE_REL_AREA = 1e-8


@dataclass(frozen=True, eq=False)
class LaplaceOperator:
    """Discrete Laplace–Beltrami operator of a mesh.

    Attributes
    ----------
    stiffness : (n, n) sparse CSR float64, 1 (dimensionless): the PSD cotangent matrix ``W``.
    mass : (n,) float64, m²: lumped vertex areas (the diagonal of ``A``).
    area : float, m²: total area of the non-degenerate faces.
    """

    stiffness: sp.csr_matrix
    mass: NDArray[np.float64]
    area: float


def cotangent_laplacian(mesh: Mesh) -> LaplaceOperator:
    """Build ``W`` (PSD cotangent stiffness) and the lumped mass of ``mesh``.

    Raises
    ------
    SpectralError
        If a vertex has no non-degenerate incident face (zero mass): the eigenproblem would be
        singular.
    """
    v = mesh.vertices
    f = mesh.faces
    n = mesh.n_vertices
    double_area = 2.0 * mesh.face_areas  # |e1 x e2|
    ok = double_area > DEGENERATE_REL_AREA * max(float(double_area.mean()), np.finfo(float).tiny)
    f = f[ok]
    double_area = double_area[ok]
    if len(f) == 0:
        msg = "mesh has no non-degenerate faces"
        raise SpectralError(msg)

    p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    # Cotangent of the angle at each corner: dot of the two edges leaving it / |cross|.
    cot0 = np.einsum("ij,ij->i", p1 - p0, p2 - p0) / double_area  # opposite edge (1, 2)
    cot1 = np.einsum("ij,ij->i", p2 - p1, p0 - p1) / double_area  # opposite edge (2, 0)
    cot2 = np.einsum("ij,ij->i", p0 - p2, p1 - p2) / double_area  # opposite edge (0, 1)

    rows = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    cols = np.concatenate([f[:, 2], f[:, 0], f[:, 1]])
    w = 0.5 * np.concatenate([cot0, cot1, cot2])
    # One COO → CSR conversion (it sums the duplicates): both triangles of the off-diagonal
    # part and the diagonal, which makes every row sum to zero.
    diag = np.bincount(rows, weights=w, minlength=n) + np.bincount(cols, weights=w, minlength=n)
    ids = np.arange(n)
    stiffness = sp.csr_matrix(
        (np.concatenate([-w, -w, diag]),
         (np.concatenate([rows, cols, ids]), np.concatenate([cols, rows, ids]))),
        shape=(n, n),
    )  # fmt: skip

    mass = np.bincount(f.ravel(), weights=np.repeat(double_area / 6.0, 3), minlength=n).astype(
        np.float64, copy=False
    )
    if not (mass > 0).all():
        bad = int((mass <= 0).sum())
        msg = f"{bad} of {n} vertices have no non-degenerate face (zero area)"
        raise SpectralError(msg)
    return LaplaceOperator(stiffness=stiffness, mass=mass, area=float(double_area.sum() / 2.0))
