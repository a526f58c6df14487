"""Nearest-neighbour queries for the pointwise steps of ZoomOut.

In spectral space (dimension 5–60, a few hundred to a few thousand points) a brute-force search
by one matrix product in float32 beats KD-trees by 5–30×: ``‖q − p‖² = ‖q‖² − 2 q·p + ‖p‖²``,
minimised over ``p`` row by row. Rows are processed in chunks so the score block stays in
cache. When a good guess of every row's match is known (the previous ZoomOut level's, or the
previous frame's), :func:`local_argmax` searches only the guess's neighbourhood instead (a
compiled loop over K ≪ n candidates, with a brute-force fall-back; see its docstring). In 3-D a
KD-tree is used instead: pykdtree's where installed (exact, the same
neighbours; measured 3× faster to query and 5× to build than scipy's cKDTree at 500 points,
1.8× and 3× at 5000), else scipy's. pykdtree's OpenMP pool obeys the one-thread limit of the
hot path (``_threads.single_thread_blas``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from tcmap_cli._jit import lazy_kernel

try:
    from pykdtree.kdtree import KDTree as _FastTree

    _HAVE_FAST = True
except ImportError:  # pragma: no cover - an optional speed-up
    _HAVE_FAST = False

__all__ = [
    "KdTree",
    "argmax_rows",
    "augmented",
    "build_tree",
    "knn_3d",
    "load_compiled",
    "local_argmax",
    "nn_3d",
    "nn_brute",
    "nn_local",
]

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
    # argmin ‖q−p‖² = argmax (q·p − ½‖p‖²) (‖q‖² is constant per row), one product per block.
    q, p = augmented(queries, points)
    pt = p.T  # a transposed view: BLAS reads it as is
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


def augmented(
    queries: NDArray[np.floating], points: NDArray[np.floating]
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Rows [1, q] (m, d + 1) and [−½‖p‖², p] (n, d + 1), float32: score q·p ranks like −‖q − p‖²."""
    q = np.empty((queries.shape[0], queries.shape[1] + 1), dtype=np.float32)
    q[:, 0] = 1.0
    q[:, 1:] = queries
    p = np.empty((points.shape[0], points.shape[1] + 1), dtype=np.float32)
    p[:, 1:] = points
    p[:, 0] = -0.5 * np.einsum("ij,ij->i", p[:, 1:], p[:, 1:])
    return q, p


def _local_search(
    q: NDArray[np.float32],
    p: NDArray[np.float32],
    d: int,
    prior: NDArray[np.int64],
    table: NDArray[np.int64],
    rim: int,
    rounds: int,
    out: NDArray[np.int64],
    unresolved: NDArray[np.bool_],
) -> None:  # pragma: no cover - compiled
    """Per row m, the best-scoring candidate of ``table[c]``, from c = prior[m].

    The search moves c to that best while it lies at rank ≥ ``rim`` of the table row, at most
    ``rounds`` times; ``unresolved[m]`` says it was still moving.
    """
    k = table.shape[1]
    for m in range(q.shape[0]):
        centre = prior[m]
        best_c = centre
        unresolved[m] = True
        for _ in range(rounds):
            best = np.float32(0.0)
            rank = -1
            for a in range(k):
                c = table[centre, a]
                s = np.float32(0.0)
                for t in range(d):
                    s += q[m, t] * p[c, t]
                if rank < 0 or s > best:
                    best, rank, best_c = s, a, c
            if rank < rim:
                unresolved[m] = False
                break
            centre = best_c
        out[m] = best_c


_local_kernel = lazy_kernel(_local_search, reassociate=True)

#: Searches per row before :func:`local_argmax` falls back to brute force for it.
LOCAL_ROUNDS = 32
#: A neighbourhood's best at this rank or beyond moves the search (1: unless it is the centre).
LOCAL_RIM = 1
#: Every this many rows one is also searched among all points, to check the local search.
CHECK_EVERY = 16
#: A score short of the best by more than this (relative) is a wrong match, not a float32 tie.
TIE_TOL = 1e-5


