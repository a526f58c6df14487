"""``tcmap map [RECORDING]``: time-consistent maps of every frame, in files other tools read.

Also home of the input and mapping options shared with ``tcmap compare``.
"""

from __future__ import annotations

import shlex
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from tcmap_cli.cli.info import force_option, recording_options, seg_options, segment_options_from
from tcmap_cli.cli.options import (
    TqdmProgress,
    is_quiet,
    mapper_options,
    nodes_option,
    output_option,
    overwrite_option,
    quiet_option,
)

if TYPE_CHECKING:
    from tcmap_cli.pipeline.commands import Inputs

__all__ = [
    "TqdmProgress",
    "inputs_from",
    "is_quiet",
    "map_cmd",
    "map_settings_options",
    "mapping_options",
]

F = Callable[..., Any]


def mapping_options(fn: F) -> F:
    """Recording, target, ground truth, meshing and mapper options (shared by map and compare).

    Also the output policy's ``--overwrite`` and the command's ``-q``; each command adds its
    own ``-o``.
    """
    return click.argument("recording", required=False, type=click.Path(path_type=Path))(
        map_settings_options(fn)
    )


def map_settings_options(fn: F) -> F:
    """The options of :func:`mapping_options` without RECORDING (also used by batch)."""
    opts = [
        click.option(
            "-t",
            "--target",
            type=click.Path(path_type=Path),
            help="Target: a mesh (PLY/OBJ/OFF/STL) or a recording. Default: target.ply (or "
            "<stem>.target.ply) beside RECORDING, else RECORDING's last frame.",
        ),
        click.option(
            "--target-frame",
            type=click.IntRange(min=0),
            help="Frame of a recording target (default: its last meshed frame).",
        ),
        click.option(
            "--groundtruth",
            type=click.Path(path_type=Path),
            help="groundtruth.npz from `tcmap simulate`: adds map error, drift and jumps "
            "(in √area of the target) to the summary.",
        ),
        overwrite_option,
        quiet_option,
        nodes_option,
        mapper_options,
    ]
    for opt in reversed(opts):
        fn = opt(fn)
    return recording_options(seg_options(force_option(fn)))


def inputs_from(kw: dict[str, Any]) -> Inputs:
    """Build :class:`~tcmap_cli.pipeline.commands.Inputs` from the options (pops them)."""
    from tcmap_cli.perception import MeshOptions
    from tcmap_cli.pipeline.commands import Inputs
    from tcmap_cli.pipeline.source import RecordingOptions

    rec_opts = RecordingOptions(
        color_topic=kw.pop("color_topic"),
        depth_topic=kw.pop("depth_topic"),
        info_topic=kw.pop("info_topic"),
        intrinsics=kw.pop("intrinsics"),
        depth_scale=kw.pop("depth_scale"),
        pair_tolerance=kw.pop("pair_tolerance"),
    )
    return Inputs(
        recording=kw.pop("recording", None),
        target=kw.pop("target"),
        target_frame=kw.pop("target_frame"),
        groundtruth=kw.pop("groundtruth"),
        rec_opts=rec_opts,
        seg_opts=segment_options_from(kw),
        mesh_opts=MeshOptions(nodes=kw.pop("nodes")),
        mapper=kw.pop("mapper"),
        force=kw.pop("force"),
    )


def command_line() -> str:
    """The command line as typed (for the summary)."""
    return shlex.join(["tcmap", *sys.argv[1:]])


def format_scores(gt: dict[str, Any] | None) -> str:
    """One line of ground-truth figures (units of √area), or ''."""
    if not gt or not gt.get("frames"):
        return ""
    return (
        f"ground truth (×√area): map error mean {gt['map_error_mean']:.4f} "
        f"(max {gt['map_error_max']:.4f}), drift median {gt['drift_median_max']:.4f}, "
        f"jumps {100 * gt['jump_fraction']:.2f} % of point-frames"
    )


@click.command("map")
@mapping_options
@output_option("Output folder (default: a new folder named after RECORDING).")
@click.option("--method", type=click.Choice(["tc", "ntc"]), default="tc", show_default=True,
              help="tc = time-consistent mapper; ntc = plain ZoomOut per frame (same points).")  # fmt: skip
@click.option(
    "--ply", is_flag=True, help="Also write each frame's mesh coloured by the map (OUT/ply/)."
)
@click.option("--mcap-out", type=click.Path(dir_okay=False, path_type=Path),
              help="Also write the results as a Foxglove MCAP (point clouds X(k), Y[π], error).")  # fmt: skip
@click.option("--video", is_flag=True,
              help="Also render OUT/video.mp4 of the maps (see `tcmap render`).")  # fmt: skip
@click.pass_context
def map_cmd(ctx: click.Context, out: Path | None, method: str, ply: bool, mcap_out: Path | None,
            video: bool, **kw: Any) -> None:  # fmt: skip
    """Map every frame of RECORDING to the target and write maps.npz, frames.csv, summary.json.

    RECORDING is any recording `tcmap ingest` reads (.mcap, .bag, rosbag2 folder, .db3) or an
    `ingest` output folder; without it, the bundled sample. Per mapped frame: the tracked
    points X(k) (camera optical frame, m), the matched target vertex of each, the shape error
    E(k) = X(k) − Y[π] and the functional map. Frames without a usable mesh are listed as
    skipped in frames.csv. Ctrl-C keeps the frames done (exit 130).
    """
    from tcmap_cli.pipeline.commands import map_recording

    overwrite = kw.pop("overwrite")
    quiet = is_quiet(ctx, kw)
    inputs = inputs_from(kw)
    progress = TqdmProgress(f"map ({method})", quiet)
    try:
        out_dir, res = map_recording(inputs, out, method=method, ply=ply, mcap_out=mcap_out,
                                     overwrite=overwrite, progress=progress,
                                     command=command_line())  # fmt: skip
    finally:
        progress.close()
    s = res.summaries[method]
    fr, tm = s["frames"], s["timing"]
    e2e = tm["end_to_end"]["hz_median"]
    mapping = tm["mapping"]["hz_median"]
    click.echo(
        f"{out_dir}: {fr['mapped']} of {fr['total']} frames mapped ({fr['skipped']} skipped), "
        f"{fr['tracked_points']} tracked points; median "
        + (f"{e2e:.1f} Hz end-to-end, {mapping:.1f} Hz mapping" if e2e else "- Hz")
    )
    line = format_scores(s.get("groundtruth"))
    if line:
        click.echo(line)
    if video:
        from tcmap_cli.cli.render import render_folder

        click.echo(render_folder(out_dir, None, quiet=quiet))
