"""Benchmark ``tcmap map`` end to end on a 640×480 recording (≈500 nodes), one thread.

decode → segment → mesh → basis → TC map → export, per frame, as ``summary.json`` reports it
(medians over frames, the first frame excluded from the rates). Simulates sheet-bend and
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


def bench(scenario: str, base: Path, method: str) -> dict:
    data = base / scenario
    if not (data / "recording.mcap").is_file():
        write_simulation(data, load_scenario(scenario), d415_camera(640, 480), RenderOptions())
    out = base / f"{scenario}-{method}-out"
    _, res = map_recording(
        Inputs(recording=data / "recording.mcap", groundtruth=data / "groundtruth.npz"),
        out,
        method=method,
        overwrite=True,
    )
    return res.summaries[method]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", type=Path, help="keep the recordings and outputs in this folder")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base = args.keep or Path(tmp)
        base.mkdir(parents=True, exist_ok=True)
        for scenario in ("sheet-bend", "hat-lift"):
            for method in ("tc", "ntc"):
                s = bench(scenario, base, method)
                t = s["timing"]
                st = t["stages"]
                print(
                    f"{scenario:11s} {method:3s} 640x480, {s['frames']['mapped']} frames, "
                    f"M = {s['frames']['tracked_points']}: end-to-end median "
                    f"{t['end_to_end']['hz_median']:.1f} Hz (p5 {t['end_to_end']['hz_p5']:.1f}), "
                    f"mapping {t['mapping']['hz_median']:.1f} Hz, whole run "
                    f"{t['frames_per_s']:.1f} frames/s incl. first frame"
                )
                print(
                    "    median ms: "
                    + ", ".join(f"{k} {st[k]['median_ms']:.2f}" for k in STAGES if k in st)
                )
                gt = s.get("groundtruth", {})
                print(
                    "    ground truth: "
                    + json.dumps({k: round(v, 4) for k, v in gt.items() if isinstance(v, float)})
                )


if __name__ == "__main__":
    main()
