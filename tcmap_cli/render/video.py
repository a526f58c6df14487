"""``tcmap render``: an output folder to an MP4 video, a folder of PNG frames, or one PNG.

The video is H.264 (yuv420p, plays in browsers and common players) through imageio-ffmpeg, which
ships its own ffmpeg binary. Every result is written to a temporary name and renamed into place,
so an interrupted render leaves nothing half-written and an existing result untouched; an
existing destination is refused unless ``overwrite``, and a destination that is (or holds) the
input is always refused.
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
from tcmap_cli.io.atomic import atomic_path
from tcmap_cli.render.frames import DEFAULT_SIZE, FrameRenderer
from tcmap_cli.render.image import save_image
from tcmap_cli.render.outputs import RenderInput, load_output

__all__ = ["DEFAULT_FPS", "RenderResult", "render_output", "write_mp4"]

DEFAULT_FPS = 10.0
VIDEO_SUFFIXES = (".mp4", ".m4v", ".mov")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
#: Names an output folder holds: a frames folder holding one of them would be an input.
_INPUT_NAMES = ("maps.npz", "shapes.npz", "summary.json", "frames.csv", "tc", "ntc")


@dataclass(frozen=True)
class RenderResult:
    """What was written.

    Attributes
    ----------
    path : the video, frames folder or image.
    kind : "video", "frames" or "image".
    n_frames : pictures written.
    seconds : wall time of drawing and writing, s.
    """

    path: Path
    kind: str
    n_frames: int
    seconds: float

    @property
    def frames_per_s(self) -> float:
        """Pictures per second, drawing + encoding."""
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

    ffmpeg runs as a separate process, so it encodes while the next frame is drawn.
    """
    import imageio_ffmpeg

    gen = imageio_ffmpeg.write_frames(
        str(path), size, pix_fmt_in="rgba", pix_fmt_out="yuv420p", fps=fps, codec="libx264",
        quality=None, macro_block_size=2, ffmpeg_log_level="error",
        output_params=["-crf", "20", "-preset", "veryfast", "-movflags", "+faststart"],
    )  # fmt: skip
    try:
        gen.send(None)
        for i in range(n):
            gen.send(frames(i))
            if on_frame is not None:
                on_frame()
    finally:
        gen.close()


def _check_dest(dest: Path, src: Path, overwrite: bool, folder: bool) -> None:
    src_r, dest_r = src.resolve(), dest.resolve()
    if dest_r == src_r or dest_r in src_r.parents:
        msg = f"{dest}: is the input folder or holds it; give another -o"
        raise InputError(msg)
    if folder and dest.is_dir() and any((dest / n).exists() for n in _INPUT_NAMES):
        msg = f"{dest}: holds tcmap results (an input?); give another -o"
        raise InputError(msg)
    if dest.exists() and not overwrite and (not folder or dest.is_file() or any(dest.iterdir())):
        msg = f"{dest}: exists (use --overwrite to replace it)"
        raise InputError(msg)
    if dest.exists() and folder != dest.is_dir():
        what = "a file" if folder else "a folder"
        msg = f"{dest}: exists and is {what}"
        raise InputError(msg)


def _write_folder(renderer: FrameRenderer, dest: Path, on_frame: Callable[[], None] | None) -> int:
    """frame_NNNNNN.png per row into a temporary sibling folder, then renamed to ``dest``."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent))
    try:
        os.chmod(tmp, 0o777 & ~_umask())
        for row, k in enumerate(renderer.data.index):
            save_image(tmp / f"frame_{int(k):06d}.png", renderer.render(row))
            if on_frame is not None:
                on_frame()
        if dest.exists():
            old = dest.with_name(f".{dest.name}.old")
            dest.rename(old)
            tmp.rename(dest)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(dest)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return len(renderer.data.index)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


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
    data = load_output(folder)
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
    _check_dest(dest, data.folder, overwrite, is_folder)
    t0 = time.perf_counter()
    renderer = FrameRenderer(data, size)
    if row is not None:
        if on_start is not None:
            on_start(1)
        save_image(dest, renderer.render(row))
        return RenderResult(dest, "image", 1, time.perf_counter() - t0)
    n = len(data.index)
    if on_start is not None:
        on_start(n)
    if is_folder:
        _write_folder(renderer, dest, on_frame)
        return RenderResult(dest, "frames", n, time.perf_counter() - t0)
    with atomic_path(dest) as tmp:
        write_mp4(renderer.render_rgba, n, tmp, size, fps, on_frame)
        os.chmod(tmp, 0o666 & ~_umask())
    return RenderResult(dest, "video", n, time.perf_counter() - t0)
