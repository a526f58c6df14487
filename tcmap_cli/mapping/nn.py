"""Nearest-neighbour queries for the pointwise steps of ZoomOut.

In spectral space (dimension 5–60, a few hundred to a few thousand points) a brute-force search
by one matrix product in float32 beats KD-trees by 5–30× (measured, docs/mapper.md): ``‖q − p‖² = ‖q‖² −
2 q·p + ‖p‖²``, minimised over ``p`` row by row. Rows are processed in chunks so the distance
block stays in cache. In 3-D a KD-tree (scipy's cKDTree) is used instead.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

__all__ = ["knn_3d", "nn_3d", "nn_brute"]

CHUNK = 512


def nn_brute(queries: NDArray[np.floating], points: NDArray[np.floating]) -> NDArray[np.int64]:
    """Index of the nearest row of ``points`` (n, d) for each row of ``queries`` (m, d).

    Exact up to float32 rounding of the distances (ties may resolve differently from float64).
    """
    q = np.ascontiguousarray(queries, dtype=np.float32)
    p = np.ascontiguousarray(points, dtype=np.float32)
    half_p2 = 0.5 * np.einsum("ij,ij->i", p, p)
    out = np.empty(q.shape[0], dtype=np.int64)
    pt = p.T  # BLAS takes the transpose as a flag: no copy
    for start in range(0, q.shape[0], CHUNK):
        # argmin ‖q−p‖² = argmin (½‖p‖² − q·p): ‖q‖² is constant per row.
        block = q[start : start + CHUNK] @ pt
        np.subtract(half_p2, block, out=block)
        out[start : start + CHUNK] = np.argmin(block, axis=1)
    return out


def nn_3d(
    queries: NDArray[np.float64], points: NDArray[np.float64], tree: cKDTree | None = None
) -> NDArray[np.int64]:
    """Nearest point (KD-tree) in 3-D: for each query (m, 3), an index into ``points`` (n, 3).

    ``tree`` is an already built ``cKDTree(points)``, to share between queries.
    """
    _, idx = (tree or cKDTree(points)).query(queries, k=1)
    return idx.astype(np.int64)


def knn_3d(
    queries: NDArray[np.float64],
    points: NDArray[np.float64],
    k: int,
    tree: cKDTree | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The ``k`` nearest points in 3-D: distances (m, k) in the points' unit and indices (m, k)."""
    k = min(k, len(points))
    dist, idx = (tree or cKDTree(points)).query(queries, k=k)
    if k == 1:
        dist, idx = dist[:, None], idx[:, None]
    return dist, idx.astype(np.int64)
