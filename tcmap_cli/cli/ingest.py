"""``tcmap ingest REC -o DIR``: one visible-surface mesh per frame, plus frames.csv."""

from __future__ import annotations

import sys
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

__all__ = ["ingest"]


@click.command("ingest")
@click.argument("rec", type=click.Path(path_type=Path))
@click.option("-o", "--output", "out", required=True, type=click.Path(path_type=Path),
              help="Output directory (frame_NNNNNN.ply, frames.csv, ingest.json).")  # fmt: skip
@click.option("--overwrite", is_flag=True, help="Replace an existing non-empty output directory.")
@click.option("--save-masks", is_flag=True, help="Also write each mask as mask_NNNNNN.png.")
@click.option("--nodes", type=click.IntRange(min=10), default=500, show_default=True,
              help="Target vertices per mesh (reached within ±15 %).")  # fmt: skip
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
    from tqdm import tqdm

    from tcmap_cli.perception import MeshOptions, ingest_recording
    from tcmap_cli.perception.ingest import check_output_dir

    check_output_dir(out, overwrite)  # fail before reading anything
    seg = segment_options_from(kw)
    quiet = bool((ctx.obj or {}).get("quiet"))
    with open_from_options(rec, kw) as recording:
        # disable=None: a bar on terminals only, not in logs or pipes
        bar = tqdm(
            total=recording.n_color,
            unit="frame",
            file=sys.stderr,
            disable=True if quiet else None,
            desc="ingest",
            leave=False,
        )
        with bar:
            summary = ingest_recording(
                recording, out, seg, MeshOptions(nodes=nodes), save_masks=save_masks,
                overwrite=overwrite, force=force, on_frame=lambda _r: bar.update(1),
            )  # fmt: skip
    from tcmap_cli.perception import lab_to_hex

    click.echo(
        f"{summary.out_dir}: {summary.n_meshed} meshes, {summary.n_skipped} frames skipped, "
        f"object colour {lab_to_hex(summary.color_lab)}, "
        f"{summary.pairing.dropped_color + summary.pairing.dropped_depth} unpaired messages, "
        f"median {summary.median_ms:.1f} ms/frame"
    )
