"""Colour tests fitted to the scene: a tighter tolerance, and candidates without chroma.

The default colour test (ΔE ≤ 30 with the L* difference weighted 0.2) is wide on purpose: on
a bending object shading moves lightness far more than hue. Two kinds of scene defeat it:

- **A dim scene or a dull table.** Under weak light a yellow cloth on a dark brown table is
  (L*, a*, b*) ≈ (30, −4, 32) on (14, 3, 9): 24 ΔE apart in the weighted distance, inside the
  tolerance, so the cloth's mask floods the table and is rightly refused as background.
- **An object without chroma** (white, black or grey cloth): it gives no saturated pixels,
  hence no candidate; and with L* weighted 0.2 a white cloth (84) and a dark table (22) are
  only 13 apart.

Both are separable in the distance to the object's colour: its own pixels form a mode near 0
and the table another mode further out. :func:`fitted_test` puts the tolerance in the empty
valley between the two (never above the one asked for); for colours without chroma the L*
difference counts in full (lightness is then the only cue). :func:`achromatic_colors` finds the
candidate colours among the pixels without chroma by the peaks of their L* histogram. The
choice (:mod:`tcmap_cli.perception.choice`) fits the test of every candidate whose plain mask
is background-like or not compact, and takes colours without chroma only when nothing is
object-like.
:func:`own_extent` tells where a table's own pixels end, so that an object close to its
colour can be looked for beyond them.

Hand-written: a 1-D valley search on a histogram of distances; no library does this choice.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ACHROMATIC_CANDIDATES",
    "achromatic_colors",
    "fitted_test",
    "lightness",
    "median_lab",
    "own_extent",
    "weighted_distance",
]

#: At most this many candidates are taken from the pixels without chroma.
ACHROMATIC_CANDIDATES = 3
#: L* units: the most a colour without chroma takes of the pixels around its peak.
ACHROMATIC_REMOVE = 12.0
#: A valley is empty enough when its density is at most this fraction of the lower of the two
#: modes beside it (the object's and the background's).
VALLEY_DEPTH = 0.15
#: The same for a colour without chroma: its distances are lightness differences, which the
#: sensor's noise and the shading blur into each other (a grey sheet 9–10 L* darker than its
#: grey table: a valley at 0.30 of the sheet's mode).
ACHROMATIC_VALLEY = 0.35
#: Where in the empty valley the tolerance goes, from the object's side (0) to the
#: background's (1).
FIT_AT = 0.75
#: A mode of the distance histogram counts when it reaches this fraction of the highest one.
SIGNIFICANT = 0.1
#: The tolerance is never fitted below this (ΔE): sensor noise alone spreads a colour by a few.
MIN_TOLERANCE = 6.0


def lightness(lab8: NDArray[np.uint8]) -> NDArray[np.float32]:
    """(N,) float32 L* (0..100) of ``lab8`` (N, 3) uint8 OpenCV Lab pixels."""
    return lab8[:, 0].astype(np.float32) * np.float32(100.0 / 255.0)


def median_lab(lab8: NDArray[np.uint8]) -> tuple[float, float, float]:
    """The median (L*, a*, b*) of ``lab8`` (N ≥ 1, 3) uint8 OpenCV Lab pixels.

    Taken over every k-th pixel so that about 4000 are used: they locate a median as well.
    """
    med = np.median(lab8[:: max(1, len(lab8) // 4000)], axis=0)
    return float(med[0] * 100.0 / 255.0), float(med[1] - 128.0), float(med[2] - 128.0)


def weighted_distance(
    lab8: NDArray[np.uint8], lab: tuple[float, float, float], lightness_weight: float
) -> NDArray[np.float32]:
    """(N,) float32 ΔE of ``lab8`` (N, 3) uint8 OpenCV Lab pixels to ``lab``, L* weighted.

    The distance of :func:`~tcmap_cli.perception.segmentation.color_match`, unthresholded.
    """
    px = lab8.astype(np.float32)
    d_l = lightness_weight * (px[:, 0] * np.float32(100.0 / 255.0) - np.float32(lab[0]))
    d_a = px[:, 1] - np.float32(128.0 + lab[1])
    d_b = px[:, 2] - np.float32(128.0 + lab[2])
    return np.sqrt(d_l * d_l + d_a * d_a + d_b * d_b)


def fitted_test(
    lab8: NDArray[np.uint8],
    lab: tuple[float, float, float],
    lightness_weight: float,
    tolerance: float,
    chroma_min: float,
    own: NDArray[np.bool_] | None = None,
) -> tuple[float, float] | None:
    """(tolerance, lightness weight) that separate ``lab``'s pixels from the next colour out.

    ``lab8`` (N, 3) uint8: the Lab pixels with valid depth. For a colour without chroma (below
    ``chroma_min``) the lightness weight is 1. The tolerance is the middle of the emptiest
    stretch of the distance histogram between the mode near ``lab`` and the largest mode
    beyond it, at most ``tolerance``. None when there is no such empty valley (the colours
    overlap: no test tells them apart) or it would not change the test. ``own`` (N,) bool:
    pixels known to hold the colour's own, among which its mode is looked for (a small object
    whose shading spreads its mode would otherwise count as noise beside a table's); None: all.
    """
    achromatic = bool(np.hypot(lab[1], lab[2]) < chroma_min)
    weight = 1.0 if achromatic else lightness_weight
    d = weighted_distance(lab8, lab, weight)
    top = 2.0 * tolerance  # look beyond the tolerance too, where the background's mode may be
    smooth = _smoothed_histogram(d, top)
    mine = smooth if own is None else _smoothed_histogram(d[own], top)
    near = _first_mode(mine[: int(tolerance) + 1])  # the object's own pixels
    if near is None:
        return None
    peak = float(smooth[near])
    below = np.flatnonzero(smooth[near:] < SIGNIFICANT * peak)
    if achromatic:  # or where it bottoms out, low enough, before the next colour's mode
        dip = _first_dip(smooth, near)
        if dip is not None and smooth[dip] <= ACHROMATIC_VALLEY * peak:
            ends = dip - near if not len(below) else min(dip - near, int(below[0]))
            below = np.array([ends])
    if not len(below):  # the object's mode runs into the next colour's: no gap
        return None
    end = near + int(below[0])  # where the object's mode has died down
    far = end + int(np.argmax(smooth[end:]))  # the background's mode
    if weight < 1.0:
        # With L* weighted down the object's shading stays inside its own mode, so a mode
        # before the background's is another colour: a grey arm or bar across a blue beam
        # (ΔE 26, the table 52) that the valley up to the table's mode would have taken in.
        first = _first_mode(smooth[end : far + 1], SIGNIFICANT * peak)
        if first is not None:
            far = end + first
    if smooth[far] < SIGNIFICANT * peak:  # nothing else within twice the tolerance
        return None if weight == lightness_weight else (tolerance, weight)
    valley = smooth[near:far]
    floor = float(valley.min())
    if floor > (ACHROMATIC_VALLEY if achromatic else VALLEY_DEPTH) * min(peak, float(smooth[far])):
        return None
    flat = np.flatnonzero(valley <= floor + 0.05 * (float(smooth[far]) - floor))
    lo = near
    fitted = float(lo + flat[0] + FIT_AT * (flat[-1] - flat[0]) + 0.5)
    fitted = min(max(fitted, MIN_TOLERANCE), tolerance)
    if fitted >= tolerance and weight == lightness_weight:
        return None
    return fitted, weight


def _first_dip(smooth: NDArray[np.float32], start: int) -> int | None:
    """Index of the first local minimum after ``start`` that the histogram rises from again."""
    for i in range(start + 1, len(smooth) - 1):
        if smooth[i] <= smooth[i - 1] and smooth[i] < smooth[i + 1]:
            return i
    return None


def _smoothed_histogram(d: NDArray[np.float32], top: float) -> NDArray[np.float32]:
    """Counts of ``d`` in unit bins below ``top`` (the last bin holds everything beyond), smoothed."""
    hist = np.bincount(np.minimum(d, top).astype(np.int64), minlength=int(top) + 1)[: int(top)]
    return np.asarray(
        cv2.GaussianBlur(hist.astype(np.float32).reshape(1, -1), (7, 1), 1.5).ravel(),
        dtype=np.float32,
    )


def own_extent(d: NDArray[np.float32], tolerance: float) -> float | None:
    """ΔE at which the mode of a colour's own pixels has died down, or None without one.

    ``d`` (N,) float32: the pixels' distances to the colour (:func:`weighted_distance`). The
    first mode of their histogram (within ``tolerance``) ends where its smoothed density falls
    under :data:`SIGNIFICANT` of its peak. Unlike :func:`fitted_test` nothing is asked of what
    lies beyond: seen from a table's colour, an object close to it is a mode a twentieth of the
    table's.
    """
    smooth = _smoothed_histogram(d, tolerance + 1)
    near = _first_mode(smooth)
    if near is None:
        return None
    below = np.flatnonzero(smooth[near:] < SIGNIFICANT * float(smooth[near]))
    return None if not len(below) else float(near + int(below[0]))


def _first_mode(smooth: NDArray[np.float32], floor: float | None = None) -> int | None:
    """Index of the first local maximum of at least :data:`SIGNIFICANT` × the highest one.

    ``floor``: the height a maximum needs instead (None: that fraction of the highest).

    The object's pixels lie nearest to its colour (a candidate's colour is their median; a
    colour given with ``--color`` is within the tolerance of them), so their mode comes first
    even where the background's pixels outnumber them.
    """
    if not len(smooth) or float(smooth.max()) <= 0:
        return None
    if floor is None:
        floor = SIGNIFICANT * float(smooth.max())
    for i in range(len(smooth)):
        left = smooth[i - 1] if i else -1.0
        right = smooth[i + 1] if i + 1 < len(smooth) else -1.0
        if smooth[i] >= floor and smooth[i] >= left and smooth[i] >= right:
            return i
    return None


def achromatic_colors(
    lab8: NDArray[np.uint8], chroma_min: float, n_min: int
) -> list[tuple[float, float, float]]:
    """Candidate colours (L*, a*, b*) among pixels without chroma: peaks of their L* histogram.

    ``lab8`` (N, 3) uint8 OpenCV Lab pixels with valid depth. Repeatedly the highest peak of
    the L* histogram (2-unit bins) of the pixels left gives a colour (their median Lab within
    ±6 L* of it), up to :data:`ACHROMATIC_CANDIDATES`; a peak needs ``n_min`` pixels and, after
    the first, must be a mode of the histogram of all of them (not the edge of a mode already
    taken). The pixels of a colour's own mode are then removed: within its :func:`own_extent`
    in L* (at least 6, at most :data:`ACHROMATIC_REMOVE`). A fixed ±12 removed, with a grey
    table's pixels, a darker grey sheet 9–10 L* from it: the sheet never became a candidate.
    """
    a = lab8[:, 1].astype(np.float32) - 128.0
    b = lab8[:, 2].astype(np.float32) - 128.0
    pix = lab8[np.hypot(a, b) < chroma_min]
    light = lightness(pix)
    bins = (light / 2).astype(np.int64)
    whole = _lightness_histogram(bins)
    left = np.ones(len(pix), dtype=bool)
    colors: list[tuple[float, float, float]] = []
    while len(colors) < ACHROMATIC_CANDIDATES and int(left.sum()) >= n_min:
        top = int(np.argmax(_lightness_histogram(bins[left])))
        peak = 2.0 * top + 1.0
        off = np.abs(light - peak)
        near = left & (off <= 6.0)
        if int(near.sum()) < n_min:
            break
        if colors and whole[top] < whole[max(top - 1, 0) : top + 2].max():
            left &= ~near  # the tail of a mode already taken, not a colour of its own
            continue
        colors.append(median_lab(pix[near]))
        extent = own_extent(off[left], ACHROMATIC_REMOVE) or ACHROMATIC_REMOVE
        left &= off > min(max(extent, 6.0), ACHROMATIC_REMOVE)
    return colors


def _lightness_histogram(bins: NDArray[np.int64]) -> NDArray[np.float32]:
    """The smoothed counts of 2-unit L* bins (51 of them)."""
    hist = np.bincount(bins, minlength=51).astype(np.float32)
    return np.asarray(cv2.GaussianBlur(hist.reshape(1, -1), (5, 1), 1.0).ravel(), np.float32)
