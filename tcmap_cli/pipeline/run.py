"""The offline run loop: frames → perception → time-consistent mapper → export.

One pass over the recording feeds every requested method: ``tc`` (the time-consistent mapper)
and ``ntc`` (plain ZoomOut on the same tracked points and basis, as the paper's NTC baseline,
see docs/mapper.md), each into its own output folder with the same export contract
(:mod:`tcmap_cli.io.export`), so the two are comparable point by point.

A frame without a mesh, or one the mapper cannot map, is recorded as skipped with the reason,
and the mapper continues from its last good state. On Ctrl-C or an error the outputs are
flushed for the frames done, ``summary.json`` records the status, and the exception propagates.
"""

from __future__ import annotations

import contextlib
import logging
import platform
import time
from collections.abc import Callable, Generator, Iterable
from dataclasses import asdict, dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli import __version__
from tcmap_cli._signals import sigint_ignored
from tcmap_cli._threads import single_thread_blas
from tcmap_cli.errors import MappingError, SpectralError
from tcmap_cli.io.export import (
    TIMING_STAGES,
    FrameRow,
    MapExport,
    MappedFrame,
    load_maps,
    write_json,
)
from tcmap_cli.io.mesh_io import save_mesh
from tcmap_cli.io.results_mcap import ResultsMcap
from tcmap_cli.mapping import FrameResult, MapperOptions, TimeConsistentMapper
from tcmap_cli.mapping.checks import RunChecks
from tcmap_cli.mapping.zoomout import fmap_from_pointwise
from tcmap_cli.mesh import Mesh
from tcmap_cli.pipeline.groundtruth import GroundTruth, score_maps
from tcmap_cli.pipeline.metrics import (
    CoverageCheck,
    MapStability,
    MotionCheck,
    RejectedFits,
    rate_stats,
    run_warnings,
)
from tcmap_cli.pipeline.prefetch import prefetch
from tcmap_cli.pipeline.producer import bases_ahead, can_fork, process_prefetch
from tcmap_cli.pipeline.source import FrameSource, SourceFrame
from tcmap_cli.pipeline.target import TargetChoice, target_mapper
from tcmap_cli.render.colors import target_palette

__all__ = ["METHODS", "MethodOutput", "RunOptions", "RunResult", "ntc_result", "run_map"]

log = logging.getLogger(__name__)

METHODS = ("tc", "ntc")
_MAPPING_STAGES = ("basis", "icp", "track", "map")


@dataclass(frozen=True)
class MethodOutput:
    """Where one method's results go.

    Attributes
    ----------
    out_dir : folder for maps.npz, frames.csv, summary.json (and ply/ with ``ply``).
    ply : also write each frame's retrieved mesh coloured by the map (``ply/frame_NNNNNN.ply``)
        and the target with the same colours (``ply/target.ply``).
    mcap : results MCAP path (Foxglove schemas), or None.
    """

    out_dir: Path
    ply: bool = False
    mcap: Path | None = None


@dataclass(frozen=True)
class RunOptions:
    """Options of :func:`run_map` besides the mapper's.

    Attributes
    ----------
    flush_every_s : rewrite maps.npz/frames.csv at least this often (s) while running.
    inputs : extra JSON-able facts for summary.json's ``inputs`` (command line, paths).
    prefetch : frames read, segmented and meshed ahead of the mapper by a producer (0 = all
        in the mapper's thread); the outputs are the same either way.
    producer : "process" (a forked child process, so the mapper's core is free of the
        producer's interpreter work; where no process can be forked, a thread) or "thread".
    basis_ahead : with a producer process, it also solves each frame's eigenbasis.
    """

    flush_every_s: float = 2.0
    prefetch: int = 2
    producer: str = "process"
    basis_ahead: bool = True
    inputs: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class RunResult:
    """What :func:`run_map` did: per method, the summary written to ``summary.json``."""

    summaries: dict[str, dict[str, Any]]
    status: str


