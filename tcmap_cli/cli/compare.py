"""``tcmap compare --ntc [RECORDING]``: time-consistent maps against plain ZoomOut per frame."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from tcmap_cli.cli.map import command_line, format_scores, inputs_from, mapping_options
from tcmap_cli.cli.options import TqdmProgress, is_quiet, output_option
from tcmap_cli.cli.render import render_folder
from tcmap_cli.render.plots import PLOT_FORMATS

__all__ = ["compare"]


@click.command("compare")
@mapping_options
@click.option("--ntc", "ntc", is_flag=True,
              help="Compare against plain ZoomOut per frame (the only baseline, so also without it).")  # fmt: skip
@output_option("Output folder (default: a new folder named after RECORDING).")
@click.option("--plot-format", type=click.Choice(PLOT_FORMATS), default="png", show_default=True,
              help="Format of the plots: png (200 dpi), svg or pdf (vector).")  # fmt: skip
@click.option("--video", is_flag=True,
              help="Also render OUT/video.mp4: TC and NTC side by side (see `tcmap render`).")  # fmt: skip
@click.pass_context
def compare(ctx: click.Context, ntc: bool, out: Path | None, plot_format: str, video: bool,
            **kw: Any) -> None:  # fmt: skip
    """Run the time-consistent mapper and plain ZoomOut (NTC) on RECORDING in one pass.

    Writes OUT/tc/ and OUT/ntc/ (the export of `tcmap map` for each), OUT/comparison.json
    (per method: frames, map jumps > 0.1·√area, total variation of ‖e‖, mapping Hz median/p5)
    and the plots OUT/error_norm.png (paper Fig. 8), OUT/rates.png (Fig. 9) and
    OUT/point_error.png (Fig. 15), or .svg/.pdf. NTC maps the same tracked points with the same
    basis, so the two are comparable point by point. ‖e‖ is the norm over all 3M stacked
    coordinates of X(k) − Y[π], in metres.
    """
    from tcmap_cli.pipeline.commands import compare_recording

    overwrite = kw.pop("overwrite")
    quiet = is_quiet(ctx, kw)
    inputs = inputs_from(kw)
    progress = TqdmProgress("compare", quiet)
    try:
        out_dir, comp = compare_recording(inputs, out, overwrite=overwrite, progress=progress,
                                          command=command_line(), plot_format=plot_format)  # fmt: skip
    finally:
        progress.close()
    click.echo(f"{out_dir}: comparison.json, {', '.join(comp.get('plots', []))}")
    for name, label in (("tc", "TC "), ("ntc", "NTC")):
        m = comp["methods"][name]
        hz = f"{m['hz_median']:.1f}" if m["hz_median"] else "-"
        click.echo(
            f"  {label}: {m['frames']} frames, jumps {100 * m['map_jump_fraction']:.2f} % of "
            f"point-frames, TV(‖e‖) {m['error_norm_total_variation_m']:.3f} m, mapping {hz} Hz"
        )
        line = format_scores(m.get("groundtruth"))
        if line:
            click.echo(f"       {line}")
    if video:
        click.echo(render_folder(out_dir, None, quiet=quiet))
