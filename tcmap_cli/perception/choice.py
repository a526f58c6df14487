"""Which coloured region is the manipulated object: candidates, scores and a background check.

A recording tcmap has never seen often shows a saturated support surface (green felt, wood, a
carpet) over most of the image, static objects of other colours, and a shaded object anywhere in
the image. The choice is made once, on the first frame, in four steps:

1. **Depth first.** Pixels without depth (or outside ``depth_range``) never count; a frame
   without any valid depth is a depth problem and reported as one.
2. **Dominant planes.** Up to two planes are fitted by RANSAC (open3d ``segment_plane``) to the
   back-projected depth, each kept if it holds at least 15 % of the points and looks like a
   support surface or a wall (over half of the valid-depth pixels, or three image borders
   touched: a flat object is a plane too, but a small inner one). A pixel is on a
   plane when it lies within ``1 cm + 1 cm · z²`` of it (the sensor's noise grows with z²).
3. **Colour candidates.** Saturated pixels (chroma ≥ ``min_chroma``) are peeled greedily: the
   chroma-weighted a*b* histogram's highest peak gives a colour (the median L*a*b* of the pixels
   near the peak), the pixels that colour segments are removed, and so on up to
   :data:`MAX_CANDIDATES`. Each candidate's mask is the one :func:`segment` would give.
4. **Scores.** Each mask is described by its share of the valid-depth pixels, the image borders
   it touches, the fraction of its pixels on a dominant plane, the fraction of that plane it
   covers and its solidity (area / convex-hull area). It is **background-like** when it covers
   more than half of the valid-depth pixels, touches three or more borders, or lies on a
   dominant plane (≥ 80 % of its pixels on it while covering ≥ 50 % of the plane or running out
   of the image along a border for more than √area; an object lying flat on a grey table
   covers a small part of that plane and at most grazes the image edge). Among the others, a candidate is **object-like** when it is compact:
   0.4–50 % of the valid-depth pixels, at most two borders touched, solidity ≥ 0.65. The largest
   ``pixels × solidity × (1 − share)`` wins, halved for a mask that runs across the image (two
   opposite borders: a bar or an arm crossing the view). Lying on the table does not count against a
   candidate: a cloth lying flat is the usual object, and a smaller box standing beside it
   must not win (it did while the on-plane fraction halved the score). When another
   object-like candidate scores at least :data:`DOUBT_RATIO` of the winner's, the choice is
   kept but :attr:`ObjectChoice.doubt` says which one (size alone told them apart). The same
   when the chosen colour matches two separate regions, the second at least that fraction of
   the first (a box of the object's colour; the mask is the larger region).

Where a candidate's plain mask is background-like (a dim scene, an object whose test floods a
dull table), its colour test is fitted to the scene (:mod:`tcmap_cli.perception.adapt`), and
colours close to a background's (inside its plain test, beyond its own pixels) are peeled
again and fitted; where nothing is object-like even then, colours without chroma are tried. The same
check runs on a colour given with ``--color`` (fitted too before it is refused, and refused when
it matches no pixel), so a wrong choice never passes silently. With later frames of a
recording at hand, an automatic choice that never moves in them gives way to a candidate that
does, colours without chroma included (:mod:`tcmap_cli.perception.motion`), and says so.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import cv2
import numpy as np
from numpy.typing import NDArray

from tcmap_cli.io.frames import CameraIntrinsics, RgbdFrame
from tcmap_cli.perception.adapt import (
    achromatic_colors,
    fitted_test,
    lightness,
    median_lab,
    own_extent,
    weighted_distance,
)
from tcmap_cli.perception.motion import MOVING, STILL, LaterFrame, motion_share, moving_color
from tcmap_cli.perception.planes import SupportPlanes, border_runs, support_planes, valid_depth
from tcmap_cli.perception.segmentation import (
    SegmentOptions,
    color_match,
    lab_to_hex,
    mask_from_match,
    region_sizes,
)

__all__ = [
    "DOUBT_RATIO",
    "MAX_CANDIDATES",
    "Candidate",
    "ObjectChoice",
    "choose_object",
    "valid_depth",
]

#: At most this many colour candidates are listed and scored.
MAX_CANDIDATES = 6
#: Fraction of the valid-depth pixels a candidate needs to be object-like.
MIN_OBJECT_SHARE = 0.004
#: An object-like candidate's area / convex-hull area is at least this.
MIN_SOLIDITY = 0.65
#: An object-like candidate covers at most this fraction of the valid-depth pixels: up to where a
#: mask is background by its share alone. A sheet 32 cm from the camera covers 40–41 % of it
#: (0.4 once refused it and chose a box beside it).
MAX_OBJECT_SHARE = 0.5
#: The score of a mask that runs across the image (touching two opposite borders) is scaled by
#: this: a bar, an arm or a cable crossing the view, or an object seen only as a band. A bar
#: held over a sheet, across a close camera's view, outscored the sheet it cut in two (13.7
#: against 12.0 % of the pixels).
CROSSING_WEIGHT = 0.5
#: At most this many colours are peeled from inside one background-like candidate's test.
NESTED_COLORS = 2
#: L* units: a colour without chroma's own pixels, where its fitted test looks for its mode
#: (the ±6 around its peak that its colour is the median of).
ACHROMATIC_OWN = 6.0
#: A runner-up scoring at least this fraction of the chosen candidate's score is named as a
#: doubt (:attr:`ObjectChoice.doubt`): the two differ by size only. The test scenes' distractors
#: score 15–24 % of their objects; a box larger than a flat sheet beside it, 82 %.
DOUBT_RATIO = 0.5
#: A second region of the chosen colour behind an occluder, at least this fraction of the first,
#: is said: a bar over a hat cut off 28–34 % of it, and the larger piece mapped 0.07–0.08 √area
#: off with nothing said.
CUT_RATIO = 0.2


@dataclass(frozen=True)
class Candidate:
    """One colour candidate for the object, described on the frame it was found on.

    Attributes
    ----------
    color_lab : (L*, a*, b*) floats, L* in 0..100.
    color_hex : str, ``#rrggbb`` (sRGB).
    pixels : int, pixels of the mask :func:`segment` gives for this colour.
    share : float, ``pixels`` / valid-depth pixels.
    borders : int, image borders (0–4) the mask touches.
    on_plane : float, fraction of the mask's pixels on a dominant plane (where that would make
        it background: on the plane refitted to the pixels around the mask).
    plane_cover : float, largest fraction of a dominant plane's pixels the mask covers.
    solidity : float, mask area / area of its convex hull (1 = convex).
    score : float, object-likeness (0 when background-like or too small).
    background : tuple of str, why the mask looks like background (empty: it does not).
    tolerance, lightness_weight : float or None, the colour test this mask was made with when
        it was fitted to the scene (:mod:`tcmap_cli.perception.adapt`); None: the options'.
    mask : (h, w) bool or None, the mask on the frame the choice looked at (every
        ``stride``-th pixel, see :func:`choose_object`), for previews.
    motion : float or None, the largest share of the mask that changed in the frames after
        the choice's (:mod:`tcmap_cli.perception.motion`); None: not looked at.
    """

    color_lab: tuple[float, float, float]
    color_hex: str
    pixels: int
    share: float
    borders: int
    on_plane: float
    plane_cover: float
    solidity: float
    score: float
    background: tuple[str, ...]
    tolerance: float | None = None
    lightness_weight: float | None = None
    mask: NDArray[np.bool_] | None = field(default=None, repr=False, compare=False)
    motion: float | None = None

    @property
    def object_like(self) -> bool:
        """True when the candidate may be the manipulated object (its score is positive)."""
        return self.score > 0

    def segment_options(self, opts: SegmentOptions) -> SegmentOptions:
        """``opts`` with this candidate's colour and colour test (fitted, else the options')."""
        if self.tolerance is None or self.lightness_weight is None:
            return replace(opts, color_lab=self.color_lab)
        return replace(
            opts,
            color_lab=self.color_lab,
            tolerance=self.tolerance,
            lightness_weight=self.lightness_weight,
        )

    def as_dict(self) -> dict[str, object]:
        """JSON-able description (rounded), as written to ``summary.json``/``ingest.json``."""
        return {
            "color_hex": self.color_hex,
            "color_lab": [round(x, 1) for x in self.color_lab],
            "pixels": self.pixels,
            "share": round(self.share, 4),
            "borders": self.borders,
            "on_plane": round(self.on_plane, 3),
            "plane_cover": round(self.plane_cover, 3),
            "solidity": round(self.solidity, 3),
            "score": round(self.score, 1),
            "background": list(self.background),
            "tolerance": None if self.tolerance is None else round(self.tolerance, 1),
            "lightness_weight": self.lightness_weight,
            "motion": None if self.motion is None else round(self.motion, 3),
        }


@dataclass(frozen=True)
class ObjectChoice:
    """The object colour chosen (or given) on a frame, with the candidates and the check.

    Attributes
    ----------
    source : "auto" or "--color".
    chosen : Candidate for the colour used, or None when nothing object-like is visible.
    candidates : tuple of Candidate, best first (object-like ones before background-like).
    n_planes : int, dominant (support-like) planes found.
    frame_index : int, the frame the choice was made on.
    regions : shares of the valid-depth pixels of the two largest separate regions the chosen
        colour matches (the mask is the first), when there are two; () otherwise.
    cut : bool, a nearer surface lies between those two regions (an occluder across the
        object: the second is a part of it that is not mapped).
    still : Candidate or None, the most object-like candidate when it stood still in the frames
        after the choice's while ``chosen`` moved (the choice went by motion); None otherwise.
    looked_s : float, seconds after the choice's frame that the motion was looked at over (0:
        no later frame).
    """

    source: str
    chosen: Candidate | None
    candidates: tuple[Candidate, ...]
    n_planes: int
    frame_index: int
    regions: tuple[float, ...] = ()
    cut: bool = False
    still: Candidate | None = None
    looked_s: float = 0.0

    @property
    def problem(self) -> str:
        """Why the choice cannot be trusted ('' when it can)."""
        if self.chosen is None:
            return "nothing object-like is visible"
        if self.chosen.background:
            return (
                f"the {self.source} mask looks like background: {'; '.join(self.chosen.background)}"
            )
        if self.chosen.pixels == 0:  # e.g. the colour under other light than the scene's
            return f"the {self.source} matches no pixel with depth"
        return ""

    @property
    def doubt(self) -> str:
        """'' unless the choice is a close call, else one line saying why and what to check.

        Four cases: the choice went by motion (:attr:`still`; then a cut or two regions are
        said after it), the chosen colour matches two regions with something in front between
        them (the second at least :data:`CUT_RATIO` of the first), two separate regions of
        similar size (the second at least :data:`DOUBT_RATIO` of the first), or, for an
        automatic choice, another object-like candidate scores at least that fraction of the
        chosen one's score.
        """
        c = self.chosen
        if c is None:
            return ""
        if self.still is not None:
            regions = self._regions_doubt(c)
            return (
                f"the object was chosen by its motion: the most object-like colour "
                f"{self.still.color_hex} stood still over the {self.looked_s:.1f} s after frame "
                f"{self.frame_index} while {c.color_hex} ({100 * c.share:.1f} % of the pixels) "
                f"moved; if {self.still.color_hex} is the object, pass --color "
                f"'{self.still.color_hex}' (check with `tcmap info --preview`)"
            ) + (f"; and {regions}" if regions else "")
        regions = self._regions_doubt(c)
        if regions:
            return regions
        return self._runner_up_doubt(c)

    def _regions_doubt(self, c: Candidate) -> str:
        """The cut or the two similar regions of the chosen colour ('' when neither)."""
        if self.cut and len(self.regions) == 2 and self.regions[1] >= CUT_RATIO * self.regions[0]:
            big, second = (100 * r for r in self.regions)
            return (
                f"the object looks cut in two by something in front of it: the colour "
                f"{c.color_hex} matches two regions ({big:.1f} % and {second:.1f} % of the "
                "pixels) with a nearer surface between them, and only the larger is mapped "
                "(its map may be shifted towards the missing part); check with `tcmap info "
                "--preview`"
            )
        if len(self.regions) == 2 and self.regions[1] >= DOUBT_RATIO * self.regions[0]:
            big, second = (100 * r for r in self.regions)
            return (
                f"the object choice is uncertain: the colour {c.color_hex} matches two separate "
                f"regions of similar size ({big:.1f} % and {second:.1f} % of the pixels) and "
                "the larger is taken as the object; if the object is the other one, or both "
                "are parts of it, check with `tcmap info --preview`"
            )
        return ""

    def _runner_up_doubt(self, c: Candidate) -> str:
        """Another object-like candidate nearly as object-like as the automatic choice."""
        if self.source != "auto" or not c.object_like:
            return ""
        others = [o for o in self.candidates if o.object_like and o.color_hex != c.color_hex]
        if not others:
            return ""
        o = max(others, key=lambda o: o.score)
        ratio = o.score / c.score
        if ratio < DOUBT_RATIO:
            return ""
        return (
            f"the object choice is uncertain: {o.color_hex} ({100 * o.share:.1f} % of the "
            f"pixels) is nearly as object-like as the chosen {c.color_hex} "
            f"({100 * c.share:.1f} %; score {100 * ratio:.0f} % of it); if it is the object, "
            f"pass --color '{o.color_hex}' (check with `tcmap info --preview`)"
        )

    def suggestions(self) -> str:
        """The candidates to try as ``--color``, as one short phrase."""
        others = [
            c
            for c in self.candidates
            if self.chosen is None or c.color_hex != self.chosen.color_hex
        ]
        if not others:
            return "no other saturated colour is visible"
        parts = [
            f"{c.color_hex} ({100 * c.share:.1f} %{', background-like' if c.background else ''})"
            for c in others
        ]
        return "candidates for --color: " + ", ".join(parts)

    def as_dict(self) -> dict[str, object]:
        """JSON-able description for ``summary.json``/``ingest.json``."""
        return {
            "source": self.source,
            "frame": self.frame_index,
            "chosen": self.chosen.as_dict() if self.chosen is not None else None,
            "problem": self.problem,
            "doubt": self.doubt,
            "regions": [round(r, 4) for r in self.regions],
            "cut": self.cut,
            "chosen_by_motion": self.still is not None,
            "looked_s": round(self.looked_s, 2),
            "dominant_planes": self.n_planes,
            "candidates": [c.as_dict() for c in self.candidates],
        }


def _solidity(mask: NDArray[np.bool_]) -> float:
    contours, _ = cv2.findContours(mask.view(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return 0.0
    hull = cv2.convexHull(np.concatenate(contours))
    return float(min(1.0, mask.sum() / max(cv2.contourArea(hull), 1.0)))


def describe_mask(
    mask: NDArray[np.bool_],
    color_lab: tuple[float, float, float],
    valid: NDArray[np.bool_],
    planes: SupportPlanes,
    min_object_share: float = MIN_OBJECT_SHARE,
    scale: int = 1,
) -> Candidate:
    """Describe and score one candidate mask (see the module docstring).

    ``scale``: the mask is every ``scale``-th pixel of the frame; pixel counts are given at
    full resolution (× scale²).
    """
    mask = mask & valid
    n = int(mask.sum())
    n_valid = max(1, int(valid.sum()))
    share = n / n_valid
    runs = border_runs(mask, valid)
    borders = sum(int(r > 0) for r in runs)
    # A patch of floor runs out of the image along a border; an object lying on a table at
    # most grazes one (measured: floor 1.8 √area, a hat cut by the image edge 0.4 √area).
    runs_out = max(runs) > np.sqrt(max(n, 1))
    on_plane = cover = 0.0
    if n and planes:
        masks = planes.masks
        on_any = np.logical_or.reduce(masks) if len(masks) > 1 else masks[0]
        on_plane = float((mask & on_any).sum() / n)
        cover = max(float((mask & p).sum() / max(1, int(p.sum()))) for p in masks)
        if on_plane >= 0.8 and (cover >= 0.5 or runs_out):
            # Is it on the plane the pixels around it define, or does the plane run through
            # it? A sheet held 3 cm over the table, close to the camera, made half of a RANSAC
            # plane that took a band of far table with it (tolerances grow with depth).
            on_around, cover = planes.around(mask)
            on_plane = float(on_around.sum() / n)
    solidity = _solidity(mask) if n else 0.0
    why = []
    if share > 0.5:
        why.append(f"covers {100 * share:.0f} % of the pixels with depth")
    if borders >= 3:
        why.append(f"touches {borders} image borders")
    if on_plane >= 0.8 and (cover >= 0.5 or runs_out):
        why.append(f"lies on the dominant plane ({100 * on_plane:.0f} % of its pixels)")
    score = 0.0
    compact = (
        solidity >= MIN_SOLIDITY and borders <= 2 and min_object_share <= share <= MAX_OBJECT_SHARE
    )
    if not why and compact:
        score = n * scale**2 * solidity * (1.0 - share)
        if (runs[0] and runs[1]) or (runs[2] and runs[3]):  # top and bottom, left and right
            score *= CROSSING_WEIGHT
    return Candidate(
        color_lab=tuple(round(float(x), 2) for x in color_lab),  # type: ignore[arg-type]
        color_hex=lab_to_hex(color_lab),
        pixels=n * scale**2,
        share=share,
        borders=borders,
        on_plane=on_plane,
        plane_cover=cover,
        solidity=solidity,
        score=score,
        background=tuple(why),
        mask=mask,
    )


def _peel_colors(
    lab8: NDArray[np.uint8], sat: NDArray[np.bool_], opts: SegmentOptions
) -> list[tuple[float, float, float]]:
    """Candidate colours: repeatedly take the chroma-weighted a*b* histogram peak and remove it."""
    pix = lab8[sat]  # (N, 3) uint8 Lab of the saturated pixels only
    n_min = max(20, int(0.001 * sat.size))
    a = pix[:, 1].astype(np.float32) - 128.0
    b = pix[:, 2].astype(np.float32) - 128.0
    chroma = np.hypot(a, b)
    side = 256 // _AB_BIN
    flat = (pix[:, 1] // _AB_BIN).astype(np.int64) * side + pix[:, 2] // _AB_BIN
    left = np.ones(len(pix), dtype=bool)
    colors: list[tuple[float, float, float]] = []
    radius2 = (0.5 * opts.tolerance) ** 2
    while len(colors) < MAX_CANDIDATES and int(left.sum()) >= n_min:
        counts = np.bincount(flat[left], weights=chroma[left], minlength=side * side)
        hist = cv2.GaussianBlur(counts.reshape(side, side).astype(np.float32), (5, 5), 1.0)
        pa, pb = np.unravel_index(int(np.argmax(hist)), hist.shape)
        ca, cb = (pa + 0.5) * _AB_BIN - 128.0, (pb + 0.5) * _AB_BIN - 128.0
        near = left & ((a - ca) ** 2 + (b - cb) ** 2 <= radius2)
        if not near.any():
            break
        lab = median_lab(pix[near])
        colors.append(lab)
        matched = color_match(pix[:, None, :], lab, opts.lightness_weight, opts.tolerance)[:, 0]
        left &= ~(matched | near)
    return colors


class _Fitter:
    """Candidates with the colour test fitted to the scene (:mod:`~tcmap_cli.perception.adapt`).

    For the candidates whose plain mask is background-like, the colours nested inside them,
    a ``--color`` the plain test refuses, and (where nothing is object-like) colours
    without chroma.
    """

    def __init__(
        self,
        frame: RgbdFrame,
        lab8: NDArray[np.uint8],
        valid: NDArray[np.bool_],
        sat: NDArray[np.bool_],
        planes: SupportPlanes,
        opts: SegmentOptions,
        scale: int,
    ) -> None:
        self.frame, self.lab8, self.valid, self.sat = frame, lab8, valid, sat
        self.planes, self.opts, self.scale = planes, opts, scale
        self.pixels = lab8[valid]  # (N, 3) uint8 Lab of the valid-depth pixels

    def _describe(self, lab: tuple[float, float, float], tol: float, weight: float) -> Candidate:
        test = replace(self.opts, tolerance=tol, lightness_weight=weight)
        mask = mask_from_match(self.frame, self.lab8, lab, test)
        cand = describe_mask(mask, lab, self.valid, self.planes, scale=self.scale)
        return replace(cand, tolerance=tol, lightness_weight=weight)

    def fitted(
        self, lab: tuple[float, float, float], own: NDArray[np.bool_] | None = None
    ) -> Candidate | None:
        """The candidate of ``lab`` with a fitted test, or None when no test separates it.

        ``own``: valid-depth pixels known to hold the colour's own (see
        :func:`~tcmap_cli.perception.adapt.fitted_test`).
        """
        o = self.opts
        test = fitted_test(self.pixels, lab, o.lightness_weight, o.tolerance, o.min_chroma, own)
        return None if test is None else self._describe(lab, *test)

    def _refit(self, cand: Candidate) -> Candidate | None:
        """``cand`` with a fitted test, its mode looked for among the pixels it was peeled from.

        A candidate's colour is the median of the pixels within half the tolerance of its
        a*b* peak; those hold its own mode, which beside a table's can be under a tenth of the
        table's (a dark blue hat on grey-green: chosen instead was a small green cylinder).
        """
        ab = self.pixels[:, 1:].astype(np.float32) - 128.0
        d_ab = np.hypot(ab[:, 0] - cand.color_lab[1], ab[:, 1] - cand.color_lab[2])
        return self.fitted(cand.color_lab, d_ab <= 0.5 * self.opts.tolerance)

    def nested(self, background: Candidate, known: list[Candidate]) -> list[Candidate]:
        """Object-like colours that ``background``'s plain test swallowed, with fitted tests.

        An object close in colour to the table (olive on green felt, plum on mauve, 14–15 ΔE
        apart in a*b*) is inside the table's plain test, so peeling removed its pixels with
        the table's and it never became a candidate. Where a fitted test separates the
        table's own pixels, the pixels the plain test matched beyond it are peeled again
        (colours within half the tolerance of a known object-like candidate are skipped).
        """
        o = self.opts
        d = weighted_distance(self.pixels, background.color_lab, o.lightness_weight)
        extent = own_extent(d, o.tolerance)
        if extent is None:
            return []
        rest = (d > extent) & (d <= o.tolerance)
        if int(rest.sum()) < MIN_OBJECT_SHARE * len(d):
            return []
        nested = np.zeros(self.valid.shape, dtype=bool)
        nested[self.valid] = rest
        out: list[Candidate] = []
        for lab in _peel_colors(self.lab8, nested & self.sat, o)[:NESTED_COLORS]:
            if any(np.hypot(lab[1] - c.color_lab[1], lab[2] - c.color_lab[2]) <= 0.5 * o.tolerance
                   for c in known + out if c.object_like):  # fmt: skip
                continue
            f = self.fitted(lab, rest)
            if f is not None and f.object_like:
                out.append(f)
        return out

    def alternatives(self, plain: list[Candidate]) -> list[Candidate]:
        """Object-like candidates the plain test missed, else colours without chroma.

        Fitted versions of the candidates that are not object-like (background-like, or not
        compact: a test that took in a bar across the object) and the colours nested inside them
        (:meth:`nested`); when neither gives one and no plain candidate is object-like either,
        the colours without chroma, each with a fitted test, else plain ΔE at the options'
        tolerance.
        """
        out = [f for c in plain if not c.object_like and (f := self._refit(c)) is not None]
        out = [c for c in out if c.object_like]
        for c in plain:
            if c.background:
                out += self.nested(c, plain + out)
        if out or any(c.object_like for c in plain):
            return out
        return self.achromatic()

    def achromatic(self) -> list[Candidate]:
        """The colours without chroma, each with a fitted test, else plain ΔE at the tolerance."""
        n_min = max(20, int(0.001 * self.valid.size))
        light = lightness(self.pixels)
        out = []
        for lab in achromatic_colors(self.pixels, self.opts.min_chroma, n_min):
            # Its mode is looked for among the pixels of its own lightness: a grey sheet's
            # mode is under a tenth of the grey table's beside it (9–10 L* away).
            f = self.fitted(lab, np.abs(light - np.float32(lab[0])) <= ACHROMATIC_OWN)
            out.append(f if f is not None else self._describe(lab, self.opts.tolerance, 1.0))
        return out


#: a*b* units per bin of the candidate histogram.
_AB_BIN = 4


#: The choice works on every ``s``-th pixel, s = round(width / THUMB_WIDTH) (≥ 1): the
#: candidates' shapes do not need full resolution and this keeps the choice well under 50 ms.
THUMB_WIDTH = 320


def _thumbnail(frame: RgbdFrame, opts: SegmentOptions) -> tuple[RgbdFrame, SegmentOptions, int]:
    """Every s-th pixel of the frame, intrinsics and kernel sizes scaled to match, and s."""
    s = max(1, round(frame.width / THUMB_WIDTH))
    if s == 1:
        return frame, opts, 1
    k = frame.intrinsics
    thumb = RgbdFrame(
        frame.index,
        frame.stamp,
        np.ascontiguousarray(frame.color[::s, ::s]),
        np.ascontiguousarray(frame.depth[::s, ::s]),
        CameraIntrinsics(
            k.fx / s, k.fy / s, k.cx / s, k.cy / s, -(-k.width // s), -(-k.height // s)
        ),
        frame.frame_id,
    )
    small = replace(opts, open_px=-(-opts.open_px // s), close_px=-(-opts.close_px // s))
    return thumb, small, s


def choose_object(
    frame: RgbdFrame, opts: SegmentOptions, later: Sequence[RgbdFrame] = ()
) -> ObjectChoice:
    """Find the colour candidates of a frame, score them and pick (or check) the object.

    With ``opts.color_lab`` set the given colour is described and checked (``source``
    "--color"); otherwise the best object-like candidate is chosen (``source`` "auto",
    ``chosen`` None when there is none). ``later``: frames after ``frame`` (of its size;
    :mod:`~tcmap_cli.perception.motion`); when the best candidate stood still in them and
    another object-like one, or a colour without chroma, moved, the one that moved is chosen.

    Raises
    ------
    PerceptionError
        If the frame has no valid depth, or none inside ``opts.depth_range``.
    """
    valid_depth(frame, opts.depth_range)  # depth problems first, named as such
    frame, opts, scale = _thumbnail(frame, opts)
    valid = valid_depth(frame, opts.depth_range)
    lab8 = np.asarray(cv2.cvtColor(frame.color, cv2.COLOR_RGB2Lab), dtype=np.uint8)
    a = lab8[..., 1].astype(np.int16) - 128
    b = lab8[..., 2].astype(np.int16) - 128
    sat = valid & (a * a + b * b >= opts.min_chroma**2)
    planes = support_planes(frame, valid)
    cands = []
    for lab in _peel_colors(lab8, sat, opts):
        mask = mask_from_match(frame, lab8, lab, opts)
        cands.append(describe_mask(mask, lab, valid, planes, scale=scale))
    fit = _Fitter(frame, lab8, valid, sat, planes, opts, scale)
    if opts.color_lab is None:
        cands += fit.alternatives(cands)
    cands.sort(key=lambda c: (c.score, c.pixels), reverse=True)
    if opts.color_lab is not None:
        mask = mask_from_match(frame, lab8, opts.color_lab, opts)
        given = describe_mask(mask, opts.color_lab, valid, planes, scale=scale)
        if given.background:  # the given colour, tested more tightly, may still be the object
            fitted = fit.fitted(opts.color_lab)
            given = fitted if fitted is not None and not fitted.background else given
        chosen: Candidate | None = given
        source = "--color"
    else:
        chosen = cands[0] if cands and cands[0].object_like else None
        source = "auto"
    still: Candidate | None = None
    looked = max((f.stamp - frame.stamp for f in later), default=0.0)
    if later and chosen is not None and source == "auto":
        thumbs = [LaterFrame.of(_thumbnail(f, opts)[0]) for f in later]  # the frame's sampling
        chosen, still, cands = _by_motion(frame, lab8, thumbs, cands, fit, opts)
    regions: tuple[float, ...] = ()
    cut = False
    if chosen is not None:
        seg = chosen.segment_options(opts)
        sizes, cut = region_sizes(frame, lab8, chosen.color_lab, seg, valid)
        if len(sizes) >= 2:
            regions = tuple(x / max(1, int(valid.sum())) for x in sizes[:2])
    return ObjectChoice(source, chosen, tuple(cands), len(planes), frame.index, regions, cut,
                        still, looked)  # fmt: skip


def _by_motion(
    frame: RgbdFrame,
    lab8: NDArray[np.uint8],
    later: list[LaterFrame],
    cands: list[Candidate],
    fit: _Fitter,
    opts: SegmentOptions,
) -> tuple[Candidate, Candidate | None, list[Candidate]]:
    """The chosen candidate by motion, the one passed over (or None), and all candidates.

    ``cands[0]`` is the best object-like candidate. When it stood still (motion under
    :data:`~tcmap_cli.perception.motion.STILL`), the other object-like candidates and the
    colours without chroma are looked at; the best-scoring one that moved (at least
    :data:`~tcmap_cli.perception.motion.MOVING`) is chosen. The candidates come back with
    their motion (those looked at), colours without chroma added when one of them moved. When
    none of these moved, the colour of the surface that moved (:func:`~tcmap_cli.perception.
    motion.moving_color`) with a fitted test is the last candidate.
    """

    def moved(c: Candidate) -> Candidate:
        return replace(c, motion=motion_share(frame, lab8, later, c.color_lab,
                                              c.segment_options(opts)))  # fmt: skip

    best = moved(cands[0])
    if (best.motion or 0.0) >= STILL:
        return best, None, [best, *cands[1:]]
    others = [moved(c) if c.object_like else c for c in cands[1:]]
    known = {c.color_hex for c in cands}  # the grey ones already, when nothing coloured was
    extra = [moved(c) for c in fit.achromatic() if c.object_like and c.color_hex not in known]
    pool = [c for c in others + extra if c.object_like and (c.motion or 0.0) >= MOVING]
    if not pool:  # no candidate holds the colour of what moved: take that colour itself
        lab = moving_color(frame, later, max(20, int(MIN_OBJECT_SHARE * fit.valid.sum())))
        f = fit.fitted(lab) if lab is not None else None
        if f is not None and f.object_like and f.color_hex not in known:
            pool = [m] if ((m := moved(f)).motion or 0.0) >= MOVING else []
    if not pool:
        return best, None, [best, *others]
    pick = max(pool, key=lambda c: c.score)
    new = [c for c in pool if all(c is not o for o in others)]  # grey or moving-colour ones
    rest = sorted((c for c in [best, *others, *new] if c is not pick),
                  key=lambda c: (c.score, c.pixels), reverse=True)  # fmt: skip
    return pick, best, [pick, *rest]
