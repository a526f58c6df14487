"""``tcmap render``: an output folder to an MP4 video, a folder of PNG frames, or one PNG.

The video is H.264 (yuv420p, plays in browsers and common players) through imageio-ffmpeg, which
ships its own ffmpeg binary. Outputs follow the output policy of
:mod:`tcmap_cli.io.output`: claimed, an existing destination refused unless ``overwrite``, never
written onto (or over) the files read, written under a temporary name and renamed into place,
so an interrupted render leaves nothing half-written and an earlier result untouched.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import InputError
from tcmap_cli.io.output import atomic_path, claim_file, claim_folder, make_folder, publish_folder
from tcmap_cli.render.frames import DEFAULT_SIZE, FrameRenderer
from tcmap_cli.render.image import save_image
from tcmap_cli.render.outputs import RenderInput, load_output

__all__ = ["DEFAULT_FPS", "RenderResult", "render_output", "write_mp4"]

DEFAULT_FPS = 10.0
VIDEO_SUFFIXES = (".mp4", ".m4v", ".mov")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


@dataclass(frozen=True)
class RenderResult:
    """What was written.

    Attributes
    ----------
    path : the video, frames folder or image.
    kind : "video", "frames" or "image".
    n_frames : pictures written.
    seconds : wall time of drawing and writing the pictures, s (after the set-up).
    setup_s : wall time of building the figure and its static background, s.
    """

    path: Path
    kind: str
    n_frames: int
    seconds: float
    setup_s: float = 0.0

    @property
    def frames_per_s(self) -> float:
        """Pictures per second, drawing + encoding (set-up excluded)."""
        return self.n_frames / self.seconds if self.seconds > 0 else 0.0


def write_mp4(
    frames: Callable[[int], NDArray[np.uint8]],
    n: int,
    path: Path,
    size: tuple[int, int],
    fps: float,
    on_frame: Callable[[], None] | None = None,
) -> None:
    """Encode ``frames(i)`` (RGBA (H, W, 4) uint8), i < n, as H.264 into ``path`` (written as is).

    ffmpeg runs as a separate process, so it encodes while the next frame is drawn. Preset
    ``superfast`` (measured at 1280×720: 1.5× the encoding rate of ``veryfast`` for 2× the
    file size, ≈ 2.5 Mbit/s at 10 fps), CRF 20 (no visible loss on flat-coloured plots).
    """
    import imageio_ffmpeg

    gen = imageio_ffmpeg.write_frames(
        str(path), size, pix_fmt_in="rgba", pix_fmt_out="yuv420p", fps=fps, codec="libx264",
        quality=None, macro_block_size=2, ffmpeg_log_level="error",
        output_params=["-crf", "20", "-preset", "superfast", "-movflags", "+faststart"],
    )  # fmt: skip
    try:
        gen.send(None)
        for i in range(n):
            gen.send(frames(i))
            if on_frame is not None:
                on_frame()
    finally:
        gen.close()


def _write_folder(renderer: FrameRenderer, dest: Path, on_frame: Callable[[], None] | None) -> int:
    """frame_NNNNNN.png per row into a temporary sibling folder, then published as ``dest``."""
    make_folder(dest.parent)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent))
    try:
        for row, k in enumerate(renderer.data.index):
            save_image(tmp / f"frame_{int(k):06d}.png", renderer.render(row))
            if on_frame is not None:
                on_frame()
        publish_folder(tmp, dest)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return len(renderer.data.index)


def _default_dest(data: RenderInput, frame: int | None) -> Path:
    return data.folder / ("video.mp4" if frame is None else f"frame_{frame:06d}.png")


def render_output(
    folder: str | os.PathLike[str],
    dest: str | os.PathLike[str] | None = None,
    *,
    frame: int | None = None,
    fps: float = DEFAULT_FPS,
    size: tuple[int, int] = DEFAULT_SIZE,
    overwrite: bool = False,
    on_start: Callable[[int], None] | None = None,
    on_frame: Callable[[], None] | None = None,
) -> RenderResult:
    """Render a ``tcmap map``/``compare``/``control`` output folder.

    Parameters
    ----------
    folder : the output folder read (see :func:`~tcmap_cli.render.outputs.load_output`).
    dest : ``*.mp4`` (a video, the default ``FOLDER/video.mp4``), ``*.png``/``*.jpg`` (one frame,
        with ``frame``; default ``FOLDER/frame_KKKKKK.png``) or a folder (``frame_KKKKKK.png``
        per mapped frame).
    frame : render only frame k (the ``k`` of frames.csv, or the control iteration).
    fps : video frame rate, frames per second.
    size : (width, height) pixels.
    overwrite : replace an existing ``dest``.
    on_start, on_frame : progress callbacks (number of pictures; one picture done).

    Raises
    ------
    InputError
        Not an output folder, ``frame`` not mapped, ``dest`` exists without ``overwrite`` or is
        the input, a bad suffix, ``fps`` out of range.
    """
    import time

    if not 0.1 <= fps <= 240:
        msg = f"--fps {fps}: expected 0.1 to 240 frames per second"
        raise InputError(msg)
    data = load_output(Path(folder))
    if not len(data.index):
        msg = f"{data.folder}: no mapped frames to render"
        raise InputError(msg)
    row = data.row_of(frame) if frame is not None else None
    dest = Path(dest) if dest is not None else _default_dest(data, frame)
    suffix = dest.suffix.lower()
    if frame is not None and suffix not in IMAGE_SUFFIXES:
        msg = f"{dest}: --frame writes one image: give -o NAME.png or NAME.jpg"
        raise InputError(msg)
    if frame is None and suffix in IMAGE_SUFFIXES:
        msg = f"{dest}: one image needs --frame K (or give -o video.mp4 or a folder)"
        raise InputError(msg)
    is_folder = frame is None and suffix not in VIDEO_SUFFIXES
    if is_folder and suffix:
        msg = f"{dest}: unknown video format {suffix!r} (use .mp4, or a folder for PNG frames)"
        raise InputError(msg)
    if is_folder:
        claim = claim_folder(dest, overwrite=overwrite, inputs=data.files, create=False)
    else:
        claim = claim_file(dest, overwrite=overwrite, inputs=data.files)
    with claim:
        t0 = time.perf_counter()
        renderer = FrameRenderer(data, size)
        t1 = time.perf_counter()
        n = 1 if row is not None else len(data.index)
        if on_start is not None:
            on_start(n)
        if row is not None:
            save_image(dest, renderer.render(row))
            kind = "image"
        elif is_folder:
            _write_folder(renderer, dest, on_frame)
            kind = "frames"
        else:
            with atomic_path(dest) as tmp:
                write_mp4(renderer.render_rgba, n, tmp, size, fps, on_frame)
            kind = "video"
        return RenderResult(dest, kind, n, time.perf_counter() - t1, t1 - t0)
