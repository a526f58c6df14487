"""Points on a triangle mesh: closest-point projection with barycentric coordinates.

The tracked points are kept on the retrieved surface between its vertices (sub-vertex tracking),
which needs, per frame, the closest point of ~500 query points on a ~1000-face mesh. Building a
BVH (open3d's RaycastingScene) per frame costs more than the whole query here, and trimesh's
proximity is slower still, so the search is done, in a compiled loop, on the faces around the
few nearest vertices: the triangle that contains the orthogonal projection is found exactly;
outside the mesh the barycentric coordinates are clamped (a point at most a fraction of a face
away from the boundary).

A mesh is queried in two consecutive frames (as the retrieved mesh, then as the previous one the
next basis is transferred from), so its KD-tree, vertex-to-face table and per-face terms are
kept per mesh object (weakly: they go with the mesh). The table and the face terms are stored
in the mesh itself, so a mesh prepared in a producer process (:func:`prepare_queries`) arrives
with them; the KD-tree does not pickle and is rebuilt (≈ 0.02 ms at 500 vertices).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli._jit import lazy_kernel
from tcmap_cli.mapping.nn import KdTree, build_tree, knn_3d
from tcmap_cli.mesh import Mesh

__all__ = [
    "SurfacePoints",
    "load_compiled",
    "mesh_neighbours",
    "mesh_tree",
    "prepare_queries",
    "project_to_surface",
    "vertex_faces",
]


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
        if values.ndim == 2 and values.dtype == np.float64:
            # A compiled loop: no (P, 3, c) gather (1.0 → 0.3 ms at 5000 points × 41).
            return _interpolate_kernel()(
                self.weights, self.vertex_ids, np.ascontiguousarray(values)
            )
        return np.einsum("pk,pk...->p...", self.weights, values[self.vertex_ids])


def _interpolate_rows(
    weights: NDArray[np.float64], ids: NDArray[np.int64], values: NDArray[np.float64]
) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """Row p: Σ_k weights[p, k] values[ids[p, k]], summed in the order k = 0, 1, 2."""
    out = np.empty((weights.shape[0], values.shape[1]))
    for p in range(weights.shape[0]):
        a, b, c = ids[p, 0], ids[p, 1], ids[p, 2]
        wa, wb, wc = weights[p, 0], weights[p, 1], weights[p, 2]
        for j in range(values.shape[1]):
            out[p, j] = wa * values[a, j] + wb * values[b, j] + wc * values[c, j]
    return out


_interpolate_kernel = lazy_kernel(_interpolate_rows)


def vertex_faces(mesh: Mesh) -> NDArray[np.int64]:
    """(n, v_max) int64: the faces around each vertex, padded with -1, in increasing order."""
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    return _vertex_faces_kernel()(faces, mesh.n_vertices)


def _vertex_faces(faces: NDArray[np.int64], n: int) -> NDArray[np.int64]:  # pragma: no cover
    """Counting sort of the face corners by vertex (0.1 ms against 2 ms for argsort at 5000)."""
    counts = np.zeros(n, dtype=np.int64)
    for f in range(faces.shape[0]):
        for c in range(3):
            counts[faces[f, c]] += 1
    out = np.full((n, max(counts.max() if n else 0, 1)), -1, dtype=np.int64)
    counts[:] = 0
    for f in range(faces.shape[0]):
        for c in range(3):
            v = faces[f, c]
            out[v, counts[v]] = f
            counts[v] += 1
    return out


_vertex_faces_kernel = lazy_kernel(_vertex_faces)


@dataclass(frozen=True, eq=False)
class _MeshQuery:
    """What closest-point queries on one mesh reuse: its vertex KD-tree and per-face terms."""

    tree: KdTree
    incident: NDArray[np.int64]
    face_terms: tuple[NDArray[np.float64], ...]


_QUERIES: weakref.WeakKeyDictionary[Mesh, _MeshQuery] = weakref.WeakKeyDictionary()
#: Key of the (vertex-face table, face terms) pair in a mesh's ``__dict__`` (beside its cached
#: properties; pickled with the mesh).
_ARRAYS = "_surface_query_arrays"


def _query_data(mesh: Mesh) -> _MeshQuery:
    data = _QUERIES.get(mesh)
    if data is None:
        arrays = mesh.__dict__.get(_ARRAYS)
        if arrays is None:
            arrays = (vertex_faces(mesh), _face_terms(mesh))
            mesh.__dict__[_ARRAYS] = arrays
        data = _MeshQuery(build_tree(mesh.vertices), *arrays)
        _QUERIES[mesh] = data
    return data


def prepare_queries(mesh: Mesh) -> None:
    """Compute what closest-point queries on ``mesh`` need, ahead of them (e.g. in a producer)."""
    _query_data(mesh)


def mesh_tree(mesh: Mesh) -> KdTree:
    """``build_tree(mesh.vertices)``, built once per mesh object."""
    return _query_data(mesh).tree


_NEIGHBOURS: weakref.WeakKeyDictionary[Mesh, dict[int, NDArray[np.int64]]] = (
    weakref.WeakKeyDictionary()
)


def mesh_neighbours(mesh: Mesh, k: int) -> NDArray[np.int64]:
    """(n, min(k, n)) int64: each vertex's k nearest vertices in 3-D, itself first (cached)."""
    tables = _NEIGHBOURS.setdefault(mesh, {})
    table = tables.get(k)
    if table is None:
        _, table = knn_3d(mesh.vertices, mesh.vertices, k, mesh_tree(mesh))
        # A duplicate vertex may come first in its twin's row: every vertex first in its own.
        for v in np.flatnonzero(table[:, 0] != np.arange(len(table))):
            others = table[v][table[v] != v]
            table[v] = np.concatenate([[v], others])[: table.shape[1]]
        table = np.ascontiguousarray(table)
        tables[k] = table
    return table


