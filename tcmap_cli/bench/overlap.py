"""The mapper on two cores: each frame's eigenbasis solved ahead in a producer process.

``tcmap map`` runs the mapper this way by default: a frame's eigenbasis depends only on its
mesh and on the previous frame's mesh and basis, not on the maps, so its producer process
solves the bases (with the per-mesh tables the tracking needs) while the mapper tracks and
maps the frame before. This times that arrangement on a benchmark sequence with the
product's own producer (:func:`~tcmap_cli.pipeline.producer.bases_ahead` in
:func:`~tcmap_cli.pipeline.producer.process_prefetch`): the interval between mapped frames,
which is what a recording's frame rate has to stay under, and checks that every frame's map
is the one the serial mapper computed.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from tcmap_cli._threads import single_thread_blas
from tcmap_cli.mapping import FrameResult, MapperOptions, TargetModel, TimeConsistentMapper
from tcmap_cli.mesh import Mesh
from tcmap_cli.pipeline.producer import bases_ahead, can_fork, process_prefetch
from tcmap_cli.pipeline.source import SourceFrame

__all__ = ["bench_two_cores"]


def _frames(meshes: Sequence[Mesh]) -> Iterator[SourceFrame]:
    for k, mesh in enumerate(meshes):
        yield SourceFrame(k=k, stamp=float(k), mesh=mesh)


def bench_two_cores(
    meshes: Sequence[Mesh],
    target: TargetModel,
    options: MapperOptions,
    serial: Sequence[FrameResult],
) -> dict[str, Any] | None:
    """Map ``meshes`` with the bases solved one producer process ahead; None where no fork.

    Returns ``interval_ms`` (median wall time between consecutive mapped frames after the
    first, ms), ``mapper_ms`` (median of the mapper's own work per frame: the step without the
    basis, ms), ``hz`` (1000 / interval) and ``identical`` (every frame's Π_cur→tgt equals the
    serial run's ``serial``).
    """
    if not can_fork():
        return None
    mapper = TimeConsistentMapper(target, options)
    done: list[float] = []
    own: list[float] = []
    same = True
    with single_thread_blas():
        for src, ref in zip(
            process_prefetch(bases_ahead(_frames(meshes), options), 2, "tcmap-bench-basis"),
            serial,
            strict=True,
        ):
            if src.mesh is None or src.basis is None:  # the mesh was rejected: no basis ahead
                return None
            t0 = time.perf_counter()
            res = mapper.step(src.mesh, basis_ahead=(src.basis.basis, src.basis.ms))
            own.append((time.perf_counter() - t0) * 1e3)
            done.append(time.perf_counter())
            same = same and np.array_equal(res.pi_cur_to_tgt, ref.pi_cur_to_tgt)
    intervals = np.diff(done) * 1e3
    interval = float(np.median(intervals)) if len(intervals) else float("nan")
    return {
        "interval_ms": interval,
        "mapper_ms": float(np.median(own[1:])) if len(own) > 1 else float("nan"),
        "hz": 1e3 / interval,
        "identical": bool(same),
    }