def ntc_result(
    result: FrameResult, mapper: TimeConsistentMapper
) -> tuple[NDArray[np.int64], NDArray[np.float64], float]:
    """Plain ZoomOut (NTC) of a TC frame: Π_NTC (M,), C_NTC (I_max, I_max), and its ms.

    Π_NTC is :meth:`TimeConsistentMapper.ntc` (C = identity at I_initial, J = I, no warm
    start, on the frame's tracked points and basis); C_NTC is the functional map of that
    point map, eq. (9), at I = J = I_max.
    """
    t0 = time.perf_counter()
    pi = mapper.ntc(result)
    i_max = mapper.options.i_max
    fmap = fmap_from_pointwise(
        result.basis[:, :i_max], result.point_areas, mapper.target.basis.evecs[:, :i_max], pi
    )
    return pi, fmap, 1e3 * (time.perf_counter() - t0)


class _MethodSink:
    """One method's writers: export, optional PLYs and results MCAP."""

    def __init__(
        self, name: str, out: MethodOutput, target: Mesh, flush_every_s: float, checks: RunChecks
    ) -> None:
        self.name = name
        self.out = out
        self.export = MapExport(out.out_dir, target, flush_every_s=flush_every_s)
        self.target = target
        self.colors = target_palette(target.vertices)
        self.mcap: ResultsMcap | None = None
        self.fits = RejectedFits()  # frames whose displacement fit was rejected
        self.coverage = CoverageCheck()  # frames whose mesh covers little of the mask
        self.motion = MotionCheck(float(np.sqrt(target.area)))  # did the object move at all
        self.stability = MapStability(target.vertices, float(np.sqrt(target.area)))
        # surface size, hidden share, points lost: one tracking, shared by the methods
        self.checks = checks
        if out.ply:
            save_mesh(out.out_dir / "ply" / "target.ply", target, vertex_colors=self.colors)

    def mapped(
        self,
        src: SourceFrame,
        res: FrameResult,
        pi: NDArray[np.int64],
        fmap: NDArray,
        times: dict[str, float],
    ) -> FrameRow:
        t0 = time.perf_counter()
        y = self.target.vertices
        x = res.tracked_points
        frame = MappedFrame(src.k, src.stamp, x, pi, x - y[pi], res.n_retrieved, fmap,
                            res.visible_mask)  # fmt: skip
        self.fits.add(src.k, res.fitted_move, res.fit_rejected)
        self.coverage.add(src.k, src.coverage)
        self.motion.add(x)
        self.stability.add(src.k, pi)
        if self.out.ply:
            from scipy.spatial import cKDTree

            near = cKDTree(x).query(res.retrieved.vertices)[1]
            save_mesh(
                self.out.out_dir / "ply" / f"frame_{src.k:06d}.ply",
                res.retrieved,
                vertex_colors=self.colors[pi[near]],
            )
        if self.out.mcap is not None:
            if self.mcap is None:
                self.mcap = ResultsMcap(self.out.mcap, src.frame_id)
            self.mcap.write_frame(src.k, src.stamp, x, y[pi], y, res.n_retrieved)
        times = dict(times)
        times["export"] = 1e3 * (time.perf_counter() - t0)
        times["total"] = sum(times.get(s, 0.0) for s in TIMING_STAGES if s != "total")
        pe = frame.point_error
        row = FrameRow(src.k, src.stamp, "mapped", "", res.n_retrieved, frame.error_norm,
                       float(pe.mean()), times)  # fmt: skip
        self.export.add(row, frame)
        return row

    def skipped(self, src: SourceFrame, reason: str, times: dict[str, float], n: int) -> FrameRow:
        row = FrameRow(src.k, src.stamp, "skipped", reason, n, timings_ms=dict(times))
        self.export.add(row)
        return row

    def close(self) -> None:
        self.export.close()
        if self.mcap is not None:
            self.mcap.close()


