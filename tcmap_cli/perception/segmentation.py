"""Colour segmentation of the object in CIELAB (paper section IV-C).

A pixel belongs to the object when its CIELAB colour is within ``tolerance`` (ΔE*76, with the
lightness difference weighted by ``lightness_weight`` so shading on a bending object matters
less than hue) of the object colour. The raw mask is opened and closed with elliptic kernels
(removing speckle and filling pin-holes) and reduced to its largest 8-connected component.
OpenCV's uint8 Lab conversion is used for speed (≈ 10× faster than scikit-image); it stores
L·255/100, a+128, b+128, which :func:`color_match` undoes in its look-up tables.

Without ``--color`` the colour is chosen once, on the first frame, by
:mod:`tcmap_cli.perception.choice` (colour candidates scored against the dominant planes and the
image borders) and then kept for the whole recording by
:class:`~tcmap_cli.perception.pipeline.Perceiver`, so the object cannot jump between frames.

References
----------
Cuiral-Zueco & López-Nicolás, "Time-consistent surface mapping for deformable object shape
control", IEEE T-ASE 2025, doi:10.1109/TASE.2025.3529180.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import InputError
from tcmap_cli.io.frames import RgbdFrame
from tcmap_cli.perception._kernels import table_match_kernel

__all__ = [
    "ColorTable",
    "Roi",
    "SegmentOptions",
    "color_match",
    "lab_to_hex",
    "largest_component",
    "mask_from_match",
    "opened_match",
    "parse_color",
    "rgb_to_lab",
    "segment",
]


@dataclass(frozen=True)
class SegmentOptions:
    """Segmentation settings.

    Attributes
    ----------
    color_lab : (L*, a*, b*) floats (L* 0..100) of the object, or None for the automatic choice.
    tolerance : float, ΔE units; the largest colour distance accepted.
    lightness_weight : float, weight of the L* difference in the distance (1 = plain ΔE*76).
        Low by default: on a bending object shading moves L* far more than hue and chroma
        (measured on the sheet-bend sample: ΔE 25 with weight 0.5 lost the shaded ends, 16 %
        of the surface, and the tracked points there drifted 0.06 √area; 30 with 0.2 keeps
        them, drift 0.024).
    depth_range : (near, far) metres, optional; pixels outside (or without depth) are dropped.
    open_px, close_px : int, pixels; diameters of the opening and closing kernels (0 = none).
    min_chroma : float, ΔE units; saturation a pixel needs to count for the automatic colour.
    """

    color_lab: tuple[float, float, float] | None = None
    tolerance: float = 30.0
    lightness_weight: float = 0.2
    depth_range: tuple[float, float] | None = None
    open_px: int = 5
    close_px: int = 5
    min_chroma: float = 20.0

    def __post_init__(self) -> None:
        if not self.tolerance > 0:
            msg = f"--tolerance {self.tolerance}: must be > 0 (ΔE units)"
            raise InputError(msg)
        if self.depth_range is not None:
            near, far = self.depth_range
            if not 0 <= near < far:
                msg = f"--depth-range {near},{far}: need 0 <= near < far (metres)"
                raise InputError(msg)
        if self.open_px < 0 or self.close_px < 0 or self.lightness_weight < 0:
            msg = "kernel sizes and lightness weight must be >= 0"
            raise InputError(msg)


def rgb_to_lab(rgb: tuple[int, int, int]) -> tuple[float, float, float]:
    """CIELAB (D65, L* 0..100) of one sRGB colour given as 0..255 integers."""
    px = np.asarray(rgb, dtype=np.float32).reshape(1, 1, 3) / 255.0
    lab = cv2.cvtColor(px, cv2.COLOR_RGB2Lab)[0, 0]
    return float(lab[0]), float(lab[1]), float(lab[2])


def lab_to_hex(lab: tuple[float, float, float]) -> str:
    """Return the ``#RRGGBB`` of a CIELAB colour (clipped to sRGB)."""
    px = np.asarray(lab, dtype=np.float32).reshape(1, 1, 3)
    rgb = np.clip(cv2.cvtColor(px, cv2.COLOR_Lab2RGB)[0, 0] * 255.0 + 0.5, 0, 255).astype(int)
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def parse_color(text: str) -> tuple[float, float, float]:
    """Parse ``'#RRGGBB'`` (sRGB) or ``'L,a,b'`` (CIELAB) into CIELAB floats; raises InputError."""
    t = text.strip()
    if re.fullmatch(r"#?[0-9a-fA-F]{6}", t):
        h = t.lstrip("#")
        return rgb_to_lab((int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16)))
    parts = t.split(",")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = []
    if len(vals) != 3 or not 0 <= vals[0] <= 100:
        msg = f"--color {text!r}: expected '#RRGGBB' or 'L,a,b' with 0 <= L <= 100"
        raise InputError(msg)
    return vals[0], vals[1], vals[2]


