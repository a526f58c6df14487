"""Benchmark ``tcmap map`` end to end on a 640×480 recording (≈500 nodes), one BLAS thread.

decode → segment → mesh → basis → TC map → export, per frame, as ``summary.json`` reports it
(medians over frames, the first frame excluded from the rates), and the wall-clock throughput
with the perception of the next frames in a producer thread (``prefetch 2``, the default)
against all stages on one thread (``prefetch 0``), run alternately. Simulates sheet-bend and
hat-lift at 640×480 (40 frames) into a temporary folder first.

Run from the repository root:  OMP_NUM_THREADS=1 python tests/bench/bench_map.py [--keep DIR]
Not collected by pytest (the file name does not start with ``test_``).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tcmap_cli.pipeline.commands import Inputs, map_recording
from tcmap_cli.sim import RenderOptions, d415_camera, load_scenario, write_simulation

STAGES = ("read", "segment", "mesh", "basis", "track", "map", "export", "total")


def bench(scenario: str, base: Path, method: str, prefetch: int) -> dict:
    data = base / scenario
    if not (data / "recording.mcap").is_file():
        write_simulation(data, load_scenario(scenario), d415_camera(640, 480), RenderOptions())
    out = base / f"{scenario}-{method}-out"
    _, res = map_recording(
        Inputs(recording=data / "recording.mcap", groundtruth=data / "groundtruth.npz"),
        out,
        method=method,
        overwrite=True,
        prefetch=prefetch,
    )
    return res.summaries[method]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", type=Path, help="keep the recordings and outputs in this folder")
    ap.add_argument("--repeat", type=int, default=1, help="runs per setting (median throughput)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base = args.keep or Path(tmp)
        base.mkdir(parents=True, exist_ok=True)
        for scenario in ("sheet-bend", "hat-lift"):
            for method in ("tc", "ntc"):
                fps: dict[int, list[float]] = {0: [], 2: []}
                for _ in range(args.repeat):
                    for prefetch in (0, 2):
                        s = bench(scenario, base, method, prefetch)
                        fps[prefetch].append(s["timing"]["throughput"]["frames_per_s"])
                _report(scenario, method, s, fps)


def _report(scenario: str, method: str, s: dict, fps: dict[int, list[float]]) -> None:
    t = s["timing"]
    st = t["stages"]
    one, two = (float(sorted(v)[len(v) // 2]) for v in (fps[0], fps[2]))
    print(
        f"{scenario:11s} {method:3s} 640x480, {s['frames']['mapped']} frames, "
        f"M = {s['frames']['tracked_points']}: wall clock {two:.1f} frames/s with the "
        f"producer thread, {one:.1f} without ({two / one:.2f}×); sum of stages median "
        f"{t['end_to_end']['hz_median']:.1f} Hz, mapping {t['mapping']['hz_median']:.1f} Hz"
    )
    print("    median ms: " + ", ".join(f"{k} {st[k]['median_ms']:.2f}" for k in STAGES if k in st))
    gt = s.get("groundtruth", {})
    print(
        "    ground truth: "
        + json.dumps({k: round(v, 4) for k, v in gt.items() if isinstance(v, float)})
    )


if __name__ == "__main__":
    main()
