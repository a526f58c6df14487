"""One smooth colour per target position: normalised target coordinates → RGB (as the paper).

The same palette colours the ``--ply`` meshes, the rendered videos and ``tcmap render`` frames,
so a tracked point drawn in a colour maps to the target vertex drawn in that colour.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["HIDDEN_RGB", "position_palette", "target_palette"]

#: Grey (0–1 RGB) for the outline of tracked points flagged not visible in their frame.
HIDDEN_RGB = (0.55, 0.55, 0.55)


def position_palette(
    points: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64]
) -> NDArray[np.uint8]:
    """(n, 3) uint8: the colour of each position, its place in the box ``[lo, hi]``.

    Parameters
    ----------
    points : (n, 3) float, metres, any frame (the box's).
    lo, hi : (3,) float, metres: the box corners (a flat axis gives its mid colour).

    Each axis maps linearly to one channel, 40–255 (no black, so points stay visible on white);
    positions outside the box are clipped to its faces.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    lo = np.asarray(lo, dtype=np.float64)
    span = np.asarray(hi, dtype=np.float64) - lo
    rgb = np.where(span > 0, (p - lo) / np.where(span > 0, span, 1.0), 0.5)
    return (40 + 215 * np.clip(rgb, 0.0, 1.0)).astype(np.uint8)


def target_palette(y: NDArray[np.float64]) -> NDArray[np.uint8]:
    """(N, 3) uint8: a smooth colour per target vertex, its position in the target's bounding box.

    Parameters
    ----------
    y : (N, 3) float, metres: the target vertices Y.
    """
    y = np.asarray(y, dtype=np.float64).reshape(-1, 3)
    if not len(y):
        return np.zeros((0, 3), dtype=np.uint8)
    return position_palette(y, y.min(axis=0), y.max(axis=0))
