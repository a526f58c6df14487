"""Benchmark ``tcmap render``: pictures per second, drawing alone and drawing + H.264 encoding.

Maps the bundled sample once (``tcmap compare``, 40 frames, ≈500 tracked points) into a
temporary folder, then renders its TC folder (2 panels) and the compare folder (3 panels) at
640×360 and 1280×720. Drawing: median per-frame time of :meth:`FrameRenderer.render_rgba` over
3 passes. Video: :func:`render_output` to an MP4, frames per wall second with the figure set-up (40
frames) and without it.

Run from the repository root:  OMP_NUM_THREADS=1 python tests/bench/bench_render.py
Not collected by pytest (the file name does not start with ``test_``).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tcmap_cli.pipeline.commands import Inputs, compare_recording
from tcmap_cli.render import FrameRenderer, load_output, render_output


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "cmp"
        compare_recording(Inputs(), out)
        print("| input | size | setup s | draw ms/frame | draw frames/s | video frames/s | "
              "video frames/s after set-up |")  # fmt: skip
        print("|---|---|---|---|---|---|---|")
        for name, folder in (("map (TC)", out / "tc"), ("compare", out)):
            data = load_output(folder)
            for size in ((640, 360), (1280, 720)):
                t0 = time.perf_counter()
                r = FrameRenderer(data, size)
                setup = time.perf_counter() - t0
                ms = []
                for _ in range(3):
                    for i in range(len(data.index)):
                        t = time.perf_counter()
                        r.render_rgba(i)
                        ms.append(1e3 * (time.perf_counter() - t))
                med = float(np.median(ms))
                res = render_output(folder, Path(tmp) / f"v{size[0]}.mp4", size=size,
                                    overwrite=True)  # fmt: skip
                total = res.n_frames / (res.seconds + res.setup_s)
                print(f"| {name} | {size[0]}x{size[1]} | {setup:.2f} | {med:.1f} | "
                      f"{1e3 / med:.0f} | {total:.1f} | {res.frames_per_s:.1f} |")  # fmt: skip


if __name__ == "__main__":
    main()
