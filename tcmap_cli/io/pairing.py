"""Pair colour and depth messages by header stamp, streaming, with bounded buffers.

Messages arrive roughly in stamp order. Each colour message is matched to the depth message with
the nearest stamp within ``tolerance``; a match is decided once a depth message at or after the
colour stamp has arrived (or the depth stream has ended), so later depth cannot be nearer when
streams are monotonic. Unmatched messages are counted as dropped. Buffers hold at most
``max_pending`` messages per stream, so memory does not grow with the recording.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

__all__ = ["PairingStats", "StampPairer"]


@dataclass
class PairingStats:
    """Counters filled while a recording is read (caller-owned, mutable on purpose).

    Attributes
    ----------
    color, depth, info : int, messages seen per stream.
    pairs : int, colour/depth pairs emitted.
    dropped_color, dropped_depth : int, messages that found no partner within the tolerance.
    max_offset_s : float, seconds, largest |colour − depth| stamp difference among the pairs.
    """

    color: int = 0
    depth: int = 0
    info: int = 0
    pairs: int = 0
    dropped_color: int = 0
    dropped_depth: int = 0
    max_offset_s: float = 0.0


class StampPairer:
    """Nearest-stamp pairing of two streams of ``(stamp_ns, message)``.

    Parameters
    ----------
    tolerance_ns : int, nanoseconds; the largest accepted stamp difference.
    stats : PairingStats to update.
    max_pending : int, buffer bound per stream.
    """

    def __init__(self, tolerance_ns: int, stats: PairingStats, max_pending: int = 32) -> None:
        self.tol = int(tolerance_ns)
        self.stats = stats
        self.max_pending = max_pending
        self._color: deque[tuple[int, Any]] = deque()
        self._depth: deque[tuple[int, Any]] = deque()

    def add_color(self, stamp: int, msg: Any) -> Iterator[tuple[int, Any, int, Any]]:
        """Add a colour message; yield the pairs ``(c_stamp, c_msg, d_stamp, d_msg)`` decided."""
        self.stats.color += 1
        self._color.append((stamp, msg))
        if len(self._color) > self.max_pending:
            self._color.popleft()
            self.stats.dropped_color += 1
        yield from self._drain(final=False)

    def add_depth(self, stamp: int, msg: Any) -> Iterator[tuple[int, Any, int, Any]]:
        """Add a depth message; yield the pairs now decided."""
        self.stats.depth += 1
        self._depth.append((stamp, msg))
        if len(self._depth) > self.max_pending:
            self._depth.popleft()
            self.stats.dropped_depth += 1
        yield from self._drain(final=False)

    def finish(self) -> Iterator[tuple[int, Any, int, Any]]:
        """End of both streams: decide the remaining pairs, count the rest as dropped."""
        yield from self._drain(final=True)
        self.stats.dropped_color += len(self._color)
        self.stats.dropped_depth += len(self._depth)
        self._color.clear()
        self._depth.clear()

    def _drain(self, final: bool) -> Iterator[tuple[int, Any, int, Any]]:
        while self._color:
            c_stamp, c_msg = self._color[0]
            while self._depth and self._depth[0][0] < c_stamp - self.tol:
                self._depth.popleft()
                self.stats.dropped_depth += 1
            if not self._depth:
                if not final:
                    return  # its depth may still come
                self._color.popleft()
                self.stats.dropped_color += 1
                continue
            if self._depth[-1][0] < c_stamp and not final:
                return  # a nearer depth message may still come
            best = min(range(len(self._depth)), key=lambda i: abs(self._depth[i][0] - c_stamp))
            d_stamp, d_msg = self._depth[best]
            self._color.popleft()
            if abs(d_stamp - c_stamp) > self.tol:
                self.stats.dropped_color += 1
                continue
            for _ in range(best):
                self._depth.popleft()
                self.stats.dropped_depth += 1
            self._depth.popleft()
            self.stats.pairs += 1
            self.stats.max_offset_s = max(self.stats.max_offset_s, abs(d_stamp - c_stamp) / 1e9)
            yield c_stamp, c_msg, d_stamp, d_msg
