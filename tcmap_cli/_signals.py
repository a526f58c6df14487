"""Signal helpers shared by the pipeline and the batch client."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

__all__ = ["sigint_ignored"]


@contextlib.contextmanager
def sigint_ignored() -> Iterator[None]:
    """Ignore SIGINT (Ctrl-C) inside the block; a no-op outside the main thread.

    Used while final files are written (so a second Ctrl-C cannot leave them half-written) and
    while local Dask workers are spawned (so a terminal's Ctrl-C, which reaches the whole process
    group, does not kill them mid-recording: the client stops them cleanly instead).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
