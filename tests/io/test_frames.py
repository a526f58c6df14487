"""The frame value types validate their arrays."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tcmap_cli.errors import InputError
from tcmap_cli.io import CameraIntrinsics
from tests.io.scene import make_frame


def test_intrinsics_matrix_and_validation():
    k = CameraIntrinsics(500.0, 510.0, 320.0, 240.0, 640, 480)
    np.testing.assert_array_equal(k.matrix, [[500, 0, 320], [0, 510, 240], [0, 0, 1]])
    assert k.with_size(320, 240).width == 320
    with pytest.raises(InputError, match="invalid intrinsics fx=0"):
        CameraIntrinsics(0.0, 510.0, 320.0, 240.0, 640, 480)
    with pytest.raises(InputError, match="invalid image size 0x480"):
        CameraIntrinsics(500.0, 510.0, 320.0, 240.0, 0, 480)


def test_frame_validation():
    f = make_frame(0, 32, 24)
    assert (f.width, f.height) == (32, 24)
    with pytest.raises(InputError, match="depth 16x24 is not aligned to colour 32x24"):
        replace(f, depth=f.depth[:, :16])
    with pytest.raises(InputError, match=r"colour must be \(H, W, 3\) uint8"):
        replace(f, color=f.color.astype(np.float32))
    with pytest.raises(InputError, match=r"depth must be \(H, W\) float32"):
        replace(f, depth=f.depth.astype(np.float64))