def _lab8(color: NDArray[np.uint8]) -> NDArray[np.uint8]:
    return cv2.cvtColor(color, cv2.COLOR_RGB2Lab)


#: the ΔE² tolerance is mapped to this many units of an 8-bit table (see ``_within_lut``)
_UNITS = 250


@lru_cache(maxsize=16)
def _within_lut(
    lab: tuple[float, float, float], lightness_weight: float, tolerance: float
) -> NDArray[np.uint8]:
    """(256, 1, 3) uint8: per-channel squared ΔE contribution, in units of tolerance² / 250."""
    v = np.arange(256, dtype=np.float64)
    d_l = lightness_weight * (v * 100.0 / 255.0 - lab[0])
    d_a = v - 128.0 - lab[1]
    d_b = v - 128.0 - lab[2]
    unit = tolerance**2 / _UNITS
    lut = np.stack([d_l**2, d_a**2, d_b**2], axis=1).reshape(256, 1, 3) / unit
    return np.minimum(np.round(lut), 255).astype(np.uint8)


def color_match(
    lab8: NDArray[np.uint8], lab: tuple[float, float, float], lightness_weight: float,
    tolerance: float,
) -> NDArray[np.bool_]:  # fmt: skip
    """(H, W) bool: pixels whose weighted CIELAB distance to ``lab`` is at most ``tolerance``.

    ``lab8`` is OpenCV's uint8 Lab image. The squared distance is separable per channel, so an
    8-bit look-up table per channel (in units of tolerance²/250, i.e. ±0.2 % of tolerance²
    rounding) and two saturating adds replace the float arithmetic: ≈ 0.8 ms instead of ≈ 6 ms
    at 640×480 on one core. Sums saturate at 255 > 250, so saturation never accepts a pixel.
    """
    lut = _within_lut(tuple(float(x) for x in lab), float(lightness_weight), float(tolerance))
    c0, c1, c2 = cv2.split(cv2.LUT(lab8, lut))
    return cv2.add(cv2.add(c0, c1), c2) <= _UNITS


def _block_offsets() -> NDArray[np.uint8]:
    """(4096, 3) uint8: the colours of a 16³ block relative to its base, in table order."""
    o = np.arange(4096)
    return np.stack([o >> 8, (o >> 4) & 15, o & 15], axis=1).astype(np.uint8)


class ColorTable:
    """:func:`color_match` for one colour, memoised per sRGB value.

    The table holds the test's answer for every 8-bit sRGB colour, filled in blocks of 16³
    colours the first time a pixel of a block is seen (one OpenCV conversion of the block's
    4096 colours, ≈ 0.1 ms; a recording touches a few hundred blocks, mostly on its first
    frame). A frame then costs one look-up per pixel instead of the Lab conversion and the
    per-channel look-ups: ≈ 0.5 against ≈ 2.3 ms for 640 × 360 pixels on one core. The answers
    are those of :func:`color_match` exactly, since OpenCV converts each pixel on its own.
    16 MB of address space, of which only the touched blocks' pages are ever written.

    Parameters
    ----------
    lab, lightness_weight, tolerance : as for :func:`color_match`.
    """

    def __init__(
        self, lab: tuple[float, float, float], lightness_weight: float, tolerance: float
    ) -> None:
        self.key = self.key_of(lab, lightness_weight, tolerance)
        self._table = np.zeros(1 << 24, dtype=np.uint8)
        self._done = np.zeros(1 << 12, dtype=bool)

    @staticmethod
    def key_of(
        lab: tuple[float, float, float], lightness_weight: float, tolerance: float
    ) -> tuple[tuple[float, ...], float, float]:
        """The test a table answers: (colour, lightness weight, tolerance) as floats."""
        return tuple(float(x) for x in lab), float(lightness_weight), float(tolerance)

    def match(self, rgb: NDArray[np.uint8]) -> NDArray[np.bool_]:
        """(H, W) bool: :func:`color_match` of ``rgb`` (H, W, 3) uint8 sRGB (any strides)."""
        out = np.empty(rgb.shape[:2], dtype=np.uint8)
        missing = np.zeros(1 << 12, dtype=bool)
        kernel = table_match_kernel()
        if kernel(rgb, self._table, self._done, out, missing):
            self._fill(np.flatnonzero(missing))
            kernel(rgb, self._table, self._done, out, missing)
        return out.view(bool)

    def _fill(self, blocks: NDArray[np.intp]) -> None:
        lab, weight, tol = self.key
        offsets = _block_offsets()
        for i in range(0, len(blocks), _FILL_BATCH):  # bounded temporaries (≈ 3 MB each)
            part = blocks[i : i + _FILL_BATCH]
            base = (np.stack([part >> 8, (part >> 4) & 15, part & 15], axis=1) * 16).astype(
                np.uint8
            )
            rgb = (base[:, None, :] + offsets[None]).reshape(1, -1, 3)  # uint8: at most 255
            hit = color_match(_lab8(rgb), lab, weight, tol)  # type: ignore[arg-type]
            self._table.reshape(1 << 12, 1 << 12)[part] = hit.reshape(len(part), -1)
            self._done[part] = True


