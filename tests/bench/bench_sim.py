"""Benchmark the simulator: ARAP solve, rendering, MCAP writing (medians, one thread).

Run from the repository root:  OMP_NUM_THREADS=1 python tests/bench/bench_sim.py
Not collected by pytest (the file name does not start with ``test_``).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tcmap_cli._threads import single_thread_blas
from tcmap_cli.io.ros2_mcap_writer import write_rgbd_mcap
from tcmap_cli.sim import (
    ArapModel,
    Renderer,
    d415_camera,
    load_scenario,
    simulate,
)


def median_ms(times: list[float]) -> float:
    return 1e3 * float(np.median(times))


def bench_arap(name: str, max_iter: int, frames: int = 40) -> tuple[int, float]:
    sc = load_scenario(name)
    model = ArapModel(sc.rest, [g.vertex_ids for g in sc.grippers], max_iter=max_iter)
    poses = [sc.transforms(k / (frames - 1)) for k in range(frames)]
    cur, times = sc.rest.vertices, []
    for k in range(1, frames):
        t0 = time.perf_counter()
        cur = model.solve(poses[k], cur, poses[k - 1])
        times.append(time.perf_counter() - t0)
    return sc.rest.n_vertices, median_ms(times)


def bench_render(width: int, height: int, reps: int = 15) -> tuple[int, float]:
    sc = load_scenario("sheet-bend")
    r = Renderer(d415_camera(width, height), sc.camera_pose)
    rng = np.random.default_rng(0)
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        r.render(sc.rest, rng=rng)
        times.append(time.perf_counter() - t0)
    return sc.rest.n_faces, median_ms(times)


def bench_write(width: int, height: int, frames: int = 20) -> float:
    data = list(simulate(load_scenario("sheet-bend"), d415_camera(width, height), frames=frames))
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(3):
            t0 = time.perf_counter()
            write_rgbd_mcap(Path(tmp) / f"r{k}.mcap", data)
            times.append((time.perf_counter() - t0) / frames)
    return median_ms(times)


def main() -> None:
    with single_thread_blas():
        for name in ("sheet-bend", "hat-lift", "beam-stretch"):
            for it in (10, 20):
                n, ms = bench_arap(name, it)
                print(
                    f"ARAP solve (predictor + {it} iterations), {name}, {n} vertices: {ms:.2f} ms"
                )
        for w, h in ((640, 480), (424, 240)):
            f, ms = bench_render(w, h)
            print(f"render {w}x{h} ({f} object triangles, scene rebuilt, noise): {ms:.1f} ms")
        for w, h in ((640, 480), (424, 240)):
            ms = bench_write(w, h)
            print(f"MCAP write {w}x{h} zstd, per frame (rgb8 + 16UC1 + info): {ms:.1f} ms")
        sc = load_scenario("sheet-bend")
        t0 = time.perf_counter()
        n = sum(1 for _ in simulate(sc, d415_camera(640, 480)))
        ms = 1e3 * (time.perf_counter() - t0) / n
        print(f"simulate sheet-bend 640x480, {n} frames end to end: {ms:.1f} ms/frame")


if __name__ == "__main__":
    main()
