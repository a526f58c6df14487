"""Points on a triangle mesh: closest-point projection with barycentric coordinates.

The tracked points are kept on the retrieved surface between its vertices (sub-vertex tracking),
which needs, per frame, the closest point of ~500 query points on a ~1000-face mesh. Building a
BVH (open3d's RaycastingScene) per frame costs more than the whole query here, and trimesh's
proximity is slower still, so the search is done on the faces around the few nearest vertices:
the triangle that contains the orthogonal projection is found exactly; outside the mesh the
barycentric coordinates are clamped (a point at most a fraction of a face away from the
boundary).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.mapping.nn import knn_3d
from tcmap_cli.mesh import Mesh

__all__ = ["SurfacePoints", "project_to_surface", "vertex_faces"]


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


def project_to_surface(
    mesh: Mesh,
    queries: NDArray[np.float64],
    *,
    n_vertices: int = 2,
    incidence: NDArray[np.int64] | None = None,
) -> SurfacePoints:
    """Closest point on ``mesh`` of each query (P, 3), searched around its nearest vertices."""
    inc = vertex_faces(mesh) if incidence is None else incidence
    _, near = knn_3d(queries, mesh.vertices, n_vertices)  # (P, k)
    cand = inc[near].reshape(len(queries), -1)  # (P, k·v_max), -1 = padding
    valid = cand >= 0
    cand_safe = np.where(valid, cand, 0)
    tri = mesh.faces[cand_safe]  # (P, C, 3)
    v = mesh.vertices
    a, b, c = v[tri[..., 0]], v[tri[..., 1]], v[tri[..., 2]]
    q = queries[:, None, :]
    e0, e1, d = b - a, c - a, q - a
    d00 = np.einsum("pci,pci->pc", e0, e0)
    d01 = np.einsum("pci,pci->pc", e0, e1)
    d11 = np.einsum("pci,pci->pc", e1, e1)
    d20 = np.einsum("pci,pci->pc", d, e0)
    d21 = np.einsum("pci,pci->pc", d, e1)
    den = d00 * d11 - d01 * d01
    den = np.where(np.abs(den) > 1e-30, den, 1e-30)
    wv = (d11 * d20 - d01 * d21) / den
    ww = (d00 * d21 - d01 * d20) / den
    bary = np.stack([1.0 - wv - ww, wv, ww], axis=-1)
    bary = np.clip(bary, 0.0, None)
    bary /= bary.sum(axis=-1, keepdims=True)
    pts = bary[..., 0:1] * a + bary[..., 1:2] * b + bary[..., 2:3] * c
    dist2 = np.einsum("pci,pci->pc", pts - q, pts - q)
    dist2 = np.where(valid, dist2, np.inf)
    best = np.argmin(dist2, axis=1)
    rows = np.arange(len(queries))
    return SurfacePoints(tri[rows, best], bary[rows, best], pts[rows, best])
