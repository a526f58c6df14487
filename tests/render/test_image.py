"""save_image: one way to write every picture (frames, previews)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from tcmap_cli.render import save_image
from tcmap_cli.render.preview import write_preview


def _img():
    rgb = np.zeros((20, 30, 3), dtype=np.uint8)
    rgb[:, :10] = (255, 0, 0)
    rgb[:, 10:20] = (0, 255, 0)
    rgb[:, 20:] = (0, 0, 255)
    return rgb


@pytest.mark.parametrize(("name", "magic"), [("a.png", b"\x89PNG"), ("a.jpg", b"\xff\xd8"),
                                             ("a", b"\x89PNG"), ("a.preview", b"\x89PNG")])  # fmt: skip
def test_format_from_suffix_else_png(tmp_path, name, magic):
    path = save_image(tmp_path / name, _img())
    assert path.read_bytes().startswith(magic)
    back = cv2.cvtColor(cv2.imread(str(path), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    if name.endswith(".jpg"):  # lossy: compare the middle of each colour band
        np.testing.assert_allclose(back[10, [5, 15, 25]], _img()[10, [5, 15, 25]], atol=12)
    else:
        np.testing.assert_array_equal(back, _img())
    assert [p.name for p in tmp_path.iterdir()] == [name]  # no temporary left


def test_rgba_and_previews_share_the_writer(tmp_path):
    rgba = np.dstack([_img(), np.full((20, 30), 255, np.uint8)])
    a = cv2.imread(str(save_image(tmp_path / "a.png", rgba)))
    b = cv2.imread(str(write_preview(tmp_path / "b.png", _img())))
    np.testing.assert_array_equal(a, b)


def test_bad_arrays(tmp_path):
    with pytest.raises(ValueError, match=r"a.png: expected an \(H, W, 3\|4\) uint8 image"):
        save_image(tmp_path / "a.png", np.zeros((4, 4), dtype=np.uint8))
    with pytest.raises(ValueError, match="uint8 image, got"):
        save_image(tmp_path / "a.png", np.zeros((4, 4, 3), dtype=np.float64))
    assert not list(tmp_path.iterdir())
