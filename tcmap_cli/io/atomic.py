"""Write files so that a crash or Ctrl-C never leaves a half-written result.

Everything tcmap writes goes through :func:`atomic_path`: the caller writes to a temporary file in
the destination folder, which is renamed over the destination only when the block succeeds.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_path"]


@contextlib.contextmanager
def atomic_path(dest: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``dest``; rename it onto ``dest`` if the block succeeds.

    The temporary file keeps ``dest``'s suffix (some writers pick the format from it). On an
    exception the temporary file is removed and ``dest`` is left as it was.
    """
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{dest.name}.", suffix=f".tmp{dest.suffix}", dir=dest.parent
    )
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        tmp_path.replace(dest)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()
