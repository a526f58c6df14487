"""Pinhole camera model and placement for the simulator.

The simulator's intrinsics mimic an Intel RealSense D415 colour stream (to which the depth is
aligned). They are a :class:`tcmap_cli.io.frames.CameraIntrinsics` (``PinholeCamera`` is the same
class), so simulated frames are written and read back with the package's one intrinsics type.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tcmap_cli.errors import SimulationError
from tcmap_cli.io.frames import CameraIntrinsics

__all__ = ["D415_MODES", "PinholeCamera", "d415_camera", "look_at"]

#: (width, height) -> focal length in pixels of a D415 colour stream in that mode (approximate,
#: from typical factory calibrations: 69°×42° field of view for the 16:9 modes).
D415_MODES: dict[tuple[int, int], float] = {
    (1920, 1080): 1380.0,
    (1280, 720): 920.0,
    (848, 480): 615.0,
    (640, 480): 615.0,
    (640, 360): 460.0,
    (424, 240): 307.0,
    (320, 240): 307.0,
}


#: The simulator's camera model is the package's one intrinsics type (pinhole, no distortion).
PinholeCamera = CameraIntrinsics


def d415_camera(width: int = 640, height: int = 480) -> CameraIntrinsics:
    """D415-like colour intrinsics for an image size (a known mode, else scaled from 640×480).

    Raises
    ------
    SimulationError
        If the image is smaller than 8×8 pixels.
    """
    if width < 8 or height < 8:
        msg = f"image size {width}x{height} is too small (at least 8x8)"
        raise SimulationError(msg)
    f = D415_MODES.get((width, height), 615.0 * width / 640.0)
    return CameraIntrinsics(f, f, (width - 1) / 2.0, (height - 1) / 2.0, int(width), int(height))


def look_at(
    eye: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)
) -> NDArray[np.float64]:
    """Camera-to-world pose (4, 4) of an optical frame at ``eye`` looking at ``target``.

    The optical frame has z forward (towards ``target``), x right and y down in the image; ``up``
    (world) points up in the image. All in metres, world frame.
    """
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    norm = np.linalg.norm(z)
    if norm < 1e-9:
        msg = "camera eye and target coincide"
        raise SimulationError(msg)
    z /= norm
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(x) < 1e-9:
        msg = "camera looks along its up vector; choose another elevation"
        raise SimulationError(msg)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, y, z, eye
    return pose
