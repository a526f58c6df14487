"""Keep BLAS single-threaded on the per-frame hot path.

On this kind of machine two OpenBLAS threads make the small per-frame linear algebra 17–100×
slower (thread wake-up dominates ~500×30 products), so mapping runs under a one-thread limit.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

__all__ = ["single_thread_blas"]


@contextlib.contextmanager
def single_thread_blas() -> Iterator[None]:
    """Limit BLAS/OpenMP pools to one thread inside the block."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        yield
