"""Benchmark ``tcmap map`` end to end on a 640×480 recording (≈500 nodes), one BLAS thread.

decode → segment → mesh → basis → TC map → export, per frame, as ``summary.json`` reports it
(medians over frames, the first frame excluded from the rates), and the wall-clock throughput
of the producers, run alternately: all stages on one thread (``none``), perception in a
producer thread (``thread``), in a producer process (``process``), and in a process that also
solves each frame's eigenbasis (``process+basis``, the default). Simulates sheet-bend and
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


VARIANTS: dict[str, dict] = {
    "none": {"prefetch": 0},
    "thread": {"producer": "thread"},
    "process": {"producer": "process", "basis_ahead": False},
    "process+basis": {"producer": "process", "basis_ahead": True},
}


def bench(scenario: str, base: Path, method: str, variant: str) -> dict:
    data = base / scenario
    if not (data / "recording.mcap").is_file():
        write_simulation(data, load_scenario(scenario), d415_camera(640, 480), RenderOptions())
    out = base / f"{scenario}-{method}-out"
    _, res = map_recording(
        Inputs(recording=data / "recording.mcap", groundtruth=data / "groundtruth.npz"),
        out,
        method=method,
        overwrite=True,
        **VARIANTS[variant],
    )
    return res.summaries[method]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", type=Path, help="keep the recordings and outputs in this folder")
    ap.add_argument("--repeat", type=int, default=1, help="runs per setting (median throughput)")
    ap.add_argument("--scenarios", nargs="+", default=["sheet-bend", "hat-lift"])
    ap.add_argument("--methods", nargs="+", default=["tc", "ntc"], choices=["tc", "ntc"])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS),
                    help="producers to run (the last one's stages are printed)")  # fmt: skip
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base = args.keep or Path(tmp)
        base.mkdir(parents=True, exist_ok=True)
        for scenario in args.scenarios:
            for method in args.methods:
                fps: dict[str, list[float]] = {v: [] for v in args.variants}
                for _ in range(args.repeat):
                    for variant in args.variants:
                        s = bench(scenario, base, method, variant)
                        fps[variant].append(s["timing"]["throughput"]["frames_per_s"])
                _report(scenario, method, s, fps)


def _report(scenario: str, method: str, s: dict, fps: dict[str, list[float]]) -> None:
    t = s["timing"]
    st = t["stages"]
    med = {v: float(sorted(f)[len(f) // 2]) for v, f in fps.items()}
    print(
        f"{scenario:11s} {method:3s} 640x480, {s['frames']['mapped']} frames, "
        f"M = {s['frames']['tracked_points']}: wall clock frames/s "
        + ", ".join(f"{v} {f:.1f}" for v, f in med.items())
        + f"; last run ({list(fps)[-1]}): sum of stages median "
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
