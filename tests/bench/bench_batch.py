"""Benchmark ``tcmap batch``: N recordings on 2 local workers against mapping them one by one.

The recordings are copies of the bundled sample (40 frames, 424×240, with target and ground
truth beside each). "One by one" maps them in turn in one process (``map_recording``, imports
paid once); ``tcmap batch --workers W`` runs as a user would run it (a child process, cluster
start-up included). Wall times are medians over ``--repeat`` interleaved runs.

Run from the repository root::

    OMP_NUM_THREADS=1 python tests/bench/bench_batch.py [--recordings 4] [--repeat 3]

Not collected by pytest (the file name does not start with ``test_``).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(HERE))


def one_by_one(recs: list[Path], out: Path) -> float:
    """Wall time of mapping ``recs`` in turn in a child process (imports paid once)."""
    code = (
        "import sys, time; from pathlib import Path\n"
        "from tcmap_cli.pipeline.commands import Inputs, map_recording\n"
        "from tcmap_cli.batch.jobs import default_groundtruth_path\n"
        "t = time.perf_counter()\n"
        "for i, r in enumerate(sys.argv[2:]):\n"
        "    map_recording(Inputs(recording=Path(r), groundtruth=default_groundtruth_path(Path(r))),"
        " Path(sys.argv[1]) / str(i))\n"
        "print(time.perf_counter() - t)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(HERE)}
    t0 = time.perf_counter()
    _run([sys.executable, "-c", code, str(out), *map(str, recs)], env)
    return time.perf_counter() - t0


def _run(cmd: list[str], env: dict[str, str]) -> None:
    res = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(f"{cmd[:4]}... failed ({res.returncode}):\n{res.stderr}")


def batch(recs: list[Path], out: Path, workers: int) -> float:
    """Wall time of ``tcmap batch RECS -o OUT --workers W`` in a child process."""
    env = {**os.environ, "PYTHONPATH": str(HERE)}
    cmd = [sys.executable, "-m", "tcmap_cli", "-q", "batch", *map(str, recs), "-o", str(out),
           "--workers", str(workers)]  # fmt: skip
    t0 = time.perf_counter()
    _run(cmd, env)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recordings", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    sample = HERE / "sample_data" / "sheet-bend"
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        recs = []
        for i in range(args.recordings):
            shutil.copytree(sample, base / f"run{i}")
            recs.append(base / f"run{i}" / "recording.mcap")
        times: dict[str, list[float]] = {"one by one": [], "batch 1 worker": [],
                                         "batch 2 workers": []}  # fmt: skip
        for r in range(args.repeat):  # interleaved, so a busy spell hits all three alike
            times["one by one"].append(one_by_one(recs, base / f"seq{r}"))
            times["batch 1 worker"].append(batch(recs, base / f"b1-{r}", 1))
            times["batch 2 workers"].append(batch(recs, base / f"b2-{r}", 2))
        med = {k: statistics.median(v) for k, v in times.items()}
        for k, v in times.items():
            print(f"{k:16s} median {med[k]:6.1f} s  ({', '.join(f'{t:.1f}' for t in v)})")
        print(
            f"speed-up, 2 workers vs one by one: {med['one by one'] / med['batch 2 workers']:.2f}x;"
            f" vs 1 worker: {med['batch 1 worker'] / med['batch 2 workers']:.2f}x"
        )


if __name__ == "__main__":
    main()
