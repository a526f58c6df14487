"""Which colour candidate moved: the object choice's look at the frames after the first.

The manipulated object moves or deforms; a distractor beside it stands still. Colour and shape
alone cannot tell a grey cloth from the table under it, so a small coloured box beside a grey or
dark object used to win the choice (and the run ended with a "neither moved nor deformed"
warning). When the frames after the first are at hand (a recording, read a second time), the
choice looks at :data:`SAMPLES` of them spread over the whole recording (at least
:data:`SAMPLE_S` seconds apart) and measures, for a candidate colour, the share of its mask that
changed: pixels of its first-frame mask where the colour went (not hidden behind something
nearer) or the depth moved by more than the sensor's noise. The largest share over the sampled frames is the candidate's *motion*. Over the
whole recording, not its first seconds: robots often reach for the object before it moves, and
an arm that moves while the object waits must not win. The choice goes by motion only when its
best candidate never moves at all.

Measured on 30 random scenes (the sweep bench, 640×480, 20 frames of manipulation): every
manipulated object 0.12–0.99 at the last frame, the static distractors 0–0.015 (one box the
object's shadow and edge slid over, 0.13–0.15). After a sixth of a second the objects had moved
only 0.012–0.04: the samples must span real motion, hence seconds, not frames.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import RecordingError
from tcmap_cli.io.frames import RgbdFrame
from tcmap_cli.io.recording import Recording
from tcmap_cli.perception.segmentation import SegmentOptions, color_match, mask_from_match

__all__ = [
    "MOVING",
    "SAMPLES",
    "SAMPLE_S",
    "STILL",
    "LaterFrame",
    "later_frames",
    "later_stamps",
    "motion_share",
    "moving_color",
]

#: The frames after the choice's that the choice looks at: this many, evenly spread up to the
#: recording's end ...
SAMPLES = 12
#: ... but at least this many seconds apart (a short recording has fewer).
SAMPLE_S = 0.25
#: A chosen candidate whose motion stays under this stood still (distractors: ≤ 0.015 but one).
STILL = 0.05
#: Another candidate moved when its motion reaches this (manipulated objects: ≥ 0.12).
MOVING = 0.1


class LaterFrame:
    """A later frame as the choice compares it: its thumbnail and that thumbnail's Lab image.

    frame : RgbdFrame, the thumbnail (every s-th pixel, as the choice's frame).
    lab8 : (h, w, 3) uint8, OpenCV's Lab conversion of ``frame.color``.
    """

    __slots__ = ("frame", "lab8")

    def __init__(self, frame: RgbdFrame) -> None:
        self.frame = frame
        self.lab8: NDArray[np.uint8] = np.asarray(
            cv2.cvtColor(frame.color, cv2.COLOR_RGB2Lab), dtype=np.uint8
        )


def later_stamps(after: float, span: float) -> Callable[[float], bool]:
    """A predicate on colour stamps (s): True for the first stamp at or past each sample time.

    The sample times are ``after + step · j`` for j = 1, 2, … up to ``after + span``, with
    ``step = max(SAMPLE_S, span / SAMPLES)``; a recording reader decodes only the frames it
    accepts.
    """
    step = max(SAMPLE_S, span / SAMPLES)
    times = after + step * np.arange(1, int(span / step + 1e-9) + 1)
    state = {"next": 0}

    def wanted(stamp: float) -> bool:
        i = state["next"]
        if i >= len(times) or stamp < times[i]:
            return False
        state["next"] = int(np.searchsorted(times, stamp, side="right"))
        return True

    return wanted


def later_frames(recording: Recording, after: RgbdFrame) -> list[RgbdFrame]:
    """The frames of ``recording`` the choice on ``after`` looks at (:func:`later_stamps`).

    Read by a second reader of the file, so a reader already iterating is not disturbed; only
    the sampled frames are decoded. A read error ends the list (the run's own pass over the
    frames reports it).
    """
    out: list[RgbdFrame] = []
    try:
        with recording.reopened() as again:
            span = float(again.describe()["duration_s"])  # log time; stamps run alike
            frames = again.frames(wanted=later_stamps(after.stamp, span))
            size = (after.height, after.width)
            out.extend(f for f in frames if (f.height, f.width) == size)
    except RecordingError:  # the run's own pass over the frames meets it and says so
        return out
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
    colour test. A pixel of the first frame's mask changed when the later frame's colour no
    longer matches there, unless something nearer hides it (the moving object passing in front
    of a box beside it), or when its depth moved by more than 1 cm + 1 cm · z² (the noise
    bound the support planes use). Only the first mask's pixels count: the largest region of
    the colour can be another one in a later frame (a box's blue test also matching a black
    hat being lifted beside it), and what comes into view is not the candidate moving. 0 when
    the colour matches nothing. Stops at the first frame that reaches :data:`MOVING`.
    """
    m0 = mask_from_match(first, first_lab8, color_lab, opts)
    n0 = int(m0.sum())
    if n0 == 0:
        return 0.0
    d0 = first.depth
    tol = 0.01 + 0.01 * np.nan_to_num(d0) ** 2
    most = 0.0
    for lf in later:
        still = color_match(lf.lab8, color_lab, opts.lightness_weight, opts.tolerance)
        with np.errstate(invalid="ignore"):
            nearer, farther = lf.frame.depth < d0 - tol, lf.frame.depth > d0 + tol
        changed = m0 & np.where(still, nearer | farther, ~nearer)  # NaN depth: neither
        most = max(most, int(changed.sum()) / n0)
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
    tol = 0.01 + 0.01 * np.nan_to_num(d0) ** 2
    n, pixels = 0, None
    for lf in later:
        with np.errstate(invalid="ignore"):
            nearer = lf.frame.depth < d0 - tol
        if int(nearer.sum()) > n:
            n, pixels = int(nearer.sum()), lf.lab8[nearer]
    if n < n_min or pixels is None:
        return None
    med = np.median(pixels[:: max(1, n // 4000)], axis=0)  # ≤ ~4000 pixels suffice
    return float(med[0] * 100.0 / 255.0), float(med[1] - 128.0), float(med[2] - 128.0)
