"""``tcmap compare --ntc``: both methods in one pass, comparison.json and the paper's plots.

Output folder::

    OUT/tc/, OUT/ntc/      the export contract of each method (maps.npz, frames.csv, summary.json)
    OUT/comparison.json    per method: frames, map jumps, total variation of ‖e‖, Hz median/p5
                           (+ ground-truth scores with a ground truth)
    OUT/error_norm.png     Fig. 8: ‖e‖ and ‖e_NTC‖ over k
    OUT/rates.png          Fig. 9: mapping-frequency box plots and the M_ret histogram
    OUT/point_error.png    Fig. 15: per-point error over k, as images
"""

from __future__ import annotations

import csv
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from tcmap_cli.io.export import FrameRow, write_json
from tcmap_cli.mapping import MapperOptions
from tcmap_cli.pipeline.groundtruth import GroundTruth
from tcmap_cli.pipeline.metrics import method_metrics
from tcmap_cli.pipeline.plots import plot_error_norms, plot_point_errors, plot_rates
from tcmap_cli.pipeline.run import MethodOutput, RunOptions, run_map
from tcmap_cli.pipeline.source import FrameSource
from tcmap_cli.pipeline.target import TargetChoice

__all__ = ["PLOTS", "compare_outputs", "run_compare"]

PLOTS = ("error_norm.png", "rates.png", "point_error.png")


def _mapping_ms(out_dir: Path) -> np.ndarray:
    """(K,) ms of basis + icp + track + map of each mapped frame, from frames.csv."""
    with (out_dir / "frames.csv").open(newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["status"] == "mapped"]
    stages = ("basis_ms", "icp_ms", "track_ms", "map_ms")
    return np.array([sum(float(r[s]) for s in stages if r.get(s)) for r in rows], dtype=np.float64)


def compare_outputs(
    out_dir: str | os.PathLike[str], summaries: dict[str, dict[str, Any]]
) -> dict[str, Any]:
    """Write comparison.json and the plots from ``OUT/tc`` and ``OUT/ntc``; return the comparison."""
    out = Path(out_dir)
    loaded = {}
    for m in ("tc", "ntc"):
        with np.load(out / m / "maps.npz") as z:
            loaded[m] = {k: z[k] for k in z.files}
    y = loaded["tc"]["target_vertices"]
    faces = loaded["tc"]["target_faces"]
    from tcmap_cli.mesh import Mesh

    scale = float(np.sqrt(Mesh(y, faces).area)) if len(faces) else 1.0
    ms = {m: _mapping_ms(out / m) for m in loaded}
    comparison: dict[str, Any] = {
        "jump_threshold": "0.1 * sqrt(target area)",
        "sqrt_target_area_m": scale,
        "methods": {},
    }
    for m, a in loaded.items():
        block = method_metrics(
            y, a["target_index"], a["error_norm"], ms[m][1:] if len(ms[m]) > 1 else ms[m], scale
        )
        gt = summaries.get(m, {}).get("groundtruth")
        if gt:
            block["groundtruth"] = {k: v for k, v in gt.items() if k != "per_frame"}
        comparison["methods"][m] = block
    if len(loaded["tc"]["stamp"]):
        plot_error_norms(loaded["tc"], loaded["ntc"], out / PLOTS[0])
        plot_rates(ms["tc"][1:], ms["ntc"][1:], loaded["tc"]["n_retrieved"], out / PLOTS[1])
        plot_point_errors(loaded["tc"], loaded["ntc"], out / PLOTS[2])
        comparison["plots"] = list(PLOTS)
    write_json(out / "comparison.json", comparison)
    return comparison


def run_compare(
    source: FrameSource,
    target: TargetChoice,
    out_dir: str | os.PathLike[str],
    options: MapperOptions | None = None,
    *,
    run_options: RunOptions | None = None,
    groundtruth: GroundTruth | None = None,
    on_frame: Callable[[FrameRow], None] | None = None,
) -> dict[str, Any]:
    """Run TC and NTC in one pass into ``OUT/tc`` and ``OUT/ntc``, then compare and plot.

    An interrupted run still leaves both folders loadable; the comparison is written only for
    a complete run (KeyboardInterrupt propagates).
    """
    out = Path(out_dir)
    res = run_map(
        source,
        target,
        {"tc": MethodOutput(out / "tc"), "ntc": MethodOutput(out / "ntc")},
        options,
        run_options=run_options,
        groundtruth=groundtruth,
        on_frame=on_frame,
    )
    return compare_outputs(out, res.summaries)
