"""A tiny synthetic RGB-D scene: a red bent sheet in front of a grey wall.

Shared by the reader, perception and CLI tests and the ingest benchmark.
"""

from __future__ import annotations

import numpy as np

from tcmap_cli.io.frames import CameraIntrinsics, RgbdFrame

OBJECT_RGB = (200, 30, 40)
WALL_DEPTH_M = 1.5


def intrinsics(width: int, height: int) -> CameraIntrinsics:
    f = 0.9 * width
    return CameraIntrinsics(f, f, (width - 1) / 2.0, (height - 1) / 2.0, width, height)


def make_frame(k: int, width: int = 160, height: int = 120, stamp0: float = 100.0) -> RgbdFrame:
    """Frame k: the sheet (an ellipse in the image) bends a little more every frame.

    depth is quantised to whole millimetres, so 16UC1 round trips are exact.
    """
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    x = (u - width / 2) / (width / 2)
    y = (v - height / 2) / (height / 2)
    inside = (x / 0.6) ** 2 + (y / 0.7) ** 2 <= 1.0
    depth = np.full((height, width), WALL_DEPTH_M)
    bend = 0.05 + 0.02 * k
    depth[inside] = 0.8 - bend * (1 - x[inside] ** 2) + 0.03 * y[inside]
    depth = np.round(depth * 1000) / 1000
    shade = 0.8 + 0.2 * (1 - x**2)
    color = np.empty((height, width, 3), dtype=np.uint8)
    color[:] = (128, 128, 128)
    obj = (np.array(OBJECT_RGB)[None, :] * shade[inside][:, None]).clip(0, 255)
    color[inside] = obj.astype(np.uint8)
    depth32 = depth.astype(np.float32)
    depth32[:3, :3] = np.nan  # a hole (0 in 16UC1)
    return RgbdFrame(k, stamp0 + 0.1 * k, color, depth32, intrinsics(width, height), "cam_optical")
