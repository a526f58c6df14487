"""Frictionless contact of the ARAP object with the table: a floor for the free vertices.

The table is the plane z = ``floor`` (world frame, z up). No free vertex of the object goes
below it: the ARAP energy (spokes and rims, cotangent weights, one rotation per vertex; the
energy libigl's ``arap_solve`` minimises) is minimised by local/global iterations in which the
global step's z system is solved as a bound-constrained quadratic programme,

    min_z  ½ zᵀ L z − bᵀ z   subject to   z_i ≥ floor for every free vertex i,

by a primal-dual active-set method: the vertices on the table (the active set A) are held at
``z = floor`` in the z system only, and the set is updated once per local/global iteration from
the solution (a free vertex below the floor joins, a vertex on the table whose contact force
λ_i would pull it down leaves); after the last iteration, the z system is solved again with the
last rotations until the set repeats (at most 8 times), and a vertex still below is put on the
table. The x and y systems are those without contact: a vertex on the table slides freely on it
(**no friction**), and the rest of the shape responds through the next local steps. The gripper
handles are prescribed (``ArapModel`` puts a held vertex below the floor on it first).

Cost: the x/y system (handles fixed, K) is factorised once. The held z values come from the
handles-only solution z₀ = K⁻¹ c and the contact forces λ on A, (E_Aᵀ K⁻¹ E_A) λ = floor − z₀_A,
z = z₀ + K⁻¹ E_A λ: a dense |A| × |A| Cholesky per update instead of a sparse factorisation
(the rows of K⁻¹ of the vertices that met the table are kept for the run). The local step and
the right-hand side are one compiled loop (:func:`_arap_rhs`). Meshes with more than 5000 free
vertices factorise the z system per active set instead.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
from numpy.typing import NDArray
from scipy import sparse
from scipy.linalg import lapack
from scipy.sparse.linalg import splu

from tcmap_cli._jit import lazy_kernel
from tcmap_cli.mesh import Mesh

__all__ = ["TableContact"]

#: z solves after the last local/global iteration at most, for the active set to settle.
_MAX_SET_UPDATES = 8
#: z systems (one per active set) kept factorised, for meshes too large for the response rows.
_CACHE = 16
#: Entries (8 bytes each) of K⁻¹ at most (the rows of the vertices met so far are kept): for a
#: mesh with more than 5000 free vertices the z systems are factorised per active set instead
#: (≈ 3 ms each at 500 vertices; the last few cached).
_MAX_RESPONSE_ENTRIES = 25_000_000


def _cot_edges(rest: Mesh) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """Each face's three edges: (3F,) tails i, heads j and weights cot(opposite angle) / 2."""
    v, f = rest.vertices, np.asarray(rest.faces, dtype=np.int64)
    i = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    j = np.concatenate([f[:, 2], f[:, 0], f[:, 1]])
    k = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])  # the vertex opposite edge (i, j)
    a, b = v[i] - v[k], v[j] - v[k]
    cross = np.linalg.norm(np.cross(a, b), axis=1)
    w = 0.5 * np.einsum("ed,ed->e", a, b) / np.maximum(cross, 1e-300)
    return i, j, w


