"""Benchmark of the ingest hot path (not collected by pytest: no ``test_`` prefix).

    OMP_NUM_THREADS=1 python tests/bench/bench_ingest.py [--frames 20] [--repeat 200]

1. decode + segment + mesh of one 640×480 raw frame (rgb8 + 16UC1 from a ROS 2 CDR MCAP),
   medians per stage over ``--repeat`` runs, one thread (BLAS and OpenCV);
2. the same on the real TUM frames of tests/data/realdata (no object in view: the object choice
   is forced to its best candidate, a large ragged region), on the real JPEG + compressedDepth
   frames, and on a simulated 640×480 scene (an orange sheet on green felt) stored raw and as
   JPEG + compressedDepth; the object choice (once per recording) is timed on its own;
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
from tcmap_cli.perception import MeshOptions, Perceiver, SegmentOptions  # noqa: E402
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
    # The object choice runs once per recording (timed separately); the per-frame path then
    # segments with the chosen colour. Rooms without an object: --force takes the best candidate.
    t_choose = []
    for _ in range(max(5, repeat // 10)):
        chooser = Perceiver(SegmentOptions(), MeshOptions(), force=True)
        t0 = time.perf_counter()
        chooser.choose(frame)
        t_choose.append(time.perf_counter() - t0)
    perceiver = Perceiver(chooser.seg_opts, MeshOptions(), force=True)
    perceiver.choose(frame)
    t_col, t_dep, t_pair, t_seg, t_mesh, t_all = [], [], [], [], [], []
    n_vertices = 0
    for _ in range(repeat):
        # Stage times, one after the other ...
        t0 = time.perf_counter()
        decode_color(msgs[s.color], "bench")
        t1 = time.perf_counter()
        decode_depth(msgs[s.depth], "bench")
        t2 = time.perf_counter()
        t_col.append(t1 - t0)
        t_dep.append(t2 - t1)
        # ... and the whole per-frame path: decode, then segment + mesh.
        t0 = time.perf_counter()
        color = decode_color(msgs[s.color], "bench")
        depth = decode_depth(msgs[s.depth], "bench")
        t1 = time.perf_counter()
        f = type(frame)(0, frame.stamp, color, depth, frame.intrinsics, frame.frame_id)
        p = perceiver.perceive(f)
        t2 = time.perf_counter()
        t_pair.append(t1 - t0)
        t_seg.append(p.timings_ms["segment"] / 1e3)
        t_mesh.append(p.timings_ms["mesh"] / 1e3)
        t_all.append(t2 - t0)
        n_vertices = p.mesh.n_vertices
    h, w = frame.depth.shape
    print(
        f"{label:<34} {w}x{h}  decode {_median_ms(t_pair):5.2f} (colour "
        f"{_median_ms(t_col):5.2f}, depth {_median_ms(t_dep):5.2f})  "
        f"segment {_median_ms(t_seg):5.2f}  mesh {_median_ms(t_mesh):5.2f}  total "
        f"{_median_ms(t_all):5.2f} ms (median of {repeat}; {n_vertices} vertices); "
        f"object choice once: {_median_ms(t_choose):5.1f} ms"
    )


def _scene_frames() -> list:
    """Three 640×480 frames of the green-felt scene of the perception tests (an orange sheet)."""
    from itertools import islice

    from tcmap_cli.sim import parse_scenario, simulate
    from tests.perception.scenes import SCENES

    sc = parse_scenario({"name": "green-sheet", **SCENES["green-sheet"]})
    return list(islice(simulate(sc, seed=1), 3))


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
        perceiver = Perceiver(SegmentOptions(), MeshOptions(), force=True)
        for frame in rec.frames():
            perceiver.perceive(frame)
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
        for variant, label in (("raw", "rgb8+16UC1"), ("jpeg", "JPEG + compressedDepth")):
            scene = rw.write_mcap_ros(Path(tmp) / f"scene_{variant}.mcap", _scene_frames(),
                                      variant=variant)  # fmt: skip
            bench_frame(scene, args.repeat, f"sim green-sheet {label}")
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