def _versions() -> dict[str, str]:
    out = {"tcmap": __version__, "python": platform.python_version()}
    for pkg in ("numpy", "scipy", "open3d", "trimesh", "mcap"):
        with contextlib.suppress(metadata.PackageNotFoundError):
            out[pkg] = metadata.version(pkg)
    return out


def _timing_summary(times_ms: NDArray[np.float32]) -> dict[str, Any]:
    """Per-stage median/p95 and the rates, from the (K, S) stage ms of the mapped frames."""
    stages: dict[str, Any] = {}
    for i, s in enumerate(TIMING_STAGES):
        v = times_ms[:, i].astype(np.float64)
        v = v[np.isfinite(v)]
        if len(v):
            stages[s] = {"median_ms": float(np.median(v)), "p95_ms": float(np.percentile(v, 95))}
    cols = [TIMING_STAGES.index(s) for s in _MAPPING_STAGES]
    mapping = np.nansum(times_ms[:, cols].astype(np.float64), axis=1)
    total = times_ms[:, TIMING_STAGES.index("total")].astype(np.float64)
    # The first mapped frame (ICP + full ZoomOut) is an outlier; rates exclude it.
    return {
        "stages": stages,
        "mapping": rate_stats(mapping[1:] if len(mapping) > 1 else mapping),
        "end_to_end": rate_stats(total[1:] if len(total) > 1 else total),
    }


def _summary(
    name: str,
    sink: _MethodSink,
    source_desc: dict[str, Any],
    target: TargetChoice,
    opts: MapperOptions,
    run_opts: RunOptions,
    gt: GroundTruth | None,
    status: str,
    wall_s: float,
    done_s: list[float],
    producer: str,
) -> dict[str, Any]:
    exp = sink.export
    n_mapped = exp.n_mapped
    summary: dict[str, Any] = {
        "method": name,
        "status": status,
        "inputs": {
            **run_opts.inputs,
            "source": source_desc,
            "target": target.describe(),
            "groundtruth": str(gt.path) if gt is not None else None,
        },
        "options": {"mapper": asdict(opts)},
        "versions": _versions(),
        "streams": source_desc.get("streams"),
        "frames": {
            "total": exp.n_rows,
            "mapped": n_mapped,
            "skipped": exp.n_rows - n_mapped,
            "skipped_reasons": dict(exp.skipped_reasons),
            "skipped_examples": dict(exp.skipped_examples),
            "tracked_points": exp.n_points,
        },
        "hidden_fraction": sink.checks.hidden.fraction(),
        "tracking": sink.fits.summary(),
        "map_stability": sink.stability.summary(),
        "mask_coverage": sink.coverage.summary(),
        "motion": sink.motion.summary(),
        **sink.checks.summary(),
        "timing": {
            **_timing_summary(exp.timings_ms()),
            "wall_s": wall_s,
            "flush_s": exp.flush_s,
            "flushes": exp.n_flushes,
            "frames_per_s": exp.n_rows / wall_s if wall_s > 0 else None,
            "throughput": _throughput(done_s, run_opts.prefetch, producer),
        },
        "outputs": {
            "maps": str(sink.export.maps_path),
            "frames": str(sink.export.csv_path),
            "ply": str(sink.out.out_dir / "ply") if sink.out.ply else None,
            "mcap": str(sink.out.mcap) if sink.out.mcap is not None else None,
        },
    }
    if gt is not None and n_mapped:
        a = load_maps(exp.maps_path)  # memory-mapped: scored frame by frame
        scores = score_maps(gt, a["stamp"], a["tracked_points"], a["target_index"],
                            a["target_vertices"])  # fmt: skip
        summary["groundtruth"] = {
            **scores.summary(),
            "per_frame": {
                "map_error": scores.map_error.tolist(),
                "drift": scores.drift.tolist(),
                "jump_fraction": scores.jump_frac.tolist(),
            },
        }
    return summary


