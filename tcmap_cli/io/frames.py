"""The RGB-D frame value types every reader yields and every later stage consumes.

These are the only camera-intrinsics and RGB-D frame types of the package: the readers, the
MCAP writer, the simulator (whose frames extend :class:`RgbdFrame` with ground truth) and the
control sources all use them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tcmap_cli.errors import InputError

__all__ = ["CameraIntrinsics", "RgbdFrame"]


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of the colour camera (depth is aligned to it).

    Attributes
    ----------
    fx, fy : float, pixels. Focal lengths.
    cx, cy : float, pixels. Principal point, in the convention of ``sensor_msgs/CameraInfo``
        (pixel (u, v) with integer coordinates at pixel centres, u right, v down).
    width, height : int, pixels. Image size the intrinsics belong to.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        vals = (self.fx, self.fy, self.cx, self.cy)
        if not all(np.isfinite(vals)) or self.fx <= 0 or self.fy <= 0:
            msg = f"invalid intrinsics fx={self.fx}, fy={self.fy}, cx={self.cx}, cy={self.cy}"
            raise InputError(msg)
        if self.width <= 0 or self.height <= 0:
            msg = f"invalid image size {self.width}x{self.height} for intrinsics"
            raise InputError(msg)

    @property
    def matrix(self) -> NDArray[np.float64]:
        """(3, 3) float64: the camera matrix K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]."""
        return np.array(
            [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]], dtype=np.float64
        )

    def project(self, points: ArrayLike) -> NDArray[np.float64]:
        """Pixel coordinates (M, 2) float64 (u right, v down) of camera-frame points (M, 3) m."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        z = p[:, 2]
        return np.stack([self.fx * p[:, 0] / z + self.cx, self.fy * p[:, 1] / z + self.cy], axis=1)

    def with_size(self, width: int, height: int) -> CameraIntrinsics:
        """Return the same intrinsics declared for another image size (no rescaling)."""
        return CameraIntrinsics(self.fx, self.fy, self.cx, self.cy, int(width), int(height))


@dataclass(frozen=True, eq=False)
class RgbdFrame:
    """One synchronised colour + depth pair.

    Attributes
    ----------
    index : int. Position of the pair in the recording (0-based, counting emitted pairs).
    stamp : float, seconds. Header stamp of the colour image (ROS time, usually Unix epoch).
    color : (H, W, 3) uint8, RGB.
    depth : (H, W) float32, metres along the optical axis (z), aligned to ``color``;
        NaN where the sensor gave no measurement.
    intrinsics : CameraIntrinsics of the colour camera.
    frame_id : str. The colour image's ``header.frame_id`` (an optical frame: x right, y down,
        z forward).
    """

    index: int
    stamp: float
    color: NDArray[np.uint8]
    depth: NDArray[np.float32]
    intrinsics: CameraIntrinsics
    frame_id: str

    def __post_init__(self) -> None:
        c, d = self.color, self.depth
        if c.ndim != 3 or c.shape[2] != 3 or c.dtype != np.uint8:
            msg = f"frame {self.index}: colour must be (H, W, 3) uint8, got {c.shape} {c.dtype}"
            raise InputError(msg)
        if d.ndim != 2 or d.dtype != np.float32:
            msg = f"frame {self.index}: depth must be (H, W) float32, got {d.shape} {d.dtype}"
            raise InputError(msg)
        if d.shape != c.shape[:2]:
            msg = (
                f"frame {self.index}: depth {d.shape[1]}x{d.shape[0]} is not aligned to colour "
                f"{c.shape[1]}x{c.shape[0]}"
            )
            raise InputError(msg)

    @property
    def height(self) -> int:
        """Image height, pixels."""
        return int(self.color.shape[0])

    @property
    def width(self) -> int:
        """Image width, pixels."""
        return int(self.color.shape[1])
