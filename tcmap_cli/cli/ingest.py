"""``tcmap ingest REC -o DIR``: one visible-surface mesh per frame, plus frames.csv."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from tcmap_cli.cli.info import (
    force_option,
    open_from_options,
    recording_options,
    seg_options,
    segment_options_from,
)
from tcmap_cli.cli.options import (
    TqdmProgress,
    is_quiet,
    nodes_option,
    output_option,
    overwrite_option,
    quiet_option,
)

__all__ = ["ingest"]


@click.command("ingest")
@click.argument("rec", type=click.Path(path_type=Path))
@output_option("Output folder (frame_NNNNNN.ply, frames.csv, ingest.json).", required=True)
@overwrite_option
@quiet_option
@click.option("--save-masks", is_flag=True, help="Also write each mask as mask_NNNNNN.png.")
@nodes_option
@recording_options
@seg_options
@force_option
@click.pass_context
def ingest(
    ctx: click.Context, rec: Path, out: Path, overwrite: bool, save_masks: bool, nodes: int,
    force: bool, **kw: Any,
) -> None:  # fmt: skip
    """Segment the object in every frame of recording REC and mesh its visible surface.

    Meshes are in the colour camera's optical frame, in metres. Frames without a usable mesh
    are listed in frames.csv with the reason. Progress goes to stderr. The object colour is
    chosen (or, with --color, checked) on the first frame; a mask that looks like background
    stops with exit 2 and the candidate colours, unless --force.
    """
    from tcmap_cli.io.output import claim_folder
    from tcmap_cli.perception import MeshOptions, ingest_recording

    quiet = is_quiet(ctx, kw)
    mesh_opts = MeshOptions(nodes=nodes)
    seg = segment_options_from(kw)
    # claimed before reading anything; built as a hidden sibling and published at the end
    claim = claim_folder(out, overwrite=overwrite, inputs=[rec], create=False)
    progress = TqdmProgress("ingest", quiet)
    with claim, open_from_options(rec, kw) as recording:
        progress.start(recording.n_color)
        try:
            summary = ingest_recording(
                recording, out, seg, mesh_opts, save_masks=save_masks,
                overwrite=overwrite, force=force, on_frame=progress.update,
            )  # fmt: skip
        finally:
            progress.close()
    from tcmap_cli.perception import lab_to_hex

    click.echo(
        f"{summary.out_dir}: {summary.n_meshed} meshes, {summary.n_skipped} frames skipped, "
        f"object colour {lab_to_hex(summary.color_lab)}, "
        f"{summary.pairing.dropped_color + summary.pairing.dropped_depth} unpaired messages, "
        f"median {summary.median_ms:.1f} ms/frame"
    )