#: Blocks converted per OpenCV call when a table is filled in.
_FILL_BATCH = 256


def _kernel(d: int) -> NDArray[np.uint8]:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (d, d))


#: A region of interest: (row slice, column slice) of the image.
Roi = tuple[slice, slice]


def segment(
    frame: RgbdFrame, opts: SegmentOptions, roi: Roi | None = None,
    table: ColorTable | None = None,
) -> NDArray[np.bool_]:  # fmt: skip
    """Mask of the object in a frame.

    Parameters
    ----------
    frame : RgbdFrame.
    opts : SegmentOptions with ``color_lab`` set (the Perceiver chooses it when not given).
    roi : (rows, cols) slices, optional; look only there (the mask is all False outside).
    table : ColorTable of ``opts``' colour test, optional (same mask, faster over many frames).

    Returns
    -------
    mask : (H, W) bool, True on the largest connected region of object-coloured pixels (all
        False when nothing matches).

    Raises
    ------
    InputError
        If ``opts.color_lab`` is None.
    """
    if opts.color_lab is None:
        msg = "segment() needs an object colour; Perceiver chooses one automatically"
        raise InputError(msg)
    if table is not None and table.key != ColorTable.key_of(
        opts.color_lab, opts.lightness_weight, opts.tolerance
    ):
        table = None
    rows, cols = roi if roi is not None else (slice(None), slice(None))
    color = frame.color[rows, cols]
    if table is not None:
        raw = table.match(color)
    else:
        raw = color_match(_lab8(np.ascontiguousarray(color)), opts.color_lab,
                          opts.lightness_weight, opts.tolerance)  # fmt: skip
    if roi is None:
        return _clean(raw, frame.depth, opts)
    out = np.zeros(frame.depth.shape, dtype=bool)
    out[rows, cols] = _clean(raw, frame.depth[rows, cols], opts)
    return out


def mask_from_match(
    frame: RgbdFrame,
    lab8: NDArray[np.uint8],
    color_lab: tuple[float, float, float],
    opts: SegmentOptions,
) -> NDArray[np.bool_]:
    """The mask :func:`segment` gives for ``color_lab``, from the frame's uint8 Lab image.

    ``lab8`` (H, W, 3) uint8 is OpenCV's Lab conversion of ``frame.color`` (computed once by
    callers that try several colours).
    """
    return largest_component(opened_match(lab8, frame.depth, color_lab, opts))


def opened_match(
    lab8: NDArray[np.uint8],
    depth: NDArray[np.float32],
    color_lab: tuple[float, float, float],
    opts: SegmentOptions,
) -> NDArray[np.uint8]:
    """The colour match of a whole Lab image, depth range, opening and closing applied."""
    raw = color_match(lab8, color_lab, opts.lightness_weight, opts.tolerance)
    return _opened_closed(raw, depth, opts)


def _clean(
    raw: NDArray[np.bool_], depth: NDArray[np.float32], opts: SegmentOptions
) -> NDArray[np.bool_]:
    """Depth range, opening, closing and the largest component of a raw colour match."""
    return largest_component(_opened_closed(raw, depth, opts))


