"""Produce items in a background thread, a bounded number ahead of their consumer.

The run loop maps frame k while the next frames are read, segmented and meshed. Both sides
spend most of their time in numpy, scipy, OpenCV and the decompressors, which release the GIL,
so on two cores the stages overlap instead of running one after another. Items arrive in the
producer's order, so the outputs are the same as without the thread.

Hand-written (a queue and a thread, ~60 lines) because ``concurrent.futures`` has no bounded
"generator ahead" and a thread pool would not keep the one generator on one thread.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Generator, Iterable
from typing import TypeVar, cast

__all__ = ["prefetch"]

T = TypeVar("T")

#: How often (s) a blocked producer checks whether the consumer has gone.
_POLL_S = 0.05


class _End:
    """Marks the end of the items, or carries the producer's exception."""

    def __init__(self, error: BaseException | None = None) -> None:
        self.error = error


def _produce(items: Iterable[T], out: queue.Queue[object], stop: threading.Event) -> None:
    it = iter(items)
    end = _End()
    try:
        for item in it:
            while not stop.is_set():
                try:
                    out.put(item, timeout=_POLL_S)
                    break
                except queue.Full:
                    continue
            if stop.is_set():
                break
    except BaseException as err:  # handed to the consumer, re-raised there
        end = _End(err)
    finally:
        close = getattr(it, "close", None)
        if close is not None:
            close()  # the generator's own clean-up runs on the thread that ran it
    while not stop.is_set():
        try:
            out.put(end, timeout=_POLL_S)
            return
        except queue.Full:
            continue


def prefetch(
    items: Iterable[T], depth: int = 2, name: str = "tcmap-prefetch"
) -> Generator[T, None, None]:
    """Yield the items of ``items`` in order, produced up to ``depth`` ahead in a thread.

    An exception raised while producing is re-raised here, after the items produced before it.
    When the consumer stops early (``break``, an exception, Ctrl-C), the producer is told to
    stop and joined before this generator returns, so the iterable's resources can be released
    right after. ``depth`` < 1 iterates ``items`` on the calling thread (no thread).
    """
    if depth < 1:
        yield from items
        return
    out: queue.Queue[object] = queue.Queue(maxsize=depth)
    stop = threading.Event()
    thread = threading.Thread(target=_produce, args=(items, out, stop), name=name, daemon=True)
    thread.start()
    try:
        while True:
            item = out.get()
            if isinstance(item, _End):
                if item.error is not None:
                    raise item.error
                return
            yield cast(T, item)
    finally:
        stop.set()
        thread.join()
