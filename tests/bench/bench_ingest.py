"""Benchmark of the ingest hot path (not collected by pytest: no ``test_`` prefix).

    OMP_NUM_THREADS=1 python tests/bench/bench_ingest.py [--frames 20] [--repeat 200]

1. decode + segment + mesh of one 640×480 raw frame (rgb8 + 16UC1 from a ROS 2 CDR MCAP),
   medians per stage over ``--repeat`` runs, one thread (BLAS and OpenCV);
2. the same on the real TUM frames of tests/data/realdata;
3. end-to-end reading throughput (MCAP read + CDR decode + pairing + image decode);
4. peak RSS of a full ingest pass over a short and a 10× longer recording, each in a fresh
   process, to show that memory does not grow with the recording length.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import cv2  # noqa: E402

cv2.setNumThreads(1)

from tcmap_cli.io import open_recording  # noqa: E402
from tcmap_cli.io.decode import decode_color, decode_depth  # noqa: E402
from tcmap_cli.perception import MeshOptions, SegmentOptions, auto_color, perceive  # noqa: E402
from tests.io import recwriters as rw  # noqa: E402
from tests.io.scene import make_frame  # noqa: E402


def _median_ms(xs: list[float]) -> float:
    return 1e3 * statistics.median(xs)


def bench_frame(path: Path, repeat: int, label: str) -> None:
    """Per-stage medians on the decoded messages of the first pair of ``path``."""
    with open_recording(path) as rec:
        s = rec.streams
        msgs = {}
        for topic, msg in rec._source.messages([s.color, s.depth]):
            msgs.setdefault(topic, msg)
            if len(msgs) == 2:
                break
        frame = next(iter(rec.frames()))
    seg = SegmentOptions(color_lab=auto_color(frame))
    mesh_opts = MeshOptions()
    t_dec, t_seg, t_mesh, t_all = [], [], [], []
    n_vertices = 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        color = decode_color(msgs[s.color], "bench")
        depth = decode_depth(msgs[s.depth], "bench")
        t1 = time.perf_counter()
        f = type(frame)(0, frame.stamp, color, depth, frame.intrinsics, frame.frame_id)
        p = perceive(f, seg, mesh_opts)
        t2 = time.perf_counter()
        t_dec.append(t1 - t0)
        t_seg.append(p.timings_ms["segment"] / 1e3)
        t_mesh.append(p.timings_ms["mesh"] / 1e3)
        t_all.append(t2 - t0)
        n_vertices = p.mesh.n_vertices
    h, w = frame.depth.shape
    print(
        f"{label:<34} {w}x{h}  decode {_median_ms(t_dec):5.2f}  segment {_median_ms(t_seg):5.2f}  "
        f"mesh {_median_ms(t_mesh):5.2f}  total {_median_ms(t_all):5.2f} ms "
        f"(median of {repeat}; {n_vertices} vertices)"
    )


def bench_read(path: Path, label: str) -> None:
    t0 = time.perf_counter()
    with open_recording(path) as rec:
        n = sum(1 for _ in rec.frames())
    dt = time.perf_counter() - t0
    print(f"{label:<34} read {n} frames in {dt:.2f} s: {n / dt:6.1f} frames/s")


def rss_child(path: str) -> None:
    """Run a full perception pass over a recording; print frames and peak RSS (MiB)."""
    n = 0
    with open_recording(path) as rec:
        seg = None
        for frame in rec.frames():
            seg = seg or SegmentOptions(color_lab=auto_color(frame))
            perceive(frame, seg, MeshOptions())
            n += 1
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"{n} {peak:.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20, help="frames of the short recording")
    ap.add_argument("--repeat", type=int, default=200)
    ap.add_argument(
        "--compression",
        default="none",
        choices=["none", "zstd", "lz4"],
        help="MCAP chunk compression of the RSS recordings (none: file ∝ frames)",
    )
    ap.add_argument("--rss-child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.rss_child:
        rss_child(args.rss_child)
        return
    with tempfile.TemporaryDirectory() as tmp:
        short = rw.write_mcap_ros(
            Path(tmp) / "short.mcap", (make_frame(k % 5, 640, 480) for k in range(args.frames))
        )
        bench_frame(short, args.repeat, "synthetic ROS 2 MCAP rgb8+16UC1")
        real = ROOT / "tests" / "data" / "realdata"
        if (real / "tum_fr1_slambook2_ch7.mcap").is_file():
            bench_frame(
                real / "tum_fr1_slambook2_ch7.mcap", args.repeat, "real TUM MCAP rgb8+16UC1"
            )
            bench_frame(
                real / "slambook2_ch5_compressed.mcap",
                max(20, args.repeat // 4),
                "real JPEG + compressedDepth PNG",
            )
        bench_read(short, "synthetic MCAP (zstd chunks)")
        rss_short = rw.write_mcap_ros(
            Path(tmp) / "rss_short.mcap",
            (make_frame(k % 5, 640, 480) for k in range(args.frames)),
            compression=args.compression,
        )
        long = rw.write_mcap_ros(
            Path(tmp) / "long.mcap",
            (make_frame(k % 5, 640, 480) for k in range(10 * args.frames)),
            compression=args.compression,
        )
        for label, p in (("short", rss_short), ("10x longer", long)):
            out = subprocess.run(
                [sys.executable, __file__, "--rss-child", str(p)],
                capture_output=True,
                text=True,
                check=True,
            ).stdout.split()
            size = p.stat().st_size / 2**20
            print(
                f"peak RSS, {label:<10} recording: {out[0]:>4} frames "
                f"({size:6.1f} MiB file) -> {out[1]} MiB"
            )


if __name__ == "__main__":
    main()
