"""Per-frame checks of a mapping run that need no ground truth, each ending in one warning.

Each check gets one number per mapped frame from what the mapper already computed (no extra
pass over the data), keeps the values for ``summary.json`` and names the frames where the
number crosses its threshold. :func:`~tcmap_cli.pipeline.metrics.run_warnings` collects the
warning lines.
"""

from __future__ import annotations

from typing import Any

from tcmap_cli._log import listed

__all__ = ["HIDDEN_FRAMES", "HIGH_HIDDEN", "LARGE_SURFACE", "HiddenShareCheck", "SurfaceAreaCheck"]


class _FrameValues:
    """One quantity per mapped frame, and the frames above ``threshold``."""

    def __init__(self, threshold: float) -> None:
        self.threshold = threshold
        self.values: list[float] = []
        self.flagged: list[tuple[int, float]] = []  # (frame k, value)

    def add(self, k: int, value: float) -> None:
        """The value of mapped frame ``k`` (recording frame number)."""
        self.values.append(value)
        if value > self.threshold:
            self.flagged.append((k, value))

    def _summary(self) -> dict[str, Any]:
        return {
            "threshold": self.threshold,
            "max": round(max(self.values), 4) if self.values else None,
            "flagged_frames": [k for k, _ in self.flagged[:100]],
            "flagged_count": len(self.flagged),
            "per_frame": [round(v, 4) for v in self.values],
        }

    def _most(self) -> tuple[int, float]:
        return max(self.flagged, key=lambda u: u[1])


#: A retrieved surface larger than this share of the target's area is reported: the mesh holds
#: the visible side of the object only, so it is smaller than the whole object. Measured
#: (retrieved area / target area, largest over the frames; 640×480, default nodes) on the 54
#: correct runs (stress scenarios, every seed; held-out scenarios seeds 0–2; the built-in
#: ones; the sweep's scenes): sheets and hats 0.70–0.97 (the half-stride band the grid leaves
#: inside the silhouette costs a fully visible sheet 4–10 %), closed beams 0.26–0.44; a box of
#: the sheet's own colour touching it (merged into the mask, map error 0.076 √area against
#: ≈ 0.03) 1.04; another object mapped instead 1.08–3.6. Margin: 3 % below, 4 % above.
LARGE_SURFACE = 1.0


class SurfaceAreaCheck(_FrameValues):
    """Retrieved mesh area / target area per mapped frame (``summary.json`` ``surface_area``)."""

    def __init__(self) -> None:
        super().__init__(LARGE_SURFACE)

    def summary(self) -> dict[str, Any]:
        """Threshold, largest ratio, the frames above it (first 100) and every frame's ratio."""
        return self._summary()

    def warning(self) -> str:
        """One line for the user when some frames' surface is larger than the target, else ''."""
        if not self.flagged:
            return ""
        k, ratio = self._most()
        return (
            f"in {len(self.flagged)} mapped frame(s) ({listed([u[0] for u in self.flagged])}) "
            f"the retrieved surface is larger than the whole target ({ratio:.2f}× its area in "
            f"frame {k}), while it holds only the object's visible side (at most 0.97× on the "
            "test recordings): the mask likely holds something besides the object (a touching "
            "object of its colour) or the target lacks part of the object, and the maps are "
            "likely wrong (in those frames at least): check the mask with `tcmap info "
            "--preview`, and the target"
        )


#: A frame where more than this share of the tracked points is hidden (their material not on
#: the retrieved surface) is counted, and :data:`HIDDEN_FRAMES` such frames are reported: most
#: of those points' positions are then carried estimates. Measured (largest per-frame share;
#: 640×480): a sheet under a plate 0.29–0.35 (stress, seeds 0–7), a moving occluder 0.17–0.32,
#: a sheet half out of view 0.12, the other correct runs ≤ 0.09; above it a corner lifted and
#: folded back 0.51–0.53 (10–11 frames; drift at the last frame 0.08–0.12 √area), a fast bend
#: 0.42–0.48 (3–4 frames; 0.06–0.09), a sheet whose shaded side leaves the colour test 0.89
#: (13 frames) and the U-bent sheet 0.53–0.64 (10–11 frames; drift 0.04–0.08, map error
#: 0.033–0.038: the estimate held there). Margin: 0.05 above the plate.
HIGH_HIDDEN = 0.4

#: Frames above :data:`HIGH_HIDDEN` before the run says so (one frame is a passing occluder).
HIDDEN_FRAMES = 3


class HiddenShareCheck(_FrameValues):
    """Share of the tracked points hidden per mapped frame (``summary.json`` ``hidden_share``)."""

    def __init__(self) -> None:
        super().__init__(HIGH_HIDDEN)

    def summary(self) -> dict[str, Any]:
        """Threshold, largest share, the frames above it (first 100) and every frame's share."""
        return {**self._summary(), "min_frames": HIDDEN_FRAMES}

    def warning(self) -> str:
        """One line when :data:`HIDDEN_FRAMES` or more frames are above the threshold, else ''."""
        if len(self.flagged) < HIDDEN_FRAMES:
            return ""
        k, share = self._most()
        return (
            f"in {len(self.flagged)} mapped frame(s) ({listed([u[0] for u in self.flagged])}) "
            f"more than {100 * HIGH_HIDDEN:.0f} % of the tracked points were out of view (up to "
            f"{100 * share:.0f} %, frame {k}): their positions and maps there are estimates "
            "carried from the frames before, not measured (`visible` is False on those rows "
            "of maps.npz), and drift as the hidden part deforms: check those frames before "
            "relying on the hidden points"
        )
