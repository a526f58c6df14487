"""The producer thread: same items in the same order, errors re-raised, early stop joins."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import pytest

from tcmap_cli.pipeline.prefetch import prefetch


def _numbers(n: int, log: list[str]) -> Iterator[int]:
    try:
        for i in range(n):
            log.append(threading.current_thread().name)
            yield i
    finally:
        log.append("closed")


@pytest.mark.parametrize("depth", [0, 1, 3])
def test_prefetch_keeps_order(depth: int) -> None:
    log: list[str] = []
    assert list(prefetch(_numbers(50, log), depth, "producer")) == list(range(50))
    assert log[-1] == "closed"
    expected = "producer" if depth > 0 else threading.current_thread().name
    assert set(log[:-1]) == {expected}


def test_prefetch_reraises_after_the_items_before() -> None:
    def bad() -> Iterator[int]:
        yield 1
        yield 2
        raise ValueError("frame 3: broken")

    got = []
    with pytest.raises(ValueError, match="frame 3: broken"):
        for x in prefetch(bad(), 2):
            got.append(x)
    assert got == [1, 2]


def test_prefetch_early_stop_joins_the_producer() -> None:
    log: list[str] = []
    gen = prefetch(_numbers(10_000, log), 2, "producer-stop")
    assert next(gen) == 0
    gen.close()
    # The producer has stopped and closed its generator before close() returned.
    assert log[-1] == "closed"
    assert len(log) < 10
    assert not any(t.name == "producer-stop" for t in threading.enumerate())
