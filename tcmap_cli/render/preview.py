"""A first-frame preview of the object choice: candidates outlined and labelled, chosen filled.

Self-contained (OpenCV drawing only) so that other renderers can reuse :func:`draw_candidates`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = ["draw_candidates", "write_preview"]

#: Outline colours (RGB) of candidates 1, 2, … (distinct from most object colours).
OUTLINE_RGB = ((255, 255, 255), (0, 255, 255), (255, 255, 0), (255, 0, 255), (0, 255, 0),
               (255, 128, 0))  # fmt: skip


def draw_candidates(
    color: NDArray[np.uint8],
    masks: Sequence[NDArray[np.bool_]],
    labels: Sequence[str],
    chosen: NDArray[np.bool_] | None = None,
) -> NDArray[np.uint8]:
    """The image with each mask outlined and labelled, and ``chosen`` filled.

    Parameters
    ----------
    color : (H, W, 3) uint8 RGB, the frame.
    masks : (h, w) bool each, the candidates (any size with the image's aspect: resized).
    labels : one text per mask, drawn at the mask's top-left.
    chosen : (h, w) bool or None, the mask used, filled in semi-transparent red.

    Returns
    -------
    (H, W, 3) uint8 RGB, a new image.
    """
    h, w = color.shape[:2]
    out = color.copy()

    def full(m: NDArray[np.bool_]) -> NDArray[np.uint8]:
        m8 = m.view(np.uint8) if m.dtype == bool else m.astype(np.uint8)
        return np.asarray(cv2.resize(m8, (w, h), interpolation=cv2.INTER_NEAREST), dtype=np.uint8)

    if chosen is not None and chosen.any():
        fill = full(chosen).astype(bool)
        out[fill] = (0.45 * out[fill] + 0.55 * np.array([255, 0, 0])).astype(np.uint8)
    scale = max(0.4, w / 1000)
    for k, (m, text) in enumerate(zip(masks, labels, strict=True)):
        if not m.any():
            continue
        rgb = OUTLINE_RGB[k % len(OUTLINE_RGB)]
        contours, _ = cv2.findContours(full(m), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(out, contours, -1, rgb, 2)
        ys, xs = np.nonzero(full(m))
        x0, y0 = int(xs.min()), int(ys.min())
        org = (min(max(x0, 2), w - 10), min(max(y0 - 6, 14), h - 4))
        cv2.putText(out, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(out, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, rgb, 1, cv2.LINE_AA)
    return out


def write_preview(path: str | os.PathLike[str], image: NDArray[np.uint8]) -> Path:
    """Write an RGB image atomically (PNG, or the format of a .jpg/.tif/… suffix)."""
    from tcmap_cli.render.image import save_image

    return save_image(path, image)
