"""Sparse factorisations of the shifted operator ``W − σA`` and block solves with them.

The warm eigensolver (:mod:`tcmap_cli.spectral.basis`) factors ``W − σA`` once per frame and
solves it for a block of ≈ 41 right-hand sides. σ lies inside the wanted spectrum, so the
matrix is symmetric and indefinite. Two factorisations:

* **Envelope LDLᵀ** (small meshes): the rows reordered by reverse Cuthill–McKee, then an
  LDLᵀ without pivoting over each row's envelope (from its first non-zero to the diagonal),
  in a compiled loop. On the bench's 486-vertex sheet the envelope holds ≈ 9.5 k entries and
  the factorisation (ordering included) costs ≈ 0.3 ms, against ≈ 0.9–1.1 ms for SuperLU,
  whose set-up dominates at that size; a 41-column solve costs 0.26 against 0.15 ms (more
  entries than SuperLU's sparser factors). Its cost grows with the envelope's width squared:
  factor + one solve 1.7 against 2.9 ms at 1040 vertices, 5.7 against 6.2 at 2035 (4 M
  multiply-adds), 10.2 against 9.0 at 3015. Above :data:`ENVELOPE_MAX_WORK` SuperLU is
  used. Without pivoting a pivot can come out tiny on an indefinite matrix: then this
  factorisation is given up for SuperLU (the eigensolver's residual check would catch a poor
  solve in any case; it only costs iterations).
* **SuperLU** (``scipy.sparse.linalg.splu``) in its symmetric mode, solved by a compiled
  substitution over its L and U (SuperLU's own solve goes column by column).

scipy has no symmetric-indefinite sparse factorisation with a block solve; hence the envelope
kernel, written here.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from numpy.typing import NDArray
from scipy.sparse.csgraph import reverse_cuthill_mckee

from tcmap_cli._jit import lazy_kernel

__all__ = ["ENVELOPE_MAX_WORK", "Factors", "factor_shifted", "load_compiled"]

#: Largest envelope work (Σ over rows of the envelope width², multiply-adds) factored by the
#: envelope LDLᵀ; above it SuperLU, whose fill-reducing ordering wins on larger meshes.
ENVELOPE_MAX_WORK = 3_000_000

#: A pivot no larger than this times the matrix's largest entry gives up the envelope LDLᵀ.
PIVOT_TOL = 1e-10


def _lu_solve(
    l_ptr: NDArray[np.int32],
    l_idx: NDArray[np.int32],
    l_val: NDArray[np.float64],
    u_ptr: NDArray[np.int32],
    u_idx: NDArray[np.int32],
    u_val: NDArray[np.float64],
    perm_r: NDArray[np.int32],
    perm_c: NDArray[np.int32],
    b: NDArray[np.float64],
) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """Solve ``A x = b`` (x, b: (n, r)) from ``Pr A Pc = L U``: L unit lower, U upper, both CSC.

    Column-oriented substitutions on the rows of the right-hand-side block: each stored entry
    updates one contiguous row of r values (a vectorised axpy).
    """
    n, r = b.shape
    y = np.empty_like(b)
    for i in range(n):
        y[perm_r[i], :] = b[i, :]
    for j in range(n):
        for p in range(l_ptr[j], l_ptr[j + 1]):
            i = l_idx[p]
            if i > j:
                v = l_val[p]
                for c in range(r):
                    y[i, c] -= v * y[j, c]
    for j in range(n - 1, -1, -1):
        d = 1.0
        for p in range(u_ptr[j], u_ptr[j + 1]):
            if u_idx[p] == j:
                d = u_val[p]
        for c in range(r):
            y[j, c] /= d
        for p in range(u_ptr[j], u_ptr[j + 1]):
            i = u_idx[p]
            if i < j:
                v = u_val[p]
                for c in range(r):
                    y[i, c] -= v * y[j, c]
    x = np.empty_like(b)
    for i in range(n):
        x[i, :] = y[perm_c[i], :]
    return x


def _envelope(
    indptr: NDArray[np.int32], indices: NDArray[np.int32], perm: NDArray[np.int32]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:  # pragma: no cover
    """Each reordered row's first envelope column (n,), the rows' offsets (n + 1,) and inverse.

    Row i of the reordered matrix is row ``perm[i]`` of the original; its envelope spans the
    columns ``first[i] .. i − 1`` and is stored at ``offs[i] .. offs[i + 1] − 1``.
    """
    n = perm.shape[0]
    inv = np.empty(n, dtype=np.int64)
    for i in range(n):
        inv[perm[i]] = i
    first = np.arange(n)
    for i in range(n):
        row = perm[i]
        for p in range(indptr[row], indptr[row + 1]):
            j = inv[indices[p]]
            if j < first[i]:
                first[i] = j
    offs = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        offs[i + 1] = offs[i] + i - first[i]
    return first, offs, inv


def _envelope_ldl(
    indptr: NDArray[np.int32],
    indices: NDArray[np.int32],
    data: NDArray[np.float64],
    perm: NDArray[np.int32],
    first: NDArray[np.int64],
    offs: NDArray[np.int64],
    inv: NDArray[np.int64],
    pivot_tol: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], bool]:  # pragma: no cover - compiled
    """LDLᵀ of the symmetric CSR matrix reordered by ``perm``, within the envelope.

    Returns L's envelope entries (offs[n],) (unit diagonal not stored), D (n,) and whether
    every pivot exceeds ``pivot_tol`` times the matrix's largest entry in magnitude (the
    factorisation stops at the first that does not).
    Row by row: g_ij = a_ij − Σ_k g_ik l_jk with g_ik = l_ik d_k, then l_ij = g_ij / d_j and
    d_i = a_ii − Σ_j g_ij l_ij.
    """
    n = perm.shape[0]
    env = np.zeros(offs[n])
    d = np.zeros(n)
    for i in range(n):
        row = perm[i]
        for p in range(indptr[row], indptr[row + 1]):
            j = inv[indices[p]]
            if j < i:
                env[offs[i] + j - first[i]] += data[p]
            elif j == i:
                d[i] += data[p]
    scale = 0.0
    for p in range(data.shape[0]):
        scale = max(scale, abs(data[p]))
    floor = pivot_tol * scale
    for i in range(n):
        fi = first[i]
        oi = offs[i] - fi  # env[oi + j] is row i's column j
        for j in range(fi, i):
            fj = first[j]
            oj = offs[j] - fj
            s = env[oi + j]
            for k in range(max(fi, fj), j):
                s -= env[oi + k] * env[oj + k]
            env[oi + j] = s
        di = d[i]
        for j in range(fi, i):
            g = env[oi + j]
            lij = g / d[j]
            env[oi + j] = lij
            di -= g * lij
        if not abs(di) > floor:  # also catches NaN
            return env, d, False
        d[i] = di
    return env, d, True


def _envelope_solve(
    env: NDArray[np.float64],
    d: NDArray[np.float64],
    first: NDArray[np.int64],
    offs: NDArray[np.int64],
    perm: NDArray[np.int32],
    b: NDArray[np.float64],
) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """Solve ``A x = b`` (n, r) from the envelope LDLᵀ of A reordered by ``perm``."""
    n, r = b.shape
    y = np.empty_like(b)
    for i in range(n):
        y[i, :] = b[perm[i], :]
    for i in range(n):
        oi = offs[i] - first[i]
        for k in range(first[i], i):
            v = env[oi + k]
            for c in range(r):
                y[i, c] -= v * y[k, c]
    for i in range(n):
        for c in range(r):
            y[i, c] /= d[i]
    for i in range(n - 1, -1, -1):
        oi = offs[i] - first[i]
        for k in range(first[i], i):
            v = env[oi + k]
            for c in range(r):
                y[k, c] -= v * y[i, c]
    x = np.empty_like(b)
    for i in range(n):
        x[perm[i], :] = y[i, :]
    return x


_solve_kernel = lazy_kernel(_lu_solve)
_envelope_kernel = lazy_kernel(_envelope)
_ldl_kernel = lazy_kernel(_envelope_ldl)
_envelope_solve_kernel = lazy_kernel(_envelope_solve)


class Factors:
    """A factorisation of ``W − σA``, solved for a block of right-hand sides at once.

    ``kind`` is "envelope" or "superlu". Build it with :func:`factor_shifted`.
    """

    def __init__(self, kind: str, arrays: tuple[NDArray, ...]) -> None:
        self.kind = kind
        self._arrays = arrays

    def solve(self, b: NDArray[np.float64]) -> NDArray[np.float64]:
        """The solution x (n, r) float64 of ``(W − σA) x = b`` for ``b`` (n, r) float64."""
        rhs = np.ascontiguousarray(b, dtype=np.float64)
        if self.kind == "envelope":
            return _envelope_solve_kernel()(*self._arrays, rhs)
        return _solve_kernel()(*self._arrays, rhs)


def _shifted(w: sp.csr_matrix, mass: NDArray[np.float64], sigma: float) -> sp.csr_matrix:
    """``W − σ diag(mass)`` with W's sparsity (the assembly here stores every diagonal entry)."""
    rows = np.repeat(np.arange(w.shape[0]), np.diff(w.indptr))
    on_diag = w.indices == rows
    if on_diag.sum() != w.shape[0]:  # an operator built elsewhere, without explicit diagonal
        return (w - sp.diags(sigma * mass)).tocsr()
    data = w.data.copy()
    data[on_diag] -= sigma * mass[w.indices[on_diag]]
    return sp.csr_matrix((data, w.indices, w.indptr), shape=w.shape)


