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

from tcmap_cli._jit import lazy_kernel
from tcmap_cli.errors import SpectralError
from tcmap_cli.mesh import Mesh

__all__ = ["LaplaceOperator", "cotangent_laplacian", "load_compiled"]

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

    indptr, indices, data, mass = load_compiled()(v, f, double_area, n)
    stiffness = sp.csr_matrix((data, indices, indptr), shape=(n, n))
    stiffness.has_sorted_indices = True  # each row sorted and summed by the assembly
    if not (mass > 0).all():
        bad = int((mass <= 0).sum())
        msg = f"{bad} of {n} vertices have no non-degenerate face (zero area)"
        raise SpectralError(msg)
    return LaplaceOperator(stiffness=stiffness, mass=mass, area=float(double_area.sum() / 2.0))


def _assemble(
    v: NDArray[np.float64], f: NDArray[np.int64], double_area: NDArray[np.float64], n: int
) -> tuple[
    NDArray[np.int32], NDArray[np.int32], NDArray[np.float64], NDArray[np.float64]
]:  # pragma: no cover
    """CSR arrays of W (rows sorted, duplicates summed, every diagonal entry stored) and the mass.

    Per face, the cotangent of the angle at each corner weighs the opposite edge:
    ``W[a, b] −= cot / 2`` both ways and ``W[a, a] += cot / 2``, ``W[b, b] += cot / 2``; each
    vertex gets a third of the face's area. A compiled loop: scipy's COO → CSR conversion with
    its duplicate summing was most of the operator's cost (2.5 of 4.7 ms at 5000 vertices).
    """
    n_f = f.shape[0]
    count = np.ones(n + 1, dtype=np.int64)  # the diagonal entry of each row
    count[n] = 0
    for t in range(n_f):
        for c in range(3):
            count[f[t, c]] += 2  # two edges leave each corner
    start = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        start[i + 1] = start[i] + count[i]
    cols = np.empty(start[n], dtype=np.int64)
    vals = np.empty(start[n], dtype=np.float64)
    pos = start[:n].copy()
    diag = np.zeros(n)
    mass = np.zeros(n)
    for i in range(n):
        cols[pos[i]] = i
        vals[pos[i]] = 0.0
        pos[i] += 1
    for t in range(n_f):
        third = double_area[t] / 6.0
        for c in range(3):
            o, a, b = f[t, c], f[t, (c + 1) % 3], f[t, (c + 2) % 3]
            mass[o] += third
            ea0 = v[a, 0] - v[o, 0]
            ea1 = v[a, 1] - v[o, 1]
            ea2 = v[a, 2] - v[o, 2]
            eb0 = v[b, 0] - v[o, 0]
            eb1 = v[b, 1] - v[o, 1]
            eb2 = v[b, 2] - v[o, 2]
            w = 0.5 * (ea0 * eb0 + ea1 * eb1 + ea2 * eb2) / double_area[t]
            cols[pos[a]] = b
            vals[pos[a]] = -w
            pos[a] += 1
            cols[pos[b]] = a
            vals[pos[b]] = -w
            pos[b] += 1
            diag[a] += w
            diag[b] += w
    indptr = np.zeros(n + 1, dtype=np.int32)
    indices = np.empty(start[n], dtype=np.int32)
    data = np.empty(start[n], dtype=np.float64)
    k = 0
    for i in range(n):
        lo, hi = start[i], start[i + 1]
        for p in range(lo + 1, hi):  # insertion sort of the row by column (≈ 13 entries)
            cp, vp = cols[p], vals[p]
            q = p - 1
            while q >= lo and cols[q] > cp:
                cols[q + 1] = cols[q]
                vals[q + 1] = vals[q]
                q -= 1
            cols[q + 1] = cp
            vals[q + 1] = vp
        p = lo
        while p < hi:
            cp = cols[p]
            acc = 0.0
            while p < hi and cols[p] == cp:
                acc += vals[p]
                p += 1
            indices[k] = cp
            data[k] = diag[i] if cp == i else acc
            k += 1
        indptr[i + 1] = k
    return indptr, indices[:k].copy(), data[:k].copy(), mass


#: The compiled assembly loop (see :mod:`tcmap_cli._jit`).
load_compiled = lazy_kernel(_assemble)
