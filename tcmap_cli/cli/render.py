"""``tcmap render OUT``: a video (or frames, or one frame) of a map, compare or control output."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import click

from tcmap_cli.errors import InputError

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


class RenderProgress:
    """A tqdm bar on stderr (pictures/s), only on terminals; silenced by ``-q``."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.bar: Any = None

    def start(self, total: int) -> None:
        """Open the bar for ``total`` pictures."""
        from tqdm import tqdm

        self.bar = tqdm(total=total, unit="frame", file=sys.stderr, desc="render", leave=False,
                        disable=True if self.quiet else None, dynamic_ncols=True)  # fmt: skip

    def update(self) -> None:
        """One picture done."""
        if self.bar is not None:
            self.bar.update(1)

    def close(self) -> None:
        """Close the bar."""
        if self.bar is not None:
            self.bar.close()


def render_folder(
    folder: Path, out: Path | None, *, frame: int | None = None, fps: float = 10.0,
    size: tuple[int, int] = (1280, 720), overwrite: bool = False, quiet: bool = False,
) -> str:  # fmt: skip
    """Render ``folder`` with a progress bar; return the line to print."""
    from tcmap_cli.render import render_output

    progress = RenderProgress(quiet)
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
@click.option("-o", "--output", "out", type=click.Path(path_type=Path),
              help="A .mp4 video (default FOLDER/video.mp4), a folder for one PNG per frame, "
              "or with --frame a .png/.jpg (default FOLDER/frame_KKKKKK.png).")  # fmt: skip
@click.option("--frame", type=int, default=None,
              help="Render only frame k (the k of frames.csv; a control run's iteration).")  # fmt: skip
@size_option
@click.option("--overwrite", is_flag=True, help="Replace an existing -o.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar (as `tcmap -q`).")
@click.pass_context
def render(ctx: click.Context, folder: Path, out: Path | None, frame: int | None, fps: float,
           size: tuple[int, int], overwrite: bool, quiet: bool) -> None:  # fmt: skip
    """Draw the maps of FOLDER: a `tcmap map`, `compare` or `control` output folder.

    Each picture shows the tracked points X(k) seen from the camera, each coloured by the
    target position it maps to (normalised target coordinates as RGB), the target in the same
    colours, and ‖e(k)‖ up to k; a compare folder shows TC and NTC side by side. Points flagged
    not visible in maps.npz are drawn as grey rings. Reads only maps.npz, summary.json and
    frames.csv (shapes.npz for a control run).
    """
    quiet = quiet or bool((ctx.obj or {}).get("quiet"))
    line = render_folder(folder, out, frame=frame, fps=fps, size=size, overwrite=overwrite,
                         quiet=quiet)  # fmt: skip
    click.echo(line)
