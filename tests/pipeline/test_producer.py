"""The producer process: same items in order, errors re-raised, no orphan left behind."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tcmap_cli.errors import InputError
from tcmap_cli.pipeline.producer import can_fork, process_prefetch

pytestmark = pytest.mark.skipif(not can_fork(), reason="needs fork")


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


def _pids(n: int) -> Iterator[tuple[int, int]]:
    for i in range(n):
        yield i, os.getpid()


def test_a_fork_after_multithreaded_opencv_work_does_not_hang() -> None:
    # Idle OpenCV workers in the parent left the child's one-thread limit waiting for ever in
    # pthread_cond_destroy: every run of this script hung on its first fork.
    script = textwrap.dedent("""
        import cv2, numpy as np
        from tcmap_cli.pipeline.producer import process_prefetch
        img = np.zeros((960, 1280, 3), np.float32)
        for _ in range(5):
            for _ in range(3):
                cv2.GaussianBlur(img, (31, 31), 5)
            assert list(process_prefetch(iter(range(3)))) == [0, 1, 2]
        print("done")
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                       timeout=120, check=False)  # fmt: skip
    assert r.returncode == 0 and r.stdout.strip() == "done", r.stderr[-500:]


@pytest.mark.parametrize("depth", [1, 3])
def test_items_in_order_from_another_process(depth: int) -> None:
    got = list(process_prefetch(_pids(200), depth))
    assert [i for i, _ in got] == list(range(200))
    assert {pid for _, pid in got} != {os.getpid()} and len({pid for _, pid in got}) == 1


def test_finish_value_reaches_the_consumer() -> None:
    state: list[int] = []

    def items() -> Iterator[int]:
        for i in range(5):
            state.append(i)  # the child's copy only
            yield i

    finals: list[object] = []
    assert list(process_prefetch(items(), 2, finish=lambda: sum(state), on_finish=finals.append))
    assert finals == [10] and state == []


def test_error_reraised_after_the_items_before_it_with_its_type() -> None:
    def bad() -> Iterator[int]:
        yield 1
        yield 2
        raise InputError("rec.mcap: frame 3 is broken")

    got = []
    with pytest.raises(InputError, match="frame 3 is broken"):
        for x in process_prefetch(bad(), 2):
            got.append(x)
    assert got == [1, 2]


def test_unpicklable_error_still_arrives() -> None:
    class LocalError(Exception):  # not importable by name: cannot be unpickled
        pass

    def bad() -> Iterator[int]:
        yield 1
        raise LocalError("odd failure")

    with pytest.raises(RuntimeError, match="LocalError: odd failure"):
        list(process_prefetch(bad(), 2))


def test_early_stop_joins_the_child(tmp_path: Path) -> None:
    pid_file = tmp_path / "pid"

    def endless() -> Iterator[int]:
        pid_file.write_text(str(os.getpid()))
        i = 0
        while True:
            yield i
            i += 1

    gen = process_prefetch(endless(), 2)
    assert next(gen) == 0
    gen.close()
    assert not _alive(int(pid_file.read_text()))


def test_a_killed_consumer_leaves_no_orphan(tmp_path: Path, repo_root: Path) -> None:
    """SIGKILL of the consumer (no clean-up runs): its producer process goes with it."""
    pid_file = tmp_path / "pid"
    script = textwrap.dedent(f"""
        import os, time
        from tcmap_cli.pipeline.producer import process_prefetch

        def slow():
            open({str(pid_file)!r}, "w").write(str(os.getpid()))
            while True:
                time.sleep(0.01)
                yield 0

        for _ in process_prefetch(slow(), 2):
            time.sleep(0.01)
    """)
    env = {**os.environ, "PYTHONPATH": str(repo_root)}
    proc = subprocess.Popen([sys.executable, "-c", script], env=env)
    deadline = time.monotonic() + 60
    while not pid_file.exists() or not pid_file.read_text():
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.05)
    child = int(pid_file.read_text())
    assert _alive(child)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    deadline = time.monotonic() + 10
    while _alive(child):
        assert time.monotonic() < deadline, "the producer process outlived its consumer"
        time.sleep(0.05)


def _big(n: int) -> Iterator[tuple[int, int, bytes]]:
    for i in range(n):
        yield i, os.getpid(), b"x" * (4 << 20)  # far larger than a pipe's 64 kB buffer


def test_a_child_killed_mid_message_is_an_error_not_a_hang() -> None:
    gen = process_prefetch(_big(10), 1)
    _, pid, _ = next(gen)
    time.sleep(0.5)  # the child's feeder is now blocked halfway through writing the next item
    os.kill(pid, signal.SIGKILL)
    errors: list[BaseException] = []

    def drain() -> None:
        try:
            for _ in gen:
                pass
        except RuntimeError as err:
            errors.append(err)

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    reader.join(30)
    assert not reader.is_alive(), "the consumer hangs on a message the dead child cut short"
    assert len(errors) == 1
    with pytest.raises(RuntimeError, match="producer process ended unexpectedly"):
        raise errors[0]
