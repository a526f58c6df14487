"""Compiled kernels, loaded on first use.

A few per-frame loops (Laplacian assembly, closest-point search, union-find) are compiled with
numba because no numpy/scipy call does them without large temporaries. numba is imported on the
first call, not with the modules, and the machine code comes from numba's on-disk cache after
the first run (≈ 0.5 s once per process; a few seconds to compile on a new machine).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = ["lazy_kernel"]


def lazy_kernel(fn: Callable[..., Any], *, reassociate: bool = False) -> Callable[[], Any]:
    """A loader for ``fn`` compiled with ``njit`` (cached on disk, GIL released).

    The loader's first call compiles or loads the kernel; later calls return the same one.
    ``reassociate`` lets LLVM reorder floating-point sums (fastmath ``reassoc`` and ``contract``
    only: infinities and NaN keep their meaning), which is what vectorises a dot product.
    """
    compiled: list[Any] = []
    fastmath: set[str] | bool = {"reassoc", "contract"} if reassociate else False

    def load() -> Any:
        if not compiled:
            import numba

            compiled.append(numba.njit(cache=True, nogil=True, fastmath=fastmath)(fn))
        return compiled[0]

    return load