def _throughput(done_s: list[float], depth: int, producer: str) -> dict[str, Any]:
    """Wall-clock rate of the frames after the first (its target basis and ICP are one-off).

    With the producer thread the per-stage times overlap, so their sum per frame is no longer
    the rate; this is: frames finished per second of wall time, between the first and last.
    """
    span = done_s[-1] - done_s[0] if len(done_s) > 1 else 0.0
    return {
        "frames_per_s": (len(done_s) - 1) / span if span > 0 else None,
        "frames": len(done_s),
        "prefetch": depth,
        "producer": producer,
    }


class _BasisChain:
    """Whether a basis the producer solved ahead is the one the mapper would solve itself.

    The producer warm-starts each frame's basis from the previous frame it solved one for; the
    mapper from its previous *mapped* frame. They agree as long as every frame with a basis was
    mapped (the mapper's later stages do not fail on a valid mesh); after a frame mapped
    without the producer's basis, the two chains differ and the mapper solves on its own.
    """

    def __init__(self) -> None:
        self.last_k: int | None = None
        self.in_step = True
        self._used = False

    def usable(self, src: SourceFrame, mapper: TimeConsistentMapper) -> tuple[Any, float] | None:
        fb = src.basis
        ok = fb is not None and self.in_step and fb.after_k == self.last_k
        if mapper.last is None:
            ok = ok and fb is not None and fb.after_k is None
        self._used = ok
        return (fb.basis, fb.ms) if ok and fb is not None else None

    def mapped(self, src: SourceFrame) -> None:
        self.in_step = self.in_step and self._used
        self.last_k = src.k


def _frames(
    source: FrameSource, opts: MapperOptions, run_opts: RunOptions, desc: list[dict[str, Any]]
) -> tuple[Generator[SourceFrame, None, None], str]:
    """The source's frames through the producer, and which producer it is."""
    depth = run_opts.prefetch
    if depth >= 1 and run_opts.producer == "process" and can_fork():
        items = source.frames()
        if run_opts.basis_ahead:
            items = bases_ahead(items, opts)
        gen = process_prefetch(items, depth, "tcmap-producer", source.describe, desc.append)
        return gen, "process"
    gen = prefetch(source.frames(), depth, "tcmap-perception")
    return gen, "thread" if depth >= 1 else "none"


def _loop(
    frames: Iterable[SourceFrame],
    mapper: TimeConsistentMapper,
    sinks: dict[str, _MethodSink],
    checks: RunChecks,
    on_frame: Callable[[FrameRow], None] | None,
    groundtruth: GroundTruth | None,
    done_s: list[float],
) -> None:
    """Map each frame into every sink; ``done_s`` gets the time each frame was finished.

    ``checks`` (shared by the sinks) is fed once per mapped frame: it reads the tracking only.
    """
    chain = _BasisChain()
    for src in frames:
        if groundtruth is not None:  # fail early on the wrong ground truth (InputError)
            groundtruth.frame_of(np.array([src.stamp]))
        times = dict(src.timings_ms)
        row = None
        if src.mesh is None:
            for sink in sinks.values():
                row = sink.skipped(src, src.reason, times, 0)
        else:
            try:
                res = mapper.step(src.mesh, chain.usable(src, mapper))
                chain.mapped(src)
            except (MappingError, SpectralError) as err:
                log.info("frame %d skipped: %s", src.k, err)
                for sink in sinks.values():
                    row = sink.skipped(src, f"mapping: {err}", times, src.mesh.n_vertices)
            else:
                checks.add(src.k, res)
                for name, sink in sinks.items():
                    t = dict(times)
                    if name == "tc":
                        t.update({s: res.timings_ms[s] for s in _MAPPING_STAGES
                                  if s in res.timings_ms})  # fmt: skip
                        pi, fmap = res.pi_cur_to_tgt, res.fmap
                    else:
                        pi, fmap, ms = ntc_result(res, mapper)
                        t.update(basis=res.timings_ms.get("basis", 0.0), map=ms)
                    r = sink.mapped(src, res, pi, fmap, t)
                    row = row or r
                log.debug("frame %d mapped", src.k)
        done_s.append(time.perf_counter())
        if on_frame is not None and row is not None:
            on_frame(row)


