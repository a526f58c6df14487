"""Mapper stages in process CPU time: ``tcmap bench``'s sequences, for a shared, loaded machine.

``tcmap bench`` reports wall-clock medians, which on a machine shared with other jobs grow with
its load (here up to 8× at a load average of 20 on 2 cores). This runs the same bending-sheet
sequences (20 frames, seed 0, default preset, one BLAS thread) with the mapper's stage clock
switched to ``time.process_time``, so a stage's figure is the CPU time it used, close to its
wall-clock time on an idle machine. Accuracy is printed beside it, as in the bench.

    OMP_NUM_THREADS=1 python tests/bench/bench_cpu.py [--nodes 500,1000,2000,5000]

Not collected by pytest (no ``test_`` prefix).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import sys
import time
import types
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import tcmap_cli.mapping.tc as tc_module
from tcmap_cli._threads import single_thread_blas
from tcmap_cli.bench.synthetic import SheetMotion, make_sequence, score_sequence
from tcmap_cli.mapping import MapperOptions, TargetModel, TimeConsistentMapper

# The mapper times its stages with time.perf_counter; give it the process clock instead.
tc_module.time = types.SimpleNamespace(perf_counter=time.process_time)  # type: ignore[assignment]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", default="500,1000,2000,5000")
    ap.add_argument("--frames", type=int, default=20)
    args = ap.parse_args()
    print(f"{'nodes':>6} {'basis':>7} {'track':>7} {'map':>7} {'TC step':>8}  (CPU ms)"
          f"  {'TC err':>6} {'drift':>6} {'jumps':>6} {'ARPACK':>6}")  # fmt: skip
    for n in (int(x) for x in args.nodes.split(",")):
        seq = make_sequence(SheetMotion(kind="bend"), n_frames=args.frames, n_nodes=n, seed=0)
        opts = MapperOptions()
        with single_thread_blas():
            mapper = TimeConsistentMapper(TargetModel.from_mesh(seq.target, opts), opts)
            res = [mapper.step(m) for m in seq.frames]
        later = res[1:]
        ms = {s: float(np.median([r.timings_ms[s] for r in later])) for s in ("basis", "track",
                                                                             "map", "total")}  # fmt: skip
        sc = score_sequence(seq, res)
        fallbacks = sum(r.retrieved_basis.solver != "warm" for r in later)
        print(
            f"{n:>6} {ms['basis']:>7.2f} {ms['track']:>7.2f} {ms['map']:>7.2f} {ms['total']:>8.2f}"
            f"            {sc['map_error'].mean():>6.3f} {sc['drift'][-1]:>6.3f}"
            f" {sc['jump_frac'].max():>6.3f} {fallbacks:>6d}"
        )


if __name__ == "__main__":
    main()