def _arap_rhs(
    x: NDArray[np.float64],
    faces: NDArray[np.int64],
    weights: NDArray[np.float64],
    rest_edges: NDArray[np.float64],
) -> NDArray[np.float64]:  # pragma: no cover
    """The local step and the global step's right-hand side: (n, 3) float64.

    ``x`` (n, 3) m the current vertices; ``faces`` (F, 3); edge k of face f joins its corners
    k + 1 and k + 2 (mod 3), with weight ``weights[f, k]`` (cot of corner k's angle / 2) and rest
    vector ``rest_edges[f, k]`` (3,) m. Each vertex's rotation maximises tr(R S) for its
    covariance S = Σ w d xᵀ over the edges of its faces (spokes and rims), by Horn's
    quaternion method (the eigenvector of the largest eigenvalue of a 4 × 4 symmetric matrix,
    by cyclic Jacobi sweeps): always a proper rotation, also for the rank-2 covariance of a flat
    patch, with no 3 × 3 SVD per vertex (numpy's batched one takes 3 µs a matrix). Then
    b_i = Σ_edges (i, j) w/3 (R_a + R_b + R_c) d over the edges' faces (a, b, c).
    """
    n, m = x.shape[0], faces.shape[0]
    cov = np.zeros((n, 3, 3))
    for f in range(m):
        for k in range(3):
            i, j = faces[f, (k + 1) % 3], faces[f, (k + 2) % 3]
            w = weights[f, k]
            for a in range(3):
                wd = w * rest_edges[f, k, a]
                for b in range(3):
                    val = wd * (x[i, b] - x[j, b])
                    for c in range(3):
                        cov[faces[f, c], a, b] += val
    rot = np.empty((n, 3, 3))
    h = np.empty((4, 4))
    v = np.empty((4, 4))
    for k in range(n):
        s = cov[k]
        sxx, sxy, sxz = s[0, 0], s[0, 1], s[0, 2]
        syx, syy, syz = s[1, 0], s[1, 1], s[1, 2]
        szx, szy, szz = s[2, 0], s[2, 1], s[2, 2]
        h[0, 0], h[1, 1] = sxx + syy + szz, sxx - syy - szz
        h[2, 2], h[3, 3] = -sxx + syy - szz, -sxx - syy + szz
        h[0, 1], h[0, 2], h[0, 3] = syz - szy, szx - sxz, sxy - syx
        h[1, 2], h[1, 3], h[2, 3] = sxy + syx, szx + sxz, syz + szy
        for p in range(4):
            for q in range(p):
                h[p, q] = h[q, p]
            for q in range(4):
                v[p, q] = 1.0 if p == q else 0.0
        for _ in range(12):
            off, diag = 0.0, 0.0
            for p in range(4):
                diag += h[p, p] * h[p, p]
                for q in range(p + 1, 4):
                    off += h[p, q] * h[p, q]
            if off <= 1e-28 * diag or off == 0.0:
                break
            for p in range(3):
                for q in range(p + 1, 4):
                    hpq = h[p, q]
                    if hpq == 0.0:
                        continue
                    theta = (h[q, q] - h[p, p]) / (2.0 * hpq)
                    t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                    if theta < 0.0:
                        t = -t
                    c = 1.0 / np.sqrt(t * t + 1.0)
                    sn = t * c
                    for r in range(4):
                        hrp, hrq = h[r, p], h[r, q]
                        h[r, p], h[r, q] = c * hrp - sn * hrq, sn * hrp + c * hrq
                    for r in range(4):
                        hpr, hqr = h[p, r], h[q, r]
                        h[p, r], h[q, r] = c * hpr - sn * hqr, sn * hpr + c * hqr
                    for r in range(4):
                        vrp, vrq = v[r, p], v[r, q]
                        v[r, p], v[r, q] = c * vrp - sn * vrq, sn * vrp + c * vrq
        best = 0
        for p in range(1, 4):
            if h[p, p] > h[best, best]:
                best = p
        qw, qx, qy, qz = v[0, best], v[1, best], v[2, best], v[3, best]
        norm = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw, qx, qy, qz = qw / norm, qx / norm, qy / norm, qz / norm
        r = rot[k]
        r[0, 0] = 1.0 - 2.0 * (qy * qy + qz * qz)
        r[0, 1] = 2.0 * (qx * qy - qw * qz)
        r[0, 2] = 2.0 * (qx * qz + qw * qy)
        r[1, 0] = 2.0 * (qx * qy + qw * qz)
        r[1, 1] = 1.0 - 2.0 * (qx * qx + qz * qz)
        r[1, 2] = 2.0 * (qy * qz - qw * qx)
        r[2, 0] = 2.0 * (qx * qz - qw * qy)
        r[2, 1] = 2.0 * (qy * qz + qw * qx)
        r[2, 2] = 1.0 - 2.0 * (qx * qx + qy * qy)
    out = np.zeros((n, 3))
    for f in range(m):
        fa, fb, fc = faces[f, 0], faces[f, 1], faces[f, 2]
        for k in range(3):
            i, j = faces[f, (k + 1) % 3], faces[f, (k + 2) % 3]
            w3 = weights[f, k] / 3.0
            for a in range(3):
                val = 0.0
                for b in range(3):
                    val += (rot[fa, a, b] + rot[fb, a, b] + rot[fc, a, b]) * rest_edges[f, k, b]
                out[i, a] += w3 * val
                out[j, a] -= w3 * val
    return out