def run_map(
    source: FrameSource,
    target: TargetChoice,
    outputs: dict[str, MethodOutput],
    options: MapperOptions | None = None,
    *,
    run_options: RunOptions | None = None,
    groundtruth: GroundTruth | None = None,
    on_frame: Callable[[FrameRow], None] | None = None,
) -> RunResult:
    """Map every frame of ``source`` to ``target``, for each method in ``outputs``.

    Parameters
    ----------
    source : the frames (:func:`~tcmap_cli.pipeline.source.open_frame_source`).
    target : the target (:func:`~tcmap_cli.pipeline.target.resolve_target`).
    outputs : method ("tc" or "ntc") → where its results go.
    options : mapper options (default: :class:`~tcmap_cli.mapping.MapperOptions`).
    run_options : flush period, extra summary inputs.
    groundtruth : if given, scores are added to each summary.json.
    on_frame : called after each recording frame with the first method's row (progress).

    Returns
    -------
    RunResult with each method's summary (also written to ``<out_dir>/summary.json``).

    Raises
    ------
    MappingError
        The target cannot be used (too few vertices for I_max).
    KeyboardInterrupt
        Propagated after the outputs of the frames done are written.
    """
    opts = options or MapperOptions()
    run_opts = run_options or RunOptions()
    bad = sorted(set(outputs) - set(METHODS))
    if bad or not outputs:
        msg = f"methods must be among {METHODS}, got {sorted(outputs)}"
        raise ValueError(msg)
    mapper, target = target_mapper(target, opts)  # the largest component, if several
    tmesh = mapper.target.mesh
    checks = RunChecks(tmesh.area, whole_target=target.frame is None)
    sinks = {
        m: _MethodSink(m, outputs[m], tmesh, run_opts.flush_every_s, checks)
        for m in METHODS
        if m in outputs
    }
    status = "failed"
    done_s: list[float] = []
    desc: list[dict[str, Any]] = []  # the producer process's final source description
    producer = "none"
    t_start = time.perf_counter()
    try:
        # Small per-frame linear algebra: BLAS threads only cost here. Perception of the next
        # frames runs ahead in a producer (a thread, or a process limited the same way).
        with single_thread_blas():
            frames, producer = _frames(source, opts, run_opts, desc)
            try:
                _loop(frames, mapper, sinks, checks, on_frame, groundtruth, done_s)
            finally:
                frames.close()  # stops and joins the producer before the source is closed
        status = "complete"
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    except BaseException as err:
        status = f"failed: {err}"
        raise
    finally:
        wall = time.perf_counter() - t_start
        summaries: dict[str, dict[str, Any]] = {}
        with sigint_ignored():
            source_desc = desc[0] if desc and desc[0] else source.describe()
            for name, sink in sinks.items():
                sink.close()
                try:
                    summaries[name] = _summary(name, sink, source_desc, target, opts, run_opts,
                                               groundtruth, status, wall, done_s, producer)  # fmt: skip
                except Exception as err:  # never lose the outputs for a scoring failure
                    if status != "complete":
                        log.warning("summary of %s: %s", name, err)
                        summaries[name] = {"method": name, "status": status, "error": str(err)}
                    else:
                        raise
                write_json(sink.out.out_dir / "summary.json", summaries[name])
        # Plain ZoomOut (ntc) jumps by design: only the TC map's jumps are checked; the rest
        # is shared by both methods: one sink says it.
        stability = sinks["tc"].stability if "tc" in sinks else None
        for s in list(sinks.values())[:1]:
            for line in run_warnings(source_desc, stability, s.fits.unexplained(), s.coverage, s.motion,
                                     s.checks):  # fmt: skip
                log.warning("%s", line)
    return RunResult(summaries, status)
