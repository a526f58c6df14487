"""``tcmap render OUT``: a video (or frames, or one frame) of a map, compare or control output."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from tcmap_cli.cli.options import (
    TqdmProgress,
    is_quiet,
    output_option,
    overwrite_option,
    quiet_option,
)
from tcmap_cli.errors import InputError
from tcmap_cli.render.plots import PLOT_FORMATS

__all__ = ["render", "size_option"]


def _size(ctx: click.Context, param: click.Parameter, value: str) -> tuple[int, int]:
    from tcmap_cli.render.frames import parse_size

    try:
        return parse_size(value)
    except InputError as err:
        raise click.BadParameter(str(err).split(": ", 1)[-1], ctx=ctx, param=param) from err


def size_option(fn: Any) -> Any:
    """``--fps`` and ``--size`` (shared by render and the ``--video`` of map/compare)."""
    fn = click.option("--size", default="1280x720", show_default=True, callback=_size,
                      help="Picture size WIDTHxHEIGHT in pixels (even numbers).")(fn)  # fmt: skip
    return click.option("--fps", type=click.FloatRange(0.1, 240), default=10.0,
                        show_default=True, help="Video frames per second.")(fn)  # fmt: skip


def render_folder(
    folder: Path, out: Path | None, *, frame: int | None = None, fps: float = 10.0,
    size: tuple[int, int] = (1280, 720), overwrite: bool = False, quiet: bool = False,
) -> str:  # fmt: skip
    """Render ``folder`` with a progress bar; return the line to print."""
    from tcmap_cli.render import render_output

    progress = TqdmProgress("render", quiet)
    try:
        res = render_output(folder, out, frame=frame, fps=fps, size=size, overwrite=overwrite,
                            on_start=progress.start, on_frame=progress.update)  # fmt: skip
    finally:
        progress.close()
    w, h = size
    if res.kind == "video":
        return (f"{res.path}: {res.n_frames} frames, {w}x{h}, {fps:g} fps, rendered at "
                f"{res.frames_per_s:.1f} frames/s after a {res.setup_s:.1f} s set-up")  # fmt: skip
    if res.kind == "frames":
        return f"{res.path}: {res.n_frames} PNG frames, {w}x{h}"
    return f"{res.path}: frame {frame}, {w}x{h}"


@click.command("render")
@click.argument("folder", type=click.Path(path_type=Path))
@output_option("A .mp4 video (default FOLDER/video.mp4), a folder for one PNG per frame, or "
               "with --frame a .png/.jpg (default FOLDER/frame_KKKKKK.png).")  # fmt: skip
@click.option("--frame", type=int, default=None,
              help="Render only frame k (the k of frames.csv; a control run's iteration).")  # fmt: skip
@size_option
@click.option("--plots", is_flag=True,
              help="Instead of pictures, (re)draw a compare folder's three plots into -o "
              "(a folder, default FOLDER).")  # fmt: skip
@click.option("--plot-format", type=click.Choice(PLOT_FORMATS), default="png", show_default=True,
              help="With --plots: png (200 dpi), svg or pdf.")  # fmt: skip
@click.option("--normalised", is_flag=True,
              help="With --plots: ‖e(k)‖ divided by its first-frame value, per method.")  # fmt: skip
@overwrite_option
@quiet_option
@click.pass_context
def render(ctx: click.Context, folder: Path, out: Path | None, frame: int | None, fps: float,
           size: tuple[int, int], plots: bool, plot_format: str, normalised: bool,
           overwrite: bool, **kw: Any) -> None:  # fmt: skip
    """Draw the maps of FOLDER: a `tcmap map`, `compare` or `control` output folder.

    Each picture shows the tracked points X(k) seen from the camera, each coloured by the
    target position it maps to (normalised target coordinates as RGB), the target in the same
    colours, and ‖e(k)‖ up to k; a compare folder shows TC and NTC side by side. Points flagged
    not visible in maps.npz are drawn as grey rings. Reads only maps.npz, summary.json and
    frames.csv (shapes.npz for a control run). With --plots, a compare folder's plots instead.
    """
    if plots:
        from tcmap_cli.render.plots import render_plots

        if frame is not None:
            msg = "give --plots or --frame, not both"
            raise click.UsageError(msg)
        paths = render_plots(folder, out, fmt=plot_format, normalised=normalised,
                             overwrite=overwrite)  # fmt: skip
        click.echo(f"{paths[0].parent}: {', '.join(p.name for p in paths)}")
        return
    quiet = is_quiet(ctx, kw)
    line = render_folder(folder, out, frame=frame, fps=fps, size=size, overwrite=overwrite,
                         quiet=quiet)  # fmt: skip
    click.echo(line)
