"""How much of the object's mask a frame's mesh covers, and the frames where it is too little.

:func:`frame_coverage` is the one place a frame's coverage is computed
(:func:`~tcmap_cli.perception.meshing.mask_coverage` over every mask pixel); ``tcmap map`` /
``compare`` (perceiving a recording), ``tcmap ingest`` (which records it in ``frames.csv`` for
a later ``map`` of the folder) and ``tcmap control`` (each observation) all use it, and
:class:`CoverageCheck` turns the values into the summary's ``mask_coverage`` and the one
warning line a run ends with.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli._log import listed
from tcmap_cli.io.frames import RgbdFrame
from tcmap_cli.mesh import Mesh
from tcmap_cli.perception.meshing import mask_coverage

__all__ = ["LOW_COVERAGE", "CoverageCheck", "frame_coverage"]


def frame_coverage(mesh: Mesh, frame: RgbdFrame, mask: NDArray[np.bool_]) -> float:
    """Share of ``mask`` ((H, W) bool, the object's pixels) that ``mesh`` of ``frame`` covers."""
    return mask_coverage(mesh, frame.intrinsics, int(np.count_nonzero(mask)))


#: A frame whose mesh covers less than this share of the object's mask is reported: most of
#: the object has no depth or the mesh kept one piece of it, so a map of it rests on a part.
#: Measured (640×480, every frame): 0.76–0.93 on the stress scenarios, the built-in ones and a
#: beam seen end-on; a sheet seen at 15° elevation fell to 0.38 → 0.01 as it bent (the sensor
#: loses depth on surfaces that grazing), where its map error rose from 0.06 to 0.30.
LOW_COVERAGE = 0.5


class CoverageCheck:
    """The frames whose mesh covers less than :data:`LOW_COVERAGE` of the mask.

    ``map``/``compare`` add their mapped frames, ``ingest`` its meshed frames, ``control`` its
    observations; each ends its run with :meth:`warning` when some were low.
    """

    def __init__(
        self,
        unit: str = "mapped frame",
        consequence: str = "the maps of those frames rest on a part of the object and are "
        "likely wrong",
    ) -> None:
        #: What is counted ("mapped frame", "meshed frame", "observation") and what a low one
        #: means for the command's results, both as the warning says them.
        self.unit, self.consequence = unit, consequence
        self.low: list[tuple[int, float]] = []  # (k, coverage)
        self.least: float | None = None

    def add(self, k: int, coverage: float | None) -> None:
        """Count frame ``k``.

        ``coverage`` None: unknown (an ingest folder written before ingest recorded it, a
        control source without a camera).
        """
        if coverage is None:
            return
        self.least = coverage if self.least is None else min(self.least, coverage)
        if coverage < LOW_COVERAGE:
            self.low.append((k, coverage))

    def summary(self) -> dict[str, Any]:
        """The threshold, the smallest coverage seen and the low frames (first 100)."""
        return {
            "threshold": LOW_COVERAGE,
            "min": None if self.least is None else round(self.least, 3),
            "low_frames": [k for k, _ in self.low[:100]],
            "low_count": len(self.low),
        }

    def warning(self) -> str:
        """One line for the user when some frames are low, else ''."""
        if not self.low:
            return ""
        k, c = min(self.low, key=lambda u: u[1])
        return (
            f"in {len(self.low)} {self.unit}(s) ({listed([u[0] for u in self.low])}) the mesh "
            "covers less than "
            f"{100 * LOW_COVERAGE:.0f} % of the object's mask ({self.unit.split()[-1]} {k}: "
            f"{100 * c:.0f} %): no depth on much of the mask, or the mask holds separate "
            f"surfaces of which the mesh kept one, so {self.consequence}"
        )
