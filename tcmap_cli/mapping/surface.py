"""Points on a triangle mesh: closest-point projection with barycentric coordinates.

The tracked points are kept on the retrieved surface between its vertices (sub-vertex tracking),
which needs, per frame, the closest point of ~500 query points on a ~1000-face mesh. Building a
BVH (open3d's RaycastingScene) per frame costs more than the whole query here, and trimesh's
proximity is slower still, so the search is done on the faces around the few nearest vertices:
the triangle that contains the orthogonal projection is found exactly; outside the mesh the
barycentric coordinates are clamped (a point at most a fraction of a face away from the
boundary).

A mesh is queried in two consecutive frames (as the retrieved mesh, then as the previous one the
next basis is transferred from), so its KD-tree, vertex-to-face table and per-face terms are
kept per mesh object (weakly: they go with the mesh).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from tcmap_cli.mapping.nn import knn_3d
from tcmap_cli.mesh import Mesh

__all__ = ["SurfacePoints", "mesh_tree", "project_to_surface", "vertex_faces"]


@dataclass(frozen=True, eq=False)
class SurfacePoints:
    """Points on a mesh as barycentric combinations of a face's vertices.

    Attributes
    ----------
    vertex_ids : (P, 3) int64, the three vertices of the face each point lies on.
    weights : (P, 3) float64, barycentric weights (≥ 0, rows sum to 1).
    points : (P, 3) float64, metres, the points (``weights``-combination of the vertices).
    """

    vertex_ids: NDArray[np.int64]
    weights: NDArray[np.float64]
    points: NDArray[np.float64]

    def interpolate(self, values: NDArray[np.float64]) -> NDArray[np.float64]:
        """Barycentric interpolation of per-vertex ``values`` (n, ...) at the points."""
        return np.einsum("pk,pk...->p...", self.weights, values[self.vertex_ids])


def vertex_faces(mesh: Mesh) -> NDArray[np.int64]:
    """(n, v_max) int64: the faces around each vertex, padded with -1."""
    f = mesh.faces.ravel()
    face_of = np.repeat(np.arange(mesh.n_faces), 3)
    order = np.argsort(f, kind="stable")
    f_sorted = f[order]
    counts = np.bincount(f_sorted, minlength=mesh.n_vertices)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(len(f_sorted)) - starts[f_sorted]
    out = np.full((mesh.n_vertices, max(int(counts.max()), 1)), -1, dtype=np.int64)
    out[f_sorted, slot] = face_of[order]
    return out


@dataclass(frozen=True, eq=False)
class _MeshQuery:
    """What closest-point queries on one mesh reuse: its vertex KD-tree and per-face terms."""

    tree: cKDTree
    incident: NDArray[np.int64]
    face_terms: tuple[NDArray[np.float64], ...]


_QUERIES: weakref.WeakKeyDictionary[Mesh, _MeshQuery] = weakref.WeakKeyDictionary()


def _query_data(mesh: Mesh) -> _MeshQuery:
    data = _QUERIES.get(mesh)
    if data is None:
        data = _MeshQuery(cKDTree(mesh.vertices), vertex_faces(mesh), _face_terms(mesh))
        _QUERIES[mesh] = data
    return data


def mesh_tree(mesh: Mesh) -> cKDTree:
    """``cKDTree(mesh.vertices)``, built once per mesh object."""
    return _query_data(mesh).tree


def project_to_surface(
    mesh: Mesh,
    queries: NDArray[np.float64],
    *,
    n_vertices: int = 2,
    tree: cKDTree | None = None,
) -> SurfacePoints:
    """Closest point on ``mesh`` of each query (P, 3), searched around its nearest vertices.

    ``tree`` is an already built ``cKDTree(mesh.vertices)`` (default: :func:`mesh_tree`).
    """
    data = _query_data(mesh)
    inc = data.incident
    _, near = knn_3d(queries, mesh.vertices, n_vertices, tree or data.tree)  # (P, k)
    cand = inc[near].reshape(len(queries), -1)  # (P, k·v_max), -1 = padding
    valid = cand >= 0
    cand = np.where(valid, cand, 0)
    # Per-face terms once (F,), then per candidate only the query-dependent ones.
    org, e0, e1, d00, d01, d11, inv_den = data.face_terms
    d = queries[:, None, :] - org[cand]  # (P, C, 3)
    f0, f1 = e0[cand], e1[cand]
    d20 = np.einsum("pci,pci->pc", d, f0)
    d21 = np.einsum("pci,pci->pc", d, f1)
    c00, c01, c11, inv = d00[cand], d01[cand], d11[cand], inv_den[cand]
    wv = (c11 * d20 - c01 * d21) * inv
    ww = (c00 * d21 - c01 * d20) * inv
    bary = np.clip(np.stack([1.0 - wv - ww, wv, ww], axis=-1), 0.0, None)
    bary /= bary.sum(axis=-1, keepdims=True)
    off = bary[..., 1:2] * f0 + bary[..., 2:3] * f1 - d  # closest point − query
    dist2 = np.where(valid, np.einsum("pci,pci->pc", off, off), np.inf)
    best = np.argmin(dist2, axis=1)
    rows = np.arange(len(queries))
    face = cand[rows, best]
    return SurfacePoints(mesh.faces[face], bary[rows, best], queries + off[rows, best])


def _face_terms(mesh: Mesh) -> tuple[NDArray[np.float64], ...]:
    """Per face: first vertex, both edges from it, their Gram entries and 1 / determinant."""
    v = mesh.vertices
    f = mesh.faces
    org = v[f[:, 0]]
    e0 = v[f[:, 1]] - org
    e1 = v[f[:, 2]] - org
    d00 = np.einsum("fi,fi->f", e0, e0)
    d01 = np.einsum("fi,fi->f", e0, e1)
    d11 = np.einsum("fi,fi->f", e1, e1)
    den = d00 * d11 - d01 * d01
    inv_den = 1.0 / np.where(np.abs(den) > 1e-30, den, 1e-30)
    return org, e0, e1, d00, d01, d11, inv_den