def _opened_closed(
    raw: NDArray[np.bool_], depth: NDArray[np.float32], opts: SegmentOptions
) -> NDArray[np.uint8]:
    """Depth range, opening and closing of a raw colour match, as a 0/1 uint8 mask."""
    if opts.depth_range is not None:
        near, far = opts.depth_range
        with np.errstate(invalid="ignore"):
            raw &= (depth >= near) & (depth <= far)
    m = raw.view(np.uint8)
    if opts.open_px > 1:
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, _kernel(opts.open_px))
    if opts.close_px > 1:
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, _kernel(opts.close_px))
    return m


def region_sizes(
    frame: RgbdFrame,
    lab8: NDArray[np.uint8],
    color_lab: tuple[float, float, float],
    opts: SegmentOptions,
    valid: NDArray[np.bool_],
) -> tuple[list[int], bool]:
    """Separate regions the colour matches, largest first, and whether an occluder cuts them.

    The regions' pixels with ``valid`` depth, and whether something in front of the two largest
    lies between them (:func:`_cut_apart`). :func:`segment` keeps the first; a second of similar
    size (a box of the object's colour, an object cut in two by an occluder) is a doubt about
    which one is the object, and a smaller second one behind an occluder is a part of the
    object that is not mapped.
    """
    m = opened_match(lab8, frame.depth, color_lab, opts)
    n, labels = cv2.connectedComponents(m, connectivity=8)
    sizes = np.bincount(labels[valid].ravel(), minlength=n)
    order = [int(i) for i in np.argsort(-sizes[1:], kind="stable") + 1 if sizes[i] > 0]
    cut = len(order) >= 2 and _cut_apart(frame.depth, labels, order[0], order[1])
    return [int(sizes[i]) for i in order], cut


#: A surface in front of two regions, between them, cuts them apart when it is nearer than
#: both by this much (m).
CUT_MARGIN = 0.015


def _cut_apart(depth: NDArray[np.float32], labels: NDArray[np.int32], a: int, b: int) -> bool:
    """Whether regions ``a`` and ``b`` of ``labels`` are separated by a nearer surface.

    The pixels between them are those on the shortest crossings: outside both, with the sum
    of their distances to the two regions within a quarter (plus 2 px) of the least such sum
    (a bar across a disc: the bar's band between the two pieces). They cut the regions apart
    when most of them (with depth) lie :data:`CUT_MARGIN` nearer than the regions' own pixels
    facing them (the table between two separate pieces lies behind them).
    """
    in_a, in_b = labels == a, labels == b
    d_a = cv2.distanceTransform((~in_a).astype(np.uint8), cv2.DIST_L2, 3)
    d_b = cv2.distanceTransform((~in_b).astype(np.uint8), cv2.DIST_L2, 3)
    outside = ~in_a & ~in_b
    total = d_a + d_b
    least = float(total[outside].min())
    bridge = outside & (total <= 1.25 * least + 2.0)
    z = np.where(np.isfinite(depth) & (depth > 0), depth, np.float32(np.nan))
    reach = 1.25 * least + 3.0  # a region's pixels facing the other one
    faces = [z[r & (d <= reach)] for r, d in ((in_a, d_b), (in_b, d_a))]
    between = z[bridge]
    between = between[np.isfinite(between)]
    faces = [f[np.isfinite(f)] for f in faces]
    if not len(between) or not all(len(f) for f in faces):
        return False
    nearest = min(float(np.median(f)) for f in faces)
    return bool(np.mean(between < nearest - CUT_MARGIN) >= 0.5)


def largest_component(m: NDArray[np.uint8]) -> NDArray[np.bool_]:
    """Return the largest 8-connected component of a 0/1 mask (the first one on a tie).

    Grana's block-based labelling is ≈ 30 % faster than OpenCV's default on these masks.
    Labels without OpenCV's statistics pass, 16-bit where they cannot overflow (a mask holds
    at most ⌈h/2⌉·⌈w/2⌉ separate 8-connected components), and areas counted only when there is
    more than one component: ≈ 0.3 against ≈ 1.3 ms on a 470 × 280 window.
    """
    h, w = m.shape
    ltype = cv2.CV_16U if ((h + 1) // 2) * ((w + 1) // 2) < 65535 else cv2.CV_32S
    n, labels = cv2.connectedComponentsWithAlgorithm(m, 8, ltype, cv2.CCL_GRANA)
    if n <= 1:
        return np.zeros(m.shape, dtype=bool)
    if n == 2:
        return labels != 0
    best = 1 + int(np.argmax(np.bincount(labels.ravel(), minlength=n)[1:]))
    return labels == best
