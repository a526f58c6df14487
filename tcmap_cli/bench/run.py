"""Benchmarks: mapper stages per frame at several mesh sizes, and ZoomOut against pyFM.

Everything runs with BLAS limited to one thread (the product's hot-path setting) and reports
medians. Accuracy is measured on the same synthetic sequences, so speed is never quoted without
the accuracy it was reached at.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from tcmap_cli._threads import single_thread_blas
from tcmap_cli.bench.overlap import bench_two_cores
from tcmap_cli.bench.synthetic import SheetMotion, bent_copy, make_sequence, score_sequence
from tcmap_cli.mapping import MapperOptions, TargetModel, TimeConsistentMapper, ntc_map, zoomout
from tcmap_cli.mapping.zoomout import fmap_from_pointwise
from tcmap_cli.spectral import laplacian_basis

__all__ = ["bench_mapper", "bench_zoomout", "run_benchmarks"]


def _median(values: Sequence[float]) -> float:
    return float(np.median(values)) if len(values) else float("nan")


def bench_mapper(
    n_nodes: int,
    *,
    n_frames: int = 20,
    options: MapperOptions | None = None,
    seed: int = 0,
    two_cores: bool = True,
) -> dict[str, Any]:
    """Time the TC mapper (per stage) and the NTC baseline on a bending sheet of ``n_nodes``.

    With ``two_cores`` the sequence is mapped a second time with the bases solved ahead in a
    producer process, as ``tcmap map`` does (:func:`~tcmap_cli.bench.overlap.bench_two_cores`;
    ``two_cores`` in the result, None where no process can be forked).
    """
    opts = options or MapperOptions()
    seq = make_sequence(SheetMotion(kind="bend"), n_frames=n_frames, n_nodes=n_nodes, seed=seed)
    with single_thread_blas():
        t0 = time.perf_counter()
        target = TargetModel.from_mesh(seq.target, opts)
        t_target = (time.perf_counter() - t0) * 1e3
        mapper = TimeConsistentMapper(target, opts)
        results = []
        ntc_ms = []
        pis_ntc = []
        for mesh in seq.frames:
            res = mapper.step(mesh)
            results.append(res)
            t0 = time.perf_counter()
            pis_ntc.append(ntc_map(res, target, opts))
            ntc_ms.append((time.perf_counter() - t0) * 1e3)
    two = bench_two_cores(seq.frames, target, opts, results) if two_cores else None
    later = results[1:]
    stages = ("basis", "track", "map", "total")
    tc_ms = {s: _median([r.timings_ms[s] for r in later]) for s in stages}
    totals = [r.timings_ms["total"] for r in later]
    score = score_sequence(seq, results)
    score_ntc = score_sequence(seq, results, pis_ntc)
    return {
        "nodes": n_nodes,
        "frames": n_frames,
        "target_basis_ms": t_target,
        "first_frame_ms": results[0].timings_ms["total"],
        "tc_ms": tc_ms,
        "tc_total_p95_ms": float(np.percentile(totals, 95)),
        "tc_hz": 1e3 / tc_ms["total"],
        "ntc_ms": _median(ntc_ms[1:]),
        "warm_solves": int(sum(r.retrieved_basis.solver == "warm" for r in later)),
        # Frames whose warm-started eigensolver did not converge and fell back to ARPACK.
        "eig_fallbacks": int(sum(r.retrieved_basis.solver != "warm" for r in later)),
        "eig_iterations_max": int(max((r.retrieved_basis.iterations for r in later), default=0)),
        "tc_map_error_mean": float(score["map_error"].mean()),
        "tc_map_error_max": float(score["map_error"].max()),
        "tc_drift_last": float(score["drift"][-1]),
        "tc_jump_frac_max": float(score["jump_frac"].max()),
        "ntc_map_error_mean": float(score_ntc["map_error"].mean()),
        "ntc_jump_frac_max": float(score_ntc["jump_frac"].max()),
        "two_cores": two,
    }


def _time(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    out = None
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append((time.perf_counter() - t0) * 1e3)
    return _median(ts), out


def bench_zoomout(
    n_nodes: int, *, k_start: int = 10, k_max: int = 50, repeats: int = 3, seed: int = 0
) -> dict[str, Any]:
    """Plain ZoomOut k_start → k_max: ours against pyFM's on the same bases and initial map."""
    src, dst, gt = bent_copy(n_nodes, seed)
    with single_thread_blas():
        b_src = laplacian_basis(src, k_max)
        b_dst = laplacian_basis(dst, k_max)
        rng = np.random.default_rng(seed)
        pi0 = gt.copy()
        wrong = rng.random(len(pi0)) < 0.2
        pi0[wrong] = rng.integers(0, dst.n_vertices, int(wrong.sum()))
        c0 = fmap_from_pointwise(
            b_src.evecs[:, :k_start], b_src.mass, b_dst.evecs[:, :k_start], pi0
        )
        scale = np.sqrt(dst.area)

        def acc(pi: np.ndarray) -> dict[str, float]:
            err = np.linalg.norm(dst.vertices[pi] - dst.vertices[gt], axis=1) / scale
            return {"exact": float(np.mean(pi == gt)), "mean_error": float(err.mean())}

        ours_ms, ours = _time(
            lambda: zoomout(b_src, b_dst, i_start=k_start, i_max=k_max, fmap0=c0), repeats
        )
        out: dict[str, Any] = {
            "nodes": src.n_vertices,
            "k": [k_start, k_max],
            "ours_ms": ours_ms,
            "ours": acc(ours.pi_src_to_dst),
        }
        try:
            import scipy.sparse as sp
            from pyFM.refine.zoomout import zoomout_refine
        except ImportError:
            out["pyfm"] = None
            return out
        a2 = sp.diags(b_src.mass)
        pyfm_ms, (_, p2p) = _time(
            lambda: zoomout_refine(
                c0, b_dst.evecs, b_src.evecs, nit=k_max - k_start, step=1, A2=a2, return_p2p=True
            ),
            repeats,
        )
    out["pyfm_ms"] = pyfm_ms
    out["pyfm"] = acc(np.asarray(p2p))
    out["speedup"] = pyfm_ms / ours_ms
    return out


def run_benchmarks(
    nodes: Sequence[int],
    *,
    n_frames: int,
    options: MapperOptions,
    zoomout_nodes: Sequence[int],
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """All benchmarks; ``progress`` receives a line before each one."""
    say = progress or (lambda _msg: None)
    mapper_rows = []
    for n in nodes:
        say(f"mapper at {n} nodes, {n_frames} frames")
        mapper_rows.append(bench_mapper(n, n_frames=n_frames, options=options))
    zo_rows = []
    for n in zoomout_nodes:
        say(f"ZoomOut vs pyFM at {n} nodes")
        zo_rows.append(bench_zoomout(n))
    return {"mapper": mapper_rows, "zoomout": zo_rows}
