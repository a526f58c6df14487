"""Time-consistent step: tcmap against the authors' Python port, interleaved, in one process.

Both mappers step through the same ingested meshes (``tcmap ingest`` output folders, e.g. of
the simulated 640×480 sheet-bend and hat-lift recordings, ≈ 500 vertices) towards the same
target; per frame one runs first, then the other (the order alternates), so machine noise hits
both alike. Each step is timed whole: eigenbasis + tracking + map. Medians over the frames after
the first, one BLAS thread.

The authors' port (github.com/nachocz/time-consistent-surface-mapping, folder ``python/``, CC
BY-NC) is not shipped or installed with tcmap: pass the folder that holds its ``tcmap`` package
with ``--authors-port``; without it only tcmap is timed.

    OMP_NUM_THREADS=1 python tests/bench/bench_authors.py INGEST_DIR TARGET.ply [...] \
        [--authors-port PATH]

(pairs of ingest folder and target mesh). Not collected by pytest (no ``test_`` prefix).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import importlib
import sys
import time
from pathlib import Path
from types import ModuleType

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tcmap_cli._threads import single_thread_blas
from tcmap_cli.io import load_mesh
from tcmap_cli.mapping import TimeConsistentMapper
from tcmap_cli.mesh import Mesh
from tcmap_cli.pipeline.source import IngestFolderSource


def _load_port(path: Path | None) -> ModuleType | None:
    """The port's ``tcmap.time_consistent`` and ``tcmap.mesh`` modules, or None."""
    if path is None:
        return None
    if not (path / "tcmap" / "time_consistent.py").is_file():
        sys.exit(f"{path}: no tcmap/time_consistent.py (the authors' python/ folder)")
    sys.path.insert(0, str(path))
    return importlib.import_module("tcmap.time_consistent")


def _meshes(folder: Path) -> list[Mesh]:
    return [f.mesh for f in IngestFolderSource(folder).frames() if f.mesh is not None]


def run(folder: Path, target_path: Path, port: ModuleType | None) -> dict[str, list[float]]:
    """Per-frame ms of each mapper (frame 1 included) and tcmap's ARPACK fallbacks."""
    meshes = _meshes(folder)
    target = load_mesh(target_path)
    ours = TimeConsistentMapper(target)
    theirs = None
    if port is not None:
        pmesh = importlib.import_module("tcmap.mesh")
        theirs = port.TimeConsistentMapper(pmesh.Mesh(target.vertices, target.faces))
    times: dict[str, list[float]] = {
        "tcmap": [], "port": [], "tcmap_cpu": [], "port_cpu": [], "fallbacks": [0.0], "nodes": []
    }  # fmt: skip
    for k, mesh in enumerate(meshes):
        times["nodes"].append(float(mesh.n_vertices))
        order = ("tcmap", "port") if k % 2 == 0 else ("port", "tcmap")
        for who in order:
            if who == "port" and theirs is None:
                continue
            t0, c0 = time.perf_counter(), time.process_time()
            if who == "tcmap":
                res = ours.step(mesh)
            else:
                theirs.step(pmesh.Mesh(mesh.vertices, mesh.faces))
            times[who].append((time.perf_counter() - t0) * 1e3)
            times[f"{who}_cpu"].append((time.process_time() - c0) * 1e3)
            if who == "tcmap" and k > 0 and res.retrieved_basis.solver != "warm":
                times["fallbacks"][0] += 1
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("pairs", nargs="+", type=Path, help="INGEST_DIR TARGET.ply, repeated")
    ap.add_argument("--authors-port", type=Path, help="folder holding the port's tcmap package")
    args = ap.parse_args()
    if len(args.pairs) % 2:
        sys.exit("give pairs of INGEST_DIR TARGET.ply")
    port = _load_port(args.authors_port)
    with single_thread_blas():
        for folder, target in zip(args.pairs[::2], args.pairs[1::2], strict=True):
            t = run(folder, target, port)
            ours = float(np.median(t["tcmap"][1:]))
            line = (
                f"{folder.name}: {len(t['tcmap'])} frames, median {np.median(t['nodes']):.0f} "
                f"vertices; tcmap {ours:.1f} ms/step (first {t['tcmap'][0]:.0f} ms, "
                f"{t['fallbacks'][0]:.0f} ARPACK fallbacks)"
            )
            if t["port"]:
                theirs = float(np.median(t["port"][1:]))
                line += f"; port {theirs:.1f} ms/step (first {t['port'][0]:.0f} ms); "
                line += f"ratio {theirs / ours:.2f}×"
                # Process CPU time too: on a shared, loaded machine it is the steadier figure.
                cpu = [float(np.median(t[k][1:])) for k in ("tcmap_cpu", "port_cpu")]
                line += f" (CPU time {cpu[0]:.1f} vs {cpu[1]:.1f} ms: {cpu[1] / cpu[0]:.2f}×)"
            print(line)


if __name__ == "__main__":
    main()
