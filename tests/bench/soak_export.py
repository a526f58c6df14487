"""Soak benchmark of ``tcmap map``'s export: peak RSS and frames/s on long recordings.

A short 640×480 recording (sheet-bend simulated, 20 frames) is played back and forth
(0, 1, …, 19, 18, …, 1, 0, 1, …) with increasing stamps into a long MCAP recording (zstd, about
0.65 MB per frame: 13 GB at 20 000 frames), which ``tcmap map`` then maps as a user would run it,
in a child process whose peak RSS (``VmHWM`` of ``/proc/self/status``, read as it exits: unlike
``ru_maxrss`` it does not count the parent's pages the child held before ``exec``) and wall time
are reported with the frames/s of its ``summary.json``. Linux only.

``--export-only`` feeds synthetic mapped frames (M = 500 tracked points, C of 30 × 30–45, as
the mapper gives at ≈ 500 nodes) straight into the export instead, so 20 000 frames take
minutes instead of an hour: it reports the export's own cost (peak RSS, seconds and bytes
written in all, ``wchar`` of ``/proc/self/io``); the frames/s of a full run follow as
1 / (pipeline time per frame + export time per frame).

Run from the repository root::

    OMP_NUM_THREADS=1 python tests/bench/soak_export.py --data /tmp/soak   # 3000 and 20000 frames
    OMP_NUM_THREADS=1 python tests/bench/soak_export.py --frames 3000 --tree ../other-checkout
    OMP_NUM_THREADS=1 python tests/bench/soak_export.py --export-only --tree ../other-checkout

``--tree`` runs ``tcmap_cli`` from another checkout (to compare with an older version);
``--data`` keeps the recordings there for the next run (they are large: delete them after).
Not collected by pytest (the file name does not start with ``test_``).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import dataclasses
import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

HERE = Path(__file__).resolve().parents[2]
SHORT_FRAMES = 20


def ping_pong(short: Path, n_frames: int, fps: float = 30.0) -> Iterator:
    """The frames of ``short`` played back and forth, ``n_frames`` in all, stamps at ``fps``."""
    from tcmap_cli.io import open_recording

    with open_recording(short) as rec:
        cached = list(rec.frames())
    period = 2 * (len(cached) - 1)
    t0 = cached[0].stamp
    for k in range(n_frames):
        i = k % period
        src = cached[i if i < len(cached) else period - i]
        yield dataclasses.replace(src, index=k, stamp=t0 + k / fps)


def make_long(data: Path, n_frames: int) -> Path:
    """``data/pingpong-N/recording.mcap`` (+ the short one's target.ply), made once."""
    import shutil

    from tcmap_cli.io.ros2_mcap_writer import write_rgbd_mcap
    from tcmap_cli.sim import RenderOptions, d415_camera, load_scenario, write_simulation

    short = data / "short"
    if not (short / "recording.mcap").is_file():
        scen = load_scenario("sheet-bend")
        write_simulation(short, scen, d415_camera(640, 480), RenderOptions(), frames=SHORT_FRAMES)
    long = data / f"pingpong-{n_frames}"
    if not (long / "recording.mcap").is_file():
        long.mkdir(parents=True, exist_ok=True)
        shutil.copy(short / "target.ply", long / "target.ply")
        write_rgbd_mcap(long / "recording.mcap", ping_pong(short / "recording.mcap", n_frames))
    return long / "recording.mcap"


#: Runs ``tcmap ARGS`` and prints the process's peak RSS (kB) on stderr as it exits.
_CHILD = """
import atexit, runpy, sys
def hwm():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM"):
            sys.stderr.write("VMHWM " + line.split()[1] + "\\n")
atexit.register(hwm)
sys.argv = ["tcmap", *sys.argv[1:]]
runpy.run_module("tcmap_cli", run_name="__main__")
"""


def run(tree: Path, rec: Path, out: Path) -> dict:
    """``tcmap map REC -o OUT`` from ``tree`` in a child process: its peak RSS and wall time."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, "-c", _CHILD, "-q", "map", str(rec), "-o", str(out)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"tcmap map failed ({proc.returncode}): {proc.stderr}")
    hwm = [ln.split()[1] for ln in proc.stderr.splitlines() if ln.startswith("VMHWM ")]
    s = json.loads((out / "summary.json").read_text())
    return {
        "frames": s["frames"]["total"],
        "mapped": s["frames"]["mapped"],
        "wall_s": wall,
        "frames_per_s": s["timing"]["frames_per_s"],
        "end_to_end_hz_median": s["timing"]["end_to_end"]["hz_median"],
        "peak_rss_mb": int(hwm[-1]) / 1024,
        "maps_npz_mb": (out / "maps.npz").stat().st_size / 2**20,
    }


def export_child(n_frames: int, out: Path, pace_ms: float = 0.0) -> dict:
    """Feed ``n_frames`` synthetic mapped frames to ``MapExport`` in this process; its costs.

    ``pace_ms`` > 0: frame k is handed over no earlier than k · pace_ms after the start (a
    pipeline at 1000 / pace_ms frames/s), so the export's writes are paced as in a real run.
    """
    import numpy as np

    from tcmap_cli.io.export import FrameRow, MapExport, MappedFrame
    from tcmap_cli.mesh import Mesh

    rng = np.random.default_rng(0)
    y = rng.normal(size=(500, 3))
    faces = np.array([[i, i + 1, i + 2] for i in range(498)], dtype=np.int64)
    pool = []
    for k in range(64):  # distinct frames, cycled: generating them is not the export's cost
        pi = rng.integers(0, 500, 500).astype(np.int64)
        x = y[pi] + rng.normal(0, 0.01, (500, 3))
        pool.append((x, pi, x - y[pi], rng.normal(size=(30, 30 + k % 16))))
    times = {s: 1.0 for s in ("read", "segment", "mesh", "basis", "track", "map", "total")}
    t_export = 0.0
    exp = MapExport(out, Mesh(y, faces))
    start = time.perf_counter()
    for k in range(n_frames):
        if pace_ms > 0:
            time.sleep(max(0.0, start + k * pace_ms / 1e3 - time.perf_counter()))
        x, pi, err, fmap = pool[k % len(pool)]
        frame = MappedFrame(k, k / 30, x, pi, err, 520, fmap)
        row = FrameRow(k, k / 30, "mapped", "", 520, frame.error_norm, 0.01, dict(times))
        t0 = time.perf_counter()
        exp.add(row, frame)
        t_export += time.perf_counter() - t0
    t0 = time.perf_counter()
    exp.close()
    t_export += time.perf_counter() - t0
    wall = time.perf_counter() - start
    io = dict(line.split(": ") for line in Path("/proc/self/io").read_text().splitlines())
    hwm = [ln.split()[1] for ln in Path("/proc/self/status").read_text().splitlines()
           if ln.startswith("VmHWM")]  # fmt: skip
    return {
        "frames": n_frames,
        "pace_ms": pace_ms,
        "wall_s": wall,
        "frames_per_s": n_frames / wall,
        "export_s": t_export,
        "export_ms_per_frame": 1e3 * t_export / n_frames,
        "written_mb": int(io["wchar"]) / 2**20,
        "peak_rss_mb": int(hwm[0]) / 1024,
        "maps_npz_mb": (out / "maps.npz").stat().st_size / 2**20,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", default="3000,20000", help="comma-separated frame counts")
    ap.add_argument("--tree", type=Path, default=HERE, help="checkout to run tcmap_cli from")
    ap.add_argument("--data", type=Path, help="folder for the recordings (kept for next time)")
    ap.add_argument("--json", action="store_true", help="print one JSON line per run")
    ap.add_argument("--export-only", action="store_true", help="synthetic frames, export only")
    ap.add_argument(
        "--pace-ms",
        type=float,
        default=0.0,
        help="--export-only: hand a frame every this many ms (33 = 30 frames/s)",
    )
    ap.add_argument("--export-child", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    sys.path.insert(0, str(args.tree.resolve()))
    if args.export_child:
        n, out = int(args.export_child[0]), Path(args.export_child[1])
        print(json.dumps(export_child(n, out, args.pace_ms)))
        return
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data or Path(tmp)
        for n in (int(v) for v in args.frames.split(",")):
            if args.export_only:
                cmd = [sys.executable, __file__, "--tree", str(args.tree), "--pace-ms",
                       str(args.pace_ms), "--export-child", str(n), str(Path(tmp) / f"exp-{n}")]  # fmt: skip
                res = subprocess.run(cmd, check=True, capture_output=True, text=True)
                r = json.loads(res.stdout.strip().splitlines()[-1])
                print(json.dumps({"tree": str(args.tree), **r}) if args.json else
                      f"{n:6d} frames, export only: {r['frames_per_s']:.1f} frames/s, "
                      f"peak RSS {r['peak_rss_mb']:.0f} MB, "
                      f"export {r['export_s']:.1f} s ({r['export_ms_per_frame']:.2f} ms/frame), "
                      f"written {r['written_mb']:.0f} MB, maps.npz {r['maps_npz_mb']:.0f} MB",
                      flush=True)  # fmt: skip
                continue
            rec = make_long(data, n)
            r = run(args.tree.resolve(), rec, Path(tmp) / f"out-{n}")
            if args.json:
                print(json.dumps({"tree": str(args.tree), **r}), flush=True)
                continue
            print(
                f"{n:6d} frames ({r['mapped']} mapped): peak RSS {r['peak_rss_mb']:.0f} MB, "
                f"wall {r['wall_s']:.0f} s, {r['frames_per_s']:.1f} frames/s (median "
                f"end-to-end {r['end_to_end_hz_median']:.1f} Hz), maps.npz "
                f"{r['maps_npz_mb']:.0f} MB",
                flush=True,
            )


if __name__ == "__main__":
    main()