def _superlu(a: sp.csr_matrix) -> Factors:
    # A is symmetric, so its CSR arrays are also those of its CSC form (no conversion).
    csc = sp.csc_matrix((a.data, a.indices, a.indptr), shape=a.shape)
    lu = sla.splu(
        csc, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1, options={"SymmetricMode": True}
    )
    low, up = lu.L, lu.U
    return Factors("superlu", (low.indptr, low.indices, low.data, up.indptr, up.indices,
                               up.data, lu.perm_r, lu.perm_c))  # fmt: skip


def factor_shifted(
    w: sp.csr_matrix, mass: NDArray[np.float64], sigma: float, *, envelope: bool = True
) -> Factors:
    """Factorise the symmetric ``W − σ diag(mass)``: the envelope LDLᵀ where it is cheap.

    ``w`` (n, n) CSR, symmetric; ``mass`` (n,) m². ``envelope`` False: always SuperLU.

    Raises
    ------
    RuntimeError
        From SuperLU, when the matrix is exactly singular.
    """
    a = _shifted(w, mass, sigma)
    if envelope:
        perm = reverse_cuthill_mckee(a, symmetric_mode=True)
        first, offs, inv = _envelope_kernel()(a.indptr, a.indices, perm)
        widths = np.arange(len(first)) - first
        if float(np.dot(widths, widths)) <= ENVELOPE_MAX_WORK:
            env, d, ok = _ldl_kernel()(a.indptr, a.indices, a.data, perm, first, offs, inv,
                                       PIVOT_TOL)  # fmt: skip
            if ok:
                return Factors("envelope", (env, d, first, offs, perm))
    return _superlu(a)


def load_compiled() -> None:
    """Load (or compile) the factorisation and solve kernels and run them on a tiny input."""
    a = sp.csr_matrix(np.array([[2.0, -1.0], [-1.0, 2.0]]))
    for envelope in (True, False):
        factor_shifted(a, np.ones(2), 0.5, envelope=envelope).solve(np.ones((2, 1)))
