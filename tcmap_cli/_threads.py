"""Keep BLAS and OpenCV single-threaded on the per-frame hot path.

On this kind of machine two OpenBLAS threads make the small per-frame linear algebra 17–100×
slower (thread wake-up dominates ~500×30 products), so mapping runs under a one-thread limit.
OpenCV's own pool does the same to a 640×480 segmentation when the mapper keeps the other core
busy (measured under load: 8–12 ms wall for 5 ms of work with two threads, 5.5 ms with one):
the frames are overlapped by a producer thread instead, one core each.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

__all__ = ["single_thread_blas"]


@contextlib.contextmanager
def single_thread_blas() -> Iterator[None]:
    """Limit BLAS/OpenMP pools and OpenCV's thread pool to one thread inside the block."""
    import cv2
    from threadpoolctl import threadpool_limits

    cv_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        with threadpool_limits(limits=1):
            yield
    finally:
        cv2.setNumThreads(cv_threads)
