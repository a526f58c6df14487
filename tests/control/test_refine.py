"""The bounded closest-point correction of the matched target positions."""

import numpy as np
import pytest

from tcmap_cli.control.refine import MatchRefiner
from tcmap_cli.errors import ControlError
from tcmap_cli.mesh import Mesh


def _plane(n=21, size=0.2):
    g = np.linspace(-size / 2, size / 2, n)
    x, y = np.meshgrid(g, g)
    v = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    i = np.arange(n * n).reshape(n, n)
    a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel()
    return Mesh(v, np.r_[np.column_stack([a, b, d]), np.column_stack([a, d, c])])


def test_a_small_slide_is_removed_a_large_one_bounded():
    target = _plane()
    ref = MatchRefiner(target, 0.05)  # 0.05 × √(0.04 m²) = 1 cm
    assert ref.radius_m == pytest.approx(0.01)
    x = np.array([[0.0, 0.0, 0.003], [0.02, 0.0, 0.0]])  # tracked points
    y = np.array([[0.005, 0.0, 0.0], [-0.03, 0.0, 0.0]])  # their (biased) matches
    e = ref(x, (x - y).ravel()).reshape(-1, 3)
    # 5 mm slide: fully removed, only the distance to the surface is left
    np.testing.assert_allclose(e[0], [0.0, 0.0, 0.003], atol=1e-6)
    # 5 cm apart on the surface: the match moves 1 cm towards the closest point, no more
    np.testing.assert_allclose(e[1], [0.04, 0.0, 0.0], atol=1e-6)


def test_radius_must_be_positive():
    with pytest.raises(ControlError, match="radius"):
        MatchRefiner(_plane(), 0.0)
