"""Small raster helpers shared by the renderers and previews: save an image, outline a mask.

They work on plain arrays (RGB (H, W, 3) uint8, masks (H, W) bool) with OpenCV, so a preview of
a recording frame (``tcmap info --preview``) and a rendered map frame are written the same way.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import InputError
from tcmap_cli.io.output import atomic_path

__all__ = ["draw_mask", "save_image"]


def save_image(path: str | os.PathLike[str], rgb: NDArray[np.uint8]) -> Path:
    """Write an RGB (H, W, 3) or RGBA (H, W, 4) uint8 image; the format from the suffix.

    Written to a temporary name and renamed (an existing file is replaced: the caller decides
    whether that is allowed). PNG, JPEG (quality 95) and the other formats OpenCV writes.
    """
    import cv2

    path = Path(path)
    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] not in (3, 4) or img.dtype != np.uint8:
        msg = f"{path}: expected an (H, W, 3|4) uint8 image, got {img.shape} {img.dtype}"
        raise ValueError(msg)
    code = cv2.COLOR_RGBA2BGR if img.shape[2] == 4 else cv2.COLOR_RGB2BGR
    params = [cv2.IMWRITE_JPEG_QUALITY, 95] if path.suffix.lower() in (".jpg", ".jpeg") else []
    with atomic_path(path) as tmp:
        try:
            ok = cv2.imwrite(str(tmp), cv2.cvtColor(img, code), params)
        except cv2.error:
            ok = False
        if not ok:
            msg = f"{path}: cannot write an image with suffix {path.suffix!r}"
            raise InputError(msg)
    return path


def draw_mask(
    rgb: NDArray[np.uint8],
    mask: NDArray[np.bool_],
    color: tuple[int, int, int],
    *,
    fill: float = 0.0,
    thickness: int = 2,
    label: str = "",
) -> NDArray[np.uint8]:
    """A copy of ``rgb`` with ``mask`` outlined in ``color`` (RGB 0–255), optionally filled.

    Parameters
    ----------
    rgb : (H, W, 3) uint8 image.
    mask : (H, W) bool, the region.
    color : outline (and fill) colour.
    fill : opacity of the fill, 0 (outline only) to 1.
    thickness : outline width, pixels.
    label : text written at the region's top-left corner (nothing when empty).
    """
    import cv2

    out = np.array(rgb, dtype=np.uint8, copy=True)
    m = np.asarray(mask, dtype=bool)
    if m.shape != out.shape[:2]:
        msg = f"mask {m.shape} does not match the image {out.shape[:2]}"
        raise ValueError(msg)
    if fill > 0 and m.any():
        col = np.asarray(color, dtype=np.float64)
        out[m] = np.round((1 - fill) * out[m] + fill * col).astype(np.uint8)
    contours, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(out, contours, -1, tuple(int(c) for c in color), thickness, cv2.LINE_AA)
    if label and m.any():
        rows, cols = np.nonzero(m)
        org = (int(cols.min()), max(int(rows.min()) - 6, 12))
        cv2.putText(out, label, org, cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 3, cv2.LINE_AA)
        cv2.putText(out, label, org, cv2.FONT_HERSHEY_SIMPLEX, 0.5, tuple(int(c) for c in color),
                    1, cv2.LINE_AA)  # fmt: skip
    return out
