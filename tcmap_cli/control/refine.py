"""A bounded extrinsic correction of the matched target positions, for the control loop.

Near the target the spectral map's bias is the floor of the loop: with the simulated object
placed exactly at its target the mapper's ‖e‖ stays at 13–56 % of the initial ‖e‖ (its
matches Y[π] slide along the surface by about a centimetre), and the loop follows that bias.
There the current and target shapes are close, so the nearest point of the target surface to a
tracked point is a good match. :class:`MatchRefiner` moves each matched position towards the
closest point of the target surface to its tracked point, by at most ``radius_m``:

    y'_m = y_m + min(1, r / ‖z_m − y_m‖) (z_m − y_m),   z_m = closest point of Y to x_m

Far from the target the correction changes each error row by at most r (the spectral match
still decides the direction); once x_m is within about r of its true match, the row becomes
its distance to the target surface and the map's sliding bias is gone.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import ControlError
from tcmap_cli.mapping.surface import project_to_surface
from tcmap_cli.mesh import Mesh

__all__ = ["MatchRefiner"]


class MatchRefiner:
    """Bounded closest-point correction of Y[π] (see the module docstring).

    Parameters
    ----------
    target : the mapper's target mesh (metres, camera optical frame).
    radius : the largest correction, as a fraction of √(target area).
    """

    def __init__(self, target: Mesh, radius: float) -> None:
        if not radius > 0:
            msg = f"the match correction radius must be > 0, got {radius}"
            raise ControlError(msg)
        self.target = target
        self.radius_m = float(radius * np.sqrt(target.area))

    def closest(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """(M, 3) float64 m: the closest point of the target surface to each of ``points``.

        The mapper's own projection (searched on the faces around the 3 nearest vertices; the
        target's KD-tree and face terms are built once and kept with the mesh).
        """
        return project_to_surface(self.target, points, n_vertices=3).points

    def __call__(
        self, points: NDArray[np.float64], error: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """The corrected error ``vec(X − Y')`` (3M,) for tracked points (M, 3) and e (3M,)."""
        x = np.asarray(points, dtype=np.float64)
        y = x - np.asarray(error, dtype=np.float64).reshape(x.shape)
        d = self.closest(x) - y
        n = np.linalg.norm(d, axis=1, keepdims=True)
        scale = np.minimum(1.0, self.radius_m / np.maximum(n, 1e-12))
        return np.asarray((x - (y + scale * d)).reshape(-1), dtype=np.float64)