def project_to_surface(
    mesh: Mesh,
    queries: NDArray[np.float64],
    *,
    n_vertices: int = 2,
    tree: KdTree | None = None,
) -> SurfacePoints:
    """Closest point on ``mesh`` of each query (P, 3), searched around its nearest vertices.

    ``tree`` is an already built tree of ``mesh.vertices`` (default: :func:`mesh_tree`).
    """
    data = _query_data(mesh)
    _, near = knn_3d(queries, mesh.vertices, n_vertices, tree or data.tree)  # (P, k)
    org, e0, e1, d00, d01, d11, inv_den = data.face_terms
    q = np.ascontiguousarray(queries, dtype=np.float64)
    face, bary, points = _closest_kernel()(
        q, near, data.incident, org, e0, e1, d00, d01, d11, inv_den
    )
    return SurfacePoints(mesh.faces[face], bary, points)


def load_compiled() -> Any:
    """The compiled closest-point loop, loaded and run once on a tiny input.

    The mapper calls this when it is created, so that the ≈ 0.5 s of loading the kernel (numba
    compiles per signature on the first call) is not spent on its second frame.
    """
    _interpolate_kernel()(np.ones((1, 3)), np.zeros((1, 3), np.int64), np.ones((1, 1)))
    faces = np.zeros((1, 3), np.int64)
    faces.flags.writeable = False  # as a Mesh's faces (numba types read-only arrays apart)
    _vertex_faces_kernel()(faces, 1)
    kernel = _closest_kernel()
    q = np.zeros((1, 3))
    one = np.zeros((1, 3))
    kernel(q, np.zeros((1, 1), np.int64), np.zeros((1, 1), np.int64), one, one,
           one, *(np.ones(1) for _ in range(4)))  # fmt: skip
    return kernel


def _closest_on_candidates(
    queries: NDArray[np.float64],
    near: NDArray[np.int64],
    incident: NDArray[np.int64],
    org: NDArray[np.float64],
    e0: NDArray[np.float64],
    e1: NDArray[np.float64],
    d00: NDArray[np.float64],
    d01: NDArray[np.float64],
    d11: NDArray[np.float64],
    inv_den: NDArray[np.float64],
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:  # pragma: no cover
    """Per query, the closest point over the faces around its ``near`` vertices.

    The barycentric coordinates of the orthogonal projection onto each candidate's plane are
    clamped to ≥ 0 and renormalised; the candidate at the smallest distance wins (the first on
    ties). A compiled loop (numba) because the vectorised form gathers (P, candidates, 3)
    temporaries: 14 ms against 1 ms for 5000 queries.
    """
    n_q = queries.shape[0]
    face = np.zeros(n_q, dtype=np.int64)
    bary = np.zeros((n_q, 3))
    points = np.zeros((n_q, 3))
    for p in range(n_q):
        qx, qy, qz = queries[p, 0], queries[p, 1], queries[p, 2]
        best = np.inf
        for a in range(near.shape[1]):
            v = near[p, a]
            for slot in range(incident.shape[1]):
                c = incident[v, slot]
                if c < 0:
                    break
                dx, dy, dz = qx - org[c, 0], qy - org[c, 1], qz - org[c, 2]
                d20 = dx * e0[c, 0] + dy * e0[c, 1] + dz * e0[c, 2]
                d21 = dx * e1[c, 0] + dy * e1[c, 1] + dz * e1[c, 2]
                wv = (d11[c] * d20 - d01[c] * d21) * inv_den[c]
                ww = (d00[c] * d21 - d01[c] * d20) * inv_den[c]
                b0, b1, b2 = max(1.0 - wv - ww, 0.0), max(wv, 0.0), max(ww, 0.0)
                total = b0 + b1 + b2
                b0, b1, b2 = b0 / total, b1 / total, b2 / total
                ox = b1 * e0[c, 0] + b2 * e1[c, 0] - dx
                oy = b1 * e0[c, 1] + b2 * e1[c, 1] - dy
                oz = b1 * e0[c, 2] + b2 * e1[c, 2] - dz
                dist2 = ox * ox + oy * oy + oz * oz
                if dist2 < best:
                    best = dist2
                    face[p] = c
                    bary[p, 0], bary[p, 1], bary[p, 2] = b0, b1, b2
                    points[p, 0], points[p, 1], points[p, 2] = qx + ox, qy + oy, qz + oz
    return face, bary, points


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


_closest_kernel = lazy_kernel(_closest_on_candidates)
