"""Nearest-neighbour queries for the pointwise steps of ZoomOut.

In spectral space (dimension 5–60, a few hundred to a few thousand points) a brute-force search
by one matrix product in float32 beats KD-trees by 5–30×: ``‖q − p‖² = ‖q‖² − 2 q·p + ‖p‖²``,
minimised over ``p`` row by row. Rows are processed in chunks so the score block stays in
cache. In 3-D a KD-tree is used instead: pykdtree's where installed (exact, the same
neighbours; measured 3× faster to query and 5× to build than scipy's cKDTree at 500 points,
1.8× and 3× at 5000), else scipy's. pykdtree's OpenMP pool obeys the one-thread limit of the
hot path (``_threads.single_thread_blas``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

try:
    from pykdtree.kdtree import KDTree as _FastTree

    _HAVE_FAST = True
except ImportError:  # pragma: no cover - an optional speed-up
    _HAVE_FAST = False

__all__ = ["KdTree", "build_tree", "knn_3d", "nn_3d", "nn_brute"]

#: A 3-D KD-tree: ``query(points (m, 3) float64, k)`` → (distances, indices), as cKDTree's.
KdTree = Any


def build_tree(points: NDArray[np.float64]) -> KdTree:
    """A KD-tree over ``points`` (n, 3), for :func:`nn_3d` and :func:`knn_3d`."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    return _FastTree(pts) if _HAVE_FAST else cKDTree(pts)


def _query(tree: KdTree, queries: NDArray[np.floating], k: int) -> tuple[NDArray, NDArray]:
    if isinstance(tree, cKDTree):
        return tree.query(queries, k=k)
    return tree.query(np.ascontiguousarray(queries, dtype=np.float64), k=k)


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
    queries: NDArray[np.float64], points: NDArray[np.float64], tree: KdTree | None = None
) -> NDArray[np.int64]:
    """Nearest point (KD-tree) in 3-D: for each query (m, 3), an index into ``points`` (n, 3).

    ``tree`` is an already built ``build_tree(points)`` (or ``cKDTree``), to share between
    queries.
    """
    _, idx = _query(tree if tree is not None else build_tree(points), queries, 1)
    return idx.astype(np.int64)


def knn_3d(
    queries: NDArray[np.float64],
    points: NDArray[np.float64],
    k: int,
    tree: KdTree | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The ``k`` nearest points in 3-D: distances (m, k) in the points' unit and indices (m, k)."""
    k = min(k, len(points))
    dist, idx = _query(tree if tree is not None else build_tree(points), queries, k)
    if k == 1:
        dist, idx = dist[:, None], idx[:, None]
    return dist.astype(np.float64, copy=False), idx.astype(np.int64)
