"""``tcmap compare --ntc``: both methods in one pass, comparison.json and the paper's plots.

Output folder::

    OUT/tc/, OUT/ntc/      the export contract of each method (maps.npz, frames.csv, summary.json)
    OUT/comparison.json    per method: frames, map jumps, total variation of ‖e‖, Hz median/p5
                           (+ ground-truth scores with a ground truth)
    OUT/error_norm.png     Fig. 8: ‖e‖ and ‖e_NTC‖ over k, one y-axis
    OUT/rates.png          Fig. 9: mapping-frequency box plots and the M_ret histogram
    OUT/point_error.png    Fig. 15: per-point error over k, as images
                           (.svg or .pdf instead of .png with ``plot_format``)
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from tcmap_cli.io.export import FrameRow, write_json
from tcmap_cli.mapping import MapperOptions
from tcmap_cli.pipeline.groundtruth import GroundTruth
from tcmap_cli.pipeline.metrics import method_metrics
from tcmap_cli.pipeline.run import MethodOutput, RunOptions, run_map
from tcmap_cli.pipeline.source import FrameSource
from tcmap_cli.pipeline.target import TargetChoice
from tcmap_cli.render.plots import PLOT_FORMATS, mapping_ms, plot_names, write_compare_plots

__all__ = ["PLOTS", "compare_outputs", "run_compare"]

#: Every plot file a compare folder may hold (each format).
PLOTS = tuple(name for fmt in PLOT_FORMATS for name in plot_names(fmt))


def compare_outputs(
    out_dir: str | os.PathLike[str],
    summaries: dict[str, dict[str, Any]],
    plot_format: str = "png",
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
    ms = {m: mapping_ms(out / m) for m in loaded}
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
    plots = write_compare_plots(out, plot_format, arrays=loaded)
    if plots:
        comparison["plots"] = plots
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
    plot_format: str = "png",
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
    return compare_outputs(out, res.summaries, plot_format)
