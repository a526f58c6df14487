"""Nearest-neighbour queries for the pointwise steps of ZoomOut.

In spectral space (dimension 5–60, a few hundred to a few thousand points) a brute-force search
by one matrix product in float32 beats KD-trees by 5–30×: ``‖q − p‖² = ‖q‖² − 2 q·p + ‖p‖²``,
minimised over ``p`` row by row. Rows are processed in chunks so the score block stays in
cache. In 3-D a KD-tree (scipy's cKDTree) is used instead.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

__all__ = ["knn_3d", "nn_3d", "nn_brute"]

#: Query rows per block: 64 × 5000 float32 scores stay in a core's L2 cache (measured at 5000
#: points, dimension 34: 23 ms against 32 ms for blocks of 512 rows).
CHUNK = 64


def nn_brute(queries: NDArray[np.floating], points: NDArray[np.floating]) -> NDArray[np.int64]:
    """Index of the nearest row of ``points`` (n, d) for each row of ``queries`` (m, d).

    Exact up to float32 rounding of the distances (ties may resolve differently from float64).
    """
    # argmin ‖q−p‖² = argmax (q·p − ½‖p‖²) (‖q‖² is constant per row), one product per block:
    # the queries get a leading column of ones and the points the row −½‖p‖².
    d = queries.shape[1]
    q = np.empty((queries.shape[0], d + 1), dtype=np.float32)
    q[:, 0] = 1.0
    q[:, 1:] = queries
    pt = np.empty((d + 1, points.shape[0]), dtype=np.float32)
    pt[1:] = points.T
    pt[0] = -0.5 * np.einsum("ij,ij->i", pt[1:].T, pt[1:].T)
    out = np.empty(q.shape[0], dtype=np.int64)
    block = np.empty((min(CHUNK, q.shape[0]), pt.shape[1]), dtype=np.float32)
    for start in range(0, q.shape[0], CHUNK):
        stop = min(start + CHUNK, q.shape[0])
        scores = block[: stop - start]
        np.matmul(q[start:stop], pt, out=scores)
        out[start:stop] = np.argmax(scores, axis=1)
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
