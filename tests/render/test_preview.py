"""The object-choice preview: candidates outlined and labelled, the chosen mask filled."""

from __future__ import annotations

import cv2
import numpy as np

from tcmap_cli.render.preview import OUTLINE_RGB, draw_candidates, write_preview


def test_outlines_labels_and_fill(tmp_path):
    img = np.full((120, 160, 3), 90, dtype=np.uint8)
    a = np.zeros((60, 80), dtype=bool)  # half-size masks are scaled to the image
    a[10:30, 10:30] = True
    b = np.zeros((60, 80), dtype=bool)
    b[35:55, 45:75] = True
    out = draw_candidates(img, [a, b], ["1 #ff0000", "2 #00ff00"], chosen=a)
    assert out.shape == img.shape and (img == 90).all()  # a new image
    # The chosen mask is filled red-ish inside, the other only outlined.
    assert out[40, 40, 0] >= 175 and out[40, 40, 1] < 60
    assert (out[90, 120] == 90).all()
    assert (out[70, 90:150] == OUTLINE_RGB[1]).all(axis=1).any()  # b's top edge, 2nd colour
    path = write_preview(tmp_path / "p.png", out)
    back = cv2.imread(str(path))[..., ::-1]
    np.testing.assert_array_equal(back, out)
    assert not [p for p in tmp_path.iterdir() if p.name != "p.png"]  # nothing half-written