def argmax_rows(
    q: NDArray[np.float32], p: NDArray[np.float32], d: int, rows: NDArray[np.int64]
) -> NDArray[np.int64]:
    """Brute force for some rows: the best row of ``p`` for each of ``q[rows]``, in blocks."""
    out = np.empty(len(rows), dtype=np.int64)
    p_t = p[:, :d].T
    for start in range(0, len(rows), CHUNK):
        block = rows[start : start + CHUNK]
        out[start : start + len(block)] = np.argmax(q[block, :d] @ p_t, axis=1)
    return out


def local_argmax(
    q: NDArray[np.float32],
    p: NDArray[np.float32],
    d: int,
    prior: NDArray[np.int64],
    table: NDArray[np.int64],
    *,
    rim: int | None = None,
    rounds: int = LOCAL_ROUNDS,
    check_every: int = CHECK_EVERY,
) -> tuple[NDArray[np.int64], bool]:
    """Row of ``p`` with the largest score ``q[m, :d] · p[:, :d]``, searched near a guess.

    Each row is scored against the neighbourhood ``table[c]`` of c = ``prior[m]``; while the
    best of it is not c itself (rank ≥ ``rim``), c moves there and the search repeats (at
    most ``rounds`` times, then brute force for that row). The result is the true best
    wherever the score has no other, higher, maximum away from the path, which holds when the
    guess is close and the score smooth over the points; it is checked: every
    ``check_every``-th row is also searched among all points, and if the local search got one
    of them wrong (short of the best by more than ``TIE_TOL``, relative: not a float32
    near-tie), every row is searched among all points (``check_every`` ≤ 0: no check).

    Parameters
    ----------
    q : (m, ≥ d) float32, C-contiguous, query rows (augmented: see :func:`augmented`).
    p : (n, ≥ d) float32, C-contiguous, point rows.
    d : number of leading columns scored.
    prior : (m,) int64, a guess of each row's best point (e.g. the previous level's match).
    table : (n, K) int64, each point's neighbourhood, nearest first (``table[c, 0] = c``).

    Returns
    -------
    (m,) int64 indices into ``p``, and whether the local search passed the check (False: the
    indices are brute force's).
    """
    m = q.shape[0]
    out = np.empty(m, dtype=np.int64)
    unresolved = np.empty(m, dtype=np.bool_)
    _local_kernel()(
        q, p, d, prior, table, LOCAL_RIM if rim is None else rim, rounds, out, unresolved
    )
    rows = np.flatnonzero(unresolved)
    out[rows] = argmax_rows(q, p, d, rows)
    if check_every <= 0:
        return out, True
    check = np.arange(d % check_every, m, check_every)  # other rows at each level
    ref = argmax_rows(q, p, d, check)
    qc = q[check, :d]
    s_ref = np.einsum("md,md->m", qc, p[ref, :d])
    s_out = np.einsum("md,md->m", qc, p[out[check], :d])
    if np.any(s_out < s_ref - TIE_TOL * np.abs(s_ref)):
        return argmax_rows(q, p, d, np.arange(m)), False
    return out, True


def nn_local(
    queries: NDArray[np.floating],
    points: NDArray[np.floating],
    prior: NDArray[np.int64],
    table: NDArray[np.int64],
) -> NDArray[np.int64]:
    """:func:`nn_brute` searched near ``prior`` (m,) in the neighbourhoods ``table`` (n, K)."""
    q, p = augmented(queries, points)
    return local_argmax(q, p, q.shape[1], prior, table)[0]


def load_compiled() -> None:
    """Load (or compile) the local-search kernel and run it once on a tiny input."""
    one = np.zeros((1, 1), dtype=np.float32)
    idx = np.zeros((1, 1), dtype=np.int64)
    local_argmax(one, one, 1, idx[0], idx)
