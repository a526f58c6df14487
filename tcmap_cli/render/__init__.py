"""Pictures of the results: map colours, rendered frames and videos, and the comparison plots.

``render`` only reads what the other commands wrote (``maps.npz``, ``summary.json``,
``frames.csv``, a control run's ``shapes.npz``), so it works on any output folder.
"""

from tcmap_cli.render.colors import position_palette, target_palette
from tcmap_cli.render.frames import DEFAULT_SIZE, FrameRenderer, parse_size
from tcmap_cli.render.image import save_image
from tcmap_cli.render.outputs import MethodFrames, RenderInput, load_output
from tcmap_cli.render.video import DEFAULT_FPS, RenderResult, render_output

__all__ = [
    "DEFAULT_FPS",
    "DEFAULT_SIZE",
    "FrameRenderer",
    "MethodFrames",
    "RenderInput",
    "RenderResult",
    "load_output",
    "parse_size",
    "position_palette",
    "render_output",
    "save_image",
    "target_palette",
]
