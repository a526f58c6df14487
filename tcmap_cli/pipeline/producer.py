"""Produce items in a child process, a bounded number ahead of their consumer.

The producer *thread* (:mod:`tcmap_cli.pipeline.prefetch`) overlaps reading, segmenting and
meshing with the mapper, but both threads run many small numpy calls and contend for the
interpreter lock between them. Here the items are produced in a forked child process instead,
so the mapper's core runs the mapper only; each item (a frame's mesh and eigenbasis, a few
hundred kB) is pickled across a pipe.

Items arrive in the producer's order. An exception raised while producing is re-raised in the
consumer after the items produced before it. The child ignores SIGINT (a terminal's Ctrl-C
reaches the whole process group; the consumer stops the child itself), dies with its parent
(``PR_SET_PDEATHSIG``, and it checks its parent while it waits), writes no files, and is
joined, or else terminated, before :func:`process_prefetch`'s generator returns.

:func:`bases_ahead` adds each frame's eigenbasis to the frames in the producer: a frame's basis
depends only on its mesh and the previous mapped frame's mesh and basis, not on the maps.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import os
import pickle
import queue
import signal
import time
import traceback
from collections.abc import Callable, Generator, Iterable, Iterator
from dataclasses import replace
from typing import Any, TypeVar, cast

from tcmap_cli._threads import single_thread_blas
from tcmap_cli.errors import MappingError, SpectralError
from tcmap_cli.mapping import MapperOptions, frame_basis
from tcmap_cli.mapping.surface import prepare_queries
from tcmap_cli.mesh import Mesh
from tcmap_cli.pipeline.source import FrameBasis, SourceFrame

__all__ = ["bases_ahead", "can_fork", "process_prefetch"]

log = logging.getLogger(__name__)

T = TypeVar("T")

#: How often (s) a blocked side checks the other one.
_POLL_S = 0.05
#: How long (s) the consumer waits for a stopped child before terminating it.
_JOIN_S = 3.0


class _End:
    """Marks the end of the items: the producer's exception (if any) and ``finish()``'s value."""

    def __init__(self, error: BaseException | None = None, final: object = None) -> None:
        self.error = error
        self.final = final
        self.trace = ""


def can_fork() -> bool:
    """True where a producer process can be forked (not inside a daemonic worker process)."""
    return "fork" in mp.get_all_start_methods() and not mp.current_process().daemon


def _picklable(err: BaseException) -> BaseException:
    try:
        pickle.loads(pickle.dumps(err))
    except Exception:
        return RuntimeError(f"{type(err).__name__}: {err}")
    return err


def _die_with_parent() -> None:
    """Ask Linux to send SIGTERM to this process when its parent exits (best effort)."""
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def _put(out: Any, data: bytes, parent: int, stop: Any | None, deadline: float) -> bool:
    while (stop is None or not stop.is_set()) and time.monotonic() < deadline:
        if os.getppid() != parent:
            return False
        try:
            out.put(data, timeout=_POLL_S)
            return True
        except queue.Full:
            continue
    return False


def _child(
    items: Iterable[object],
    finish: Callable[[], object] | None,
    out: Any,
    stop: Any,
    parent: int,
) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the consumer's to handle
    _die_with_parent()
    end = _End()
    it = iter(items)
    try:
        with single_thread_blas():
            for item in it:
                if not _put(out, pickle.dumps(item, protocol=5), parent, stop, float("inf")):
                    break
    except BaseException as err:
        end = _End(_picklable(err))
        end.trace = traceback.format_exc()
    finally:
        close = getattr(it, "close", None)
        if close is not None:
            with contextlib.suppress(Exception):
                close()
    if finish is not None:
        try:
            end.final = finish()
        except Exception as err:
            end.trace += traceback.format_exc()
            log.debug("producer: finish() failed: %s", err)
    try:
        data = pickle.dumps(end, protocol=5)
    except Exception:
        data = pickle.dumps(_End(end.error), protocol=5)
    if not _put(out, data, parent, None, time.monotonic() + _JOIN_S):
        out.cancel_join_thread()  # the consumer is gone: exit without flushing to it
    # Otherwise exiting flushes the queue to the consumer, which reads until this end marker
    # (a message cut short would reach it as a broken pipe).


def _stop_child(proc: Any, out: Any, stop: Any, got_end: list[_End]) -> None:
    """Tell the child to stop, collect its end marker if it comes, then make sure it is gone."""
    stop.set()
    deadline = time.monotonic() + _JOIN_S
    while not got_end and time.monotonic() < deadline:
        try:
            item = pickle.loads(out.get(timeout=_POLL_S))
        except queue.Empty:
            if not proc.is_alive():
                break
            continue
        except (EOFError, OSError, pickle.UnpicklingError):  # the child went mid-message
            break
        if isinstance(item, _End):
            got_end.append(item)
    proc.join(max(deadline - time.monotonic(), 0.1))
    if proc.is_alive():
        proc.terminate()
        proc.join(1.0)
    if proc.is_alive():
        proc.kill()
        proc.join()
    out.close()
    out.join_thread()


def process_prefetch(
    items: Iterable[T],
    depth: int = 2,
    name: str = "tcmap-producer",
    finish: Callable[[], object] | None = None,
    on_finish: Callable[[Any], None] | None = None,
) -> Generator[T, None, None]:
    """Yield the items of ``items`` in order, produced up to ``depth`` ahead in a child process.

    ``items`` is iterated only in the child (forked, so it needs no pickling; each item does).
    After the last item, or after an error or an early stop, the child calls ``finish()`` and
    its value is handed to ``on_finish`` in the consumer (for state the child built up, such as
    the object colour a perceiver chose). Errors are re-raised here after the items before
    them; when the consumer stops early the child is stopped and joined before this returns.
    """
    ctx = mp.get_context("fork")
    out = ctx.Queue(maxsize=max(depth, 1))
    stop = ctx.Event()
    proc = ctx.Process(
        target=_child, args=(items, finish, out, stop, os.getpid()), name=name, daemon=True
    )
    # Fork with one thread: idle OpenCV workers wait on a condition variable, and a child
    # forked beside them inherited it with waiters that do not exist there; its own one-thread
    # limit then blocked for ever in pthread_cond_destroy (after three blurs of a 1280×960
    # image in the parent: a hang on every fork). The limit stops the workers while forking.
    with single_thread_blas():
        proc.start()
    # The consumer never puts. Close its copy of the pipe's write end: a child that dies halfway
    # through a message (killed, or exiting without flushing) is then an end of file here
    # (EOFError / OSError below) instead of a read that waits forever for bytes that only this
    # process could still write. multiprocessing.Queue has no public way to do this.
    cast(Any, out)._writer.close()
    close = getattr(items, "close", None)
    if close is not None:
        close()  # the parent's copy never runs (a generator not yet started just closes)
    got_end: list[_End] = []
    try:
        while True:
            try:
                item = pickle.loads(out.get(timeout=_POLL_S))
            except queue.Empty:
                if not proc.is_alive() and out.empty():
                    msg = f"the producer process ended unexpectedly (exit code {proc.exitcode})"
                    raise RuntimeError(msg) from None
                continue
            except (EOFError, OSError, pickle.UnpicklingError) as err:
                proc.join(1.0)
                msg = (
                    f"the producer process ended unexpectedly (exit code {proc.exitcode}): "
                    f"{type(err).__name__}"
                )
                raise RuntimeError(msg) from err
            if isinstance(item, _End):
                got_end.append(item)
                if item.error is not None:
                    if item.trace:
                        log.debug("producer process:\n%s", item.trace)
                    raise item.error
                return
            yield cast(T, item)
    finally:
        _stop_child(proc, out, stop, got_end)
        if got_end and on_finish is not None:
            on_finish(got_end[0].final)


def _prepare(mesh: Mesh) -> None:
    """Compute the per-mesh data the mapper uses, so it arrives pickled with the mesh.

    The boundary, vertex normals, components and closest-point tables depend on the mesh
    only; here they cost the producer's core instead of the mapper's (the closest-point tables
    are computed here anyway, for the next frame's basis transfer).
    """
    _ = mesh.boundary_vertices, mesh.vertex_normals, mesh.n_components
    prepare_queries(mesh)


def bases_ahead(frames: Iterable[SourceFrame], options: MapperOptions) -> Iterator[SourceFrame]:
    """The frames, each meshed one with its eigenbasis solved (``SourceFrame.basis``).

    Each basis is warm-started from the previous frame whose basis was solved, as the mapper
    would from its previous mapped frame; the consumer checks that chain (``after_k``) and
    solves the basis itself where its own previous frame differs. A frame whose basis cannot be
    solved passes without one (the mapper then raises the same error and skips it).
    """
    prev: tuple[int, Any, Any] | None = None
    for src in frames:
        if src.mesh is not None:
            t0 = time.perf_counter()
            try:
                basis = frame_basis(src.mesh, options, None if prev is None else prev[1:])
            except (MappingError, SpectralError):
                yield src
                continue
            ms = 1e3 * (time.perf_counter() - t0)
            _prepare(src.mesh)
            after = None if prev is None else prev[0]
            src = replace(src, basis=FrameBasis(basis, after, ms))
            prev = (src.k, src.mesh, basis)
        yield src
