"""Write a picture (RGB or RGBA array) the way every tcmap picture is written.

OpenCV encodes it in the format of the file's suffix; the output policy's atomic write renames
it into place with the umask permissions. Rendered frames and previews both use it.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import InputError
from tcmap_cli.io.output import atomic_path

__all__ = ["save_image"]


#: Suffixes written in their own format; any other name gets PNG bytes.
IMAGE_FORMATS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")


def save_image(path: str | os.PathLike[str], rgb: NDArray[np.uint8]) -> Path:
    """Write an RGB (H, W, 3) or RGBA (H, W, 4) uint8 image; the format from the suffix.

    PNG, JPEG (quality 95), BMP, TIFF or WebP by suffix, PNG for any other name. Written to a
    temporary name and renamed (an existing file is replaced: the caller decides, through the
    output policy, whether that is allowed).
    """
    import cv2

    path = Path(path)
    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] not in (3, 4) or img.dtype != np.uint8:
        msg = f"{path}: expected an (H, W, 3|4) uint8 image, got {img.shape} {img.dtype}"
        raise ValueError(msg)
    code = cv2.COLOR_RGBA2BGR if img.shape[2] == 4 else cv2.COLOR_RGB2BGR
    ext = path.suffix.lower() if path.suffix.lower() in IMAGE_FORMATS else ".png"
    params = [cv2.IMWRITE_JPEG_QUALITY, 95] if ext in (".jpg", ".jpeg") else []
    ok, buf = cv2.imencode(ext, cv2.cvtColor(img, code), params)
    if not ok:  # pragma: no cover - OpenCV encodes uint8 images in these formats
        msg = f"{path}: cannot encode the image as {ext}"
        raise InputError(msg)
    with atomic_path(path) as tmp:
        tmp.write_bytes(buf.tobytes())
    return path