_rhs_kernel = lazy_kernel(_arap_rhs)


class TableContact:
    """ARAP local/global iterations with the free vertices kept on or above z = ``floor``.

    Parameters
    ----------
    rest : Mesh, the rest shape (n vertices, metres, world frame).
    fixed : (b,) int64, the handles' vertex ids (prescribed positions).
    floor : float, metres, world z of the table as the object's vertices meet it.
    max_iter : int, local/global iterations per solve.
    """

    def __init__(self, rest: Mesh, fixed: NDArray[np.int64], floor: float, max_iter: int) -> None:
        n, m = rest.n_vertices, rest.n_faces
        self.floor = float(floor)
        self.max_iter = int(max_iter)
        self._fixed = np.zeros(n, dtype=bool)
        self._ids = np.asarray(fixed, dtype=np.int64)
        self._fixed[self._ids] = True
        i, j, w = _cot_edges(rest)
        e = len(i)
        # (3F, n): the faces' edge vectors x_i − x_j (edge k of face f at row k F + f)
        inc = sparse.csr_matrix(
            (np.tile([1.0, -1.0], e), (np.repeat(np.arange(e), 2), np.c_[i, j].ravel())),
            shape=(e, n),
        )
        self._lap = (inc.T @ sparse.diags(w) @ inc).tocsr()  # (n, n) cotangent Laplacian
        self._faces = np.ascontiguousarray(rest.faces, dtype=np.int64)
        self._weights = np.ascontiguousarray(w.reshape(3, m).T)  # (F, 3)
        edges = np.asarray(inc @ rest.vertices).reshape(3, m, 3)  # (3, F, 3) m
        self._rest_edges = np.ascontiguousarray(edges.transpose(1, 0, 2))  # (F, 3, 3) m
        self._factors: OrderedDict[bytes, _Factor] = OrderedDict()
        self._xy = _Factor(self._lap, self._fixed)
        self._pos = np.cumsum(~self._fixed) - 1  # (n,): index among the free vertices
        self._row_of = np.full(n, -1, dtype=np.int64)  # (n,): row of _rows, -1 = not solved yet
        self._rows = np.zeros((0, self._xy.n_free))

    def solve(self, start: NDArray[np.float64], fixed_positions: NDArray[np.float64]) -> NDArray:
        """(n, 3) float64 m: ARAP from ``start`` (n, 3) with the handles at ``fixed_positions``.

        ``fixed_positions`` (b, 3) m, in the order of the ids ``fixed``. The start's free
        vertices below the table are put on it first. Each local/global iteration updates the
        set of vertices on the table once; after the last, the z system is solved again with the
        last rotations until the set settles (at most a few times).
        """
        x = np.array(start, dtype=np.float64)
        x[self._ids] = fixed_positions
        free = ~self._fixed
        x[free & (x[:, 2] < self.floor), 2] = self.floor
        on = free & (x[:, 2] <= self.floor)
        xy = self._xy
        bz = np.zeros(len(x))
        for _ in range(self.max_iter):
            b = _rhs_kernel()(x, self._faces, self._weights, self._rest_edges)
            x[xy.free, :2] = xy.solve(b[xy.free, :2], x[~xy.free, :2])
            bz = b[:, 2]
            on, settled = self._z_step(x, bz, on)
        for _ in range(_MAX_SET_UPDATES):
            if settled:
                break
            on, settled = self._z_step(x, bz, on)
        # a set that has not settled may leave a vertex a little below: put it on the table
        np.maximum(x[:, 2], self.floor, out=x[:, 2], where=free)
        return x

    def _z_step(
        self, x: NDArray[np.float64], bz: NDArray[np.float64], on: NDArray[np.bool_]
    ) -> tuple[NDArray[np.bool_], bool]:
        """Solve the z system with the vertices ``on`` the table held there (in place in ``x``).

        Returns the next active set (primal-dual update: a vertex below the table joins, one
        the table would have to pull down leaves) and whether it is the same.
        """
        xy = self._xy
        z = x[:, 2]
        z[on] = self.floor
        rhs = bz[xy.free] - xy.coupling @ z[self._fixed]
        ids = np.flatnonzero(on)
        if xy.n_free**2 > _MAX_RESPONSE_ENTRIES:
            fac = self._z_factor(on)
            z[fac.free] = fac.solve(bz[fac.free], z[~fac.free])
            force = self._lap @ z - bz  # (n,): the table's push, > 0 up
        else:
            z0 = xy.solve(rhs, None)  # (n_free,): without the table
            force = np.zeros(len(z))
            if len(ids):
                # z = z0 + K⁻¹ E λ with E the active vertices' columns: (E^T K⁻¹ E) λ = floor − z0
                g = self._responses(ids)  # (a, n_free): rows of K⁻¹ (K symmetric)
                pos = self._pos[ids]
                lam = _spd_solve(g[:, pos], self.floor - z0[pos])
                z0 = z0 + lam @ g
                force[ids] = lam
            z[xy.free] = z0
            z[on] = self.floor
        free = ~self._fixed
        new = (on & (force >= 0.0)) | (free & ~on & (z < self.floor))
        return new, bool(np.array_equal(new, on))

    def _responses(self, ids: NDArray[np.int64]) -> NDArray[np.float64]:
        """(a, n_free) rows of K⁻¹ (the z response to a unit force) for the vertex ids (a,).

        Kept for the run: a vertex's row does not depend on the set; new ones are solved in one
        batch with the handles-only factorisation.
        """
        missing = ids[self._row_of[ids] < 0]
        if len(missing):
            unit = np.zeros((self._xy.n_free, len(missing)))
            unit[self._pos[missing], np.arange(len(missing))] = 1.0
            rows = np.ascontiguousarray(self._xy.solve(unit, None).T)
            self._row_of[missing] = len(self._rows) + np.arange(len(missing))
            self._rows = np.concatenate([self._rows, rows]) if len(self._rows) else rows
        return self._rows[self._row_of[ids]]

    def _z_factor(self, on: NDArray[np.bool_]) -> _Factor:
        key = on.tobytes()
        hit = self._factors.get(key)
        if hit is not None:
            self._factors.move_to_end(key)
            return hit
        fac = _Factor(self._lap, self._fixed | on)
        self._factors[key] = fac
        if len(self._factors) > _CACHE:
            self._factors.popitem(last=False)
        return fac


