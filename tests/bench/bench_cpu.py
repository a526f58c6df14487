"""Mapper stages in process CPU time: ``tcmap bench``'s sequences, for a shared, loaded machine.

``tcmap bench`` reports wall-clock medians, which on a machine shared with other jobs grow with
its load (here up to 8× at a load average of 20 on 2 cores). This runs the same bending-sheet
sequences (20 frames, seed 0, default preset, one BLAS thread) with the mapper's stage clock
switched to ``time.process_time``, so a stage's figure is the CPU time it used, close to its
wall-clock time on an idle machine. Accuracy is printed beside it, as in the bench.

    OMP_NUM_THREADS=1 python tests/bench/bench_cpu.py [--nodes 500,1000,2000,5000]
    OMP_NUM_THREADS=1 python tests/bench/bench_cpu.py --against local_candidates=0 --seeds 0 1 2

``--set key=value`` changes mapper options; ``--against key=value`` also runs a second mapper
with those changes on top, stepped alternately with the first through the same frames in one
process (an A/B that the machine's load affects alike), and prints both and their ratio.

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

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_accuracy import _parse_set  # the same key=value overrides

# The mapper times its stages with time.perf_counter; give it the process clock instead.
tc_module.time = types.SimpleNamespace(perf_counter=time.process_time)  # type: ignore[assignment]


def _run(n: int, frames: int, seed: int, variants: list[MapperOptions]) -> list[dict]:
    """Step one mapper per option set alternately through one sequence; stage CPU medians."""
    seq = make_sequence(SheetMotion(kind="bend"), n_frames=frames, n_nodes=n, seed=seed)
    with single_thread_blas():
        target = TargetModel.from_mesh(seq.target, variants[0])
        mappers = [TimeConsistentMapper(target, o) for o in variants]
        res: list[list] = [[] for _ in variants]
        for k, mesh in enumerate(seq.frames):
            order = range(len(mappers)) if k % 2 else reversed(range(len(mappers)))
            for v in order:
                res[v].append(mappers[v].step(mesh))
    rows = []
    for r in res:
        later = r[1:]
        ms = {s: float(np.median([x.timings_ms[s] for x in later])) for s in STAGES}
        sc = score_sequence(seq, r)
        fallbacks = sum(x.retrieved_basis.solver != "warm" for x in later)
        rows.append({"ms": ms, "err": float(sc["map_error"].mean()), "drift": float(sc["drift"][-1]),
                     "jumps": float(sc["jump_frac"].max()), "fallbacks": fallbacks})  # fmt: skip
    return rows


STAGES = ("basis", "track", "map", "total")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", default="500,1000,2000,5000")
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--set", nargs="*", default=[], help="mapper option overrides key=value")
    ap.add_argument("--against", nargs="*", default=None, help="a second option set, A/B")
    args = ap.parse_args()
    base = _parse_set(args.set)
    variants = [MapperOptions(**base)]
    if args.against is not None:
        variants.append(MapperOptions(**{**base, **_parse_set(args.against)}))
    print(f"load {os.getloadavg()[0]:.1f}")
    print(f"{'nodes':>6} {'seed':>4} {'run':>4} {'basis':>7} {'track':>7} {'map':>7} {'TC step':>8}"
          f"  (CPU ms)  {'TC err':>6} {'drift':>6} {'jumps':>6} {'ARPACK':>6}")  # fmt: skip
    for n in (int(x) for x in args.nodes.split(",")):
        for seed in args.seeds:
            rows = _run(n, args.frames, seed, variants)
            for name, r in zip(("A", "B"), rows, strict=False):
                ms = r["ms"]
                print(
                    f"{n:>6} {seed:>4} {name:>4} {ms['basis']:>7.2f} {ms['track']:>7.2f}"
                    f" {ms['map']:>7.2f} {ms['total']:>8.2f}            {r['err']:>6.3f}"
                    f" {r['drift']:>6.3f} {r['jumps']:>6.3f} {r['fallbacks']:>6d}"
                )
            if len(rows) == 2:
                ratio = rows[1]["ms"]["total"] / rows[0]["ms"]["total"]
                print(f"{n:>6} {seed:>4}  B/A step {ratio:.3f}", flush=True)


if __name__ == "__main__":
    main()
