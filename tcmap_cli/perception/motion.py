"""Which colour candidate moved: the object choice's look at the frames after the first.

The manipulated object moves or deforms; a distractor beside it stands still. Colour and shape
alone cannot tell a grey cloth from the table under it, so a small coloured box beside a grey or
dark object used to win the choice (and the run ended with a "neither moved nor deformed"
warning). When the frames after the first are at hand (a recording, read a second time), the
choice looks at :data:`SAMPLES` of them spread over the whole recording (at least
:data:`SAMPLE_S` seconds apart) and measures, for a candidate colour, the share of its mask that
changed: pixels its mask lost (not hidden behind something nearer) or gained near where it
was, and pixels inside it whose depth moved by more than the sensor's noise. The largest share
over the sampled frames is the candidate's *motion*. Over the whole recording, not its first
seconds: robots often reach for the object before it moves, and an arm that moves while the
object waits must not win. The choice goes by motion only when its best candidate never moves
at all.

Measured on the first frames of 165 random scenes (the sweep bench: plain, occluders, close,
stretch and grey objects; 640×480, 20 frames of fast manipulation, so two samples, 0.25 and
0.5 s in): the 177 candidates that were the manipulated object 0.057–1.5 (7 under 0.1), the
105 coloured static distractors 0–0.029 but two at 0.071 and 0.08 (a box beside a sheet of a
close colour), the carried bars 0.13–1.5. After a sixth of a second the objects had moved much
less: the samples must span real motion, hence seconds, not frames.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import RecordingError
from tcmap_cli.io.frames import RgbdFrame
from tcmap_cli.io.recording import Recording
from tcmap_cli.perception.adapt import median_lab
from tcmap_cli.perception.planes import depth_noise
from tcmap_cli.perception.segmentation import (
    SegmentOptions,
    largest_component,
    mask_from_match,
    opened_match,
)

__all__ = [
    "MOVING",
    "SAMPLES",
    "SAMPLE_S",
    "STILL",
    "LaterFrame",
    "later_frames",
    "motion_share",
    "moving_color",
    "sample_times",
]

#: The frames after the choice's that the choice looks at: this many, evenly spread up to the
#: recording's end ...
SAMPLES = 12
#: ... but at least this many seconds apart (a short recording has fewer).
SAMPLE_S = 0.25
#: A chosen candidate whose motion stays under this stood still (static distractors: ≤ 0.029
#: but two; manipulated objects ≥ 0.057).
STILL = 0.03
#: Another candidate moved when its motion reaches this (manipulated objects: 170 of 177).
MOVING = 0.1
#: A later mask is looked for within this fraction of √(first mask's pixels) around the first.
NEAR = 0.5


@dataclass(frozen=True)
class LaterFrame:
    """A later frame as the choice compares it: its thumbnail and that thumbnail's Lab image.

    Attributes
    ----------
    frame : RgbdFrame, the thumbnail (every s-th pixel, as the choice's frame).
    lab8 : (h, w, 3) uint8, OpenCV's Lab conversion of ``frame.color``.
    """

    frame: RgbdFrame
    lab8: NDArray[np.uint8] = field(repr=False)

    @classmethod
    def of(cls, frame: RgbdFrame) -> LaterFrame:
        """``frame`` with its Lab image."""
        lab8 = np.asarray(cv2.cvtColor(frame.color, cv2.COLOR_RGB2Lab), dtype=np.uint8)
        return cls(frame, lab8)


def sample_times(start: int, end: int) -> list[int]:
    """Log times (ns) of the later frames: ``start + step · j`` up to ``end``, j ≥ 1.

    ``step = max(SAMPLE_S, (end − start) / SAMPLES)`` seconds.
    """
    step = max(int(SAMPLE_S * 1e9), (end - start) // SAMPLES)
    return list(range(start + step, end + 1, step))[:SAMPLES]


def later_frames(recording: Recording, after: RgbdFrame) -> list[RgbdFrame]:
    """The frames of ``recording`` the choice on ``after`` looks at (:func:`sample_times`).

    Read by a second reader of the file, so a reader already iterating is not disturbed: at
    each sample time the first frame logged within :data:`SAMPLE_S` after it (an indexed MCAP
    seeks there and decodes nothing else). A read error ends the list (the run's own pass over
    the frames reports it).
    """
    out: list[RgbdFrame] = []
    size = after.color.shape[:2]
    window = int(SAMPLE_S * 1e9)
    with contextlib.suppress(RecordingError), recording.reopened() as again:
        for t in sample_times(*again.log_span):
            frames = again.frames(between=(t, t + window))
            frame = next(frames, None)
            frames.close()
            if frame is not None and frame.stamp > after.stamp and frame.color.shape[:2] == size:
                out.append(frame)
    return out


def motion_share(
    first: RgbdFrame,
    first_lab8: NDArray[np.uint8],
    later: Sequence[LaterFrame],
    color_lab: tuple[float, float, float],
    opts: SegmentOptions,
) -> float:
    """The largest share of the colour's mask on ``first`` that changed in a later frame.

    ``first`` and every later frame are thumbnails of one size; ``opts`` is the candidate's
    colour test. Changed, as a share of the first mask's pixels:

    - pixels the mask lost, unless something nearer hides them (the moving object passing in
      front of a box beside it), or gained, unless they were hidden behind something nearer
      before; neither within a pixel of its edge, where a colour test close to the table's
      flickers with the sensor's noise;
    - pixels inside it (one pixel in from its edge, where depth is noisy) whose depth moved by
      more than 1 cm + 1 cm · z² (the noise bound the support planes use).

    The later mask is the largest region of the colour's match near the first mask (within
    :data:`NEAR` of its size), not the colour's largest region anywhere: that can be another
    one in a later frame (a box's blue test also matching a black hat being lifted beside it).
    0 when the colour matches nothing. Stops at the first frame that reaches :data:`MOVING`.
    """
    m0 = mask_from_match(first, first_lab8, color_lab, opts)
    n0 = int(m0.sum())
    if n0 == 0:
        return 0.0
    m0u = m0.view(np.uint8)
    grow = max(3, int(NEAR * np.sqrt(n0)))
    near = cv2.dilate(m0u, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (grow, grow))) > 0
    square = np.ones((3, 3), np.uint8)
    inner = cv2.erode(m0u, square) > 0
    edge = (cv2.dilate(m0u, square) > 0) & ~inner  # where the colour test flickers with noise
    d0 = first.depth
    tol = depth_noise(np.nan_to_num(d0))
    most = 0.0
    for lf in later:
        m1 = largest_component(
            opened_match(lf.lab8, lf.frame.depth, color_lab, opts) & near.view(np.uint8)
        )
        with np.errstate(invalid="ignore"):
            nearer, farther = lf.frame.depth < d0 - tol, lf.frame.depth > d0 + tol
        lost = m0 & ~m1 & ~nearer & ~edge
        gained = m1 & ~m0 & ~farther & ~edge
        moved = inner & m1 & (nearer | farther)  # NaN depth on either side: neither
        most = max(most, int(lost.sum() + gained.sum() + moved.sum()) / n0)
        if most >= MOVING:
            break
    return most


def moving_color(
    first: RgbdFrame, later: Sequence[LaterFrame], n_min: int
) -> tuple[float, float, float] | None:
    """The colour (L*, a*, b*) of the surface that came nearer, or None (under ``n_min`` pixels).

    Of the later frames, the one with the most pixels whose depth fell by more than the noise
    bound since ``first``: what came in front there is what moved (the object lifted, or an
    arm). The median Lab of those pixels in that frame. For an object whose colour no
    candidate holds: a brown cloth on dark green felt is too grey to be peeled by chroma and
    too close in lightness to the felt to be a colour without chroma of its own.
    """
    d0 = first.depth
    tol = depth_noise(np.nan_to_num(d0))
    n, pixels = 0, None
    for lf in later:
        with np.errstate(invalid="ignore"):
            nearer = lf.frame.depth < d0 - tol
        if int(nearer.sum()) > n:
            n, pixels = int(nearer.sum()), lf.lab8[nearer]
    if n < n_min or pixels is None:
        return None
    return median_lab(pixels)