def _spd_solve(w: NDArray[np.float64], rhs: NDArray[np.float64]) -> NDArray[np.float64]:
    """Solve w λ = rhs for a symmetric positive definite w (a, a) by Cholesky (LAPACK posv)."""
    _, lam, info = lapack.dposv(w, rhs)
    if info != 0:  # not positive definite to working precision: least squares
        return np.asarray(np.linalg.lstsq(w, rhs, rcond=None)[0], dtype=np.float64)
    return np.asarray(lam, dtype=np.float64)


class _Factor:
    """The Laplacian's system for the vertices not ``held``, factorised (SuperLU)."""

    def __init__(self, lap: sparse.csr_matrix, held: NDArray[np.bool_]) -> None:
        self.free = ~held
        self.n_free = int(self.free.sum())
        rows = lap[self.free]
        self.coupling = rows[:, held].tocsr()
        self._lu = (
            splu(rows[:, self.free].tocsc(), permc_spec="MMD_AT_PLUS_A")
            if self.free.any()
            else None
        )

    def solve(self, rhs: NDArray[np.float64], held_values: NDArray[np.float64] | None) -> NDArray:
        """The free unknowns for right-hand side ``rhs`` and the held unknowns' values.

        ``held_values`` None: ``rhs`` already has the held unknowns' terms moved to it.
        """
        if self._lu is None:  # every vertex held (e.g. a flat sheet lying on the table)
            return np.asarray(rhs, dtype=np.float64)[:0]
        if held_values is not None:
            rhs = rhs - self.coupling @ held_values
        return self._lu.solve(rhs)
