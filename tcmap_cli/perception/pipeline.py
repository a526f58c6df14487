"""One stateful perceiver: the object colour is chosen (and checked) once, then kept.

Every consumer of RGB-D frames — ``tcmap ingest``, ``map``/``compare`` and the control sources —
goes through :class:`Perceiver`, so the object cannot switch to another colour mid-run and a
background-like choice is refused in the same way everywhere.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import FrameSkipped, ObjectChoiceError, PerceptionError
from tcmap_cli.io.frames import RgbdFrame
from tcmap_cli.mesh import Mesh
from tcmap_cli.perception.choice import ObjectChoice, choose_object
from tcmap_cli.perception.coverage import frame_coverage
from tcmap_cli.perception.meshing import MeshOptions, mesh_from_depth
from tcmap_cli.perception.segmentation import ColorTable, Roi, SegmentOptions, lab_to_hex, segment

__all__ = ["Perceived", "Perceiver", "perceive"]


@dataclass(frozen=True, eq=False)
class Perceived:
    """What perception made of one frame.

    Attributes
    ----------
    mesh : Mesh, metres, camera optical frame.
    mask : (H, W) bool, the segmented object.
    color_lab : (L*, a*, b*) the object colour used.
    timings_ms : dict, milliseconds: ``segment``, ``mesh``, ``total`` (and ``choose`` on the
        frame the colour was chosen on).
    coverage : float, share of the mask the mesh covers
        (:func:`~tcmap_cli.perception.coverage.frame_coverage`).
    """

    mesh: Mesh
    mask: NDArray[np.bool_]
    color_lab: tuple[float, float, float]
    timings_ms: dict[str, float]
    coverage: float


class Perceiver:
    """Segment the object and mesh its visible surface, frame after frame.

    On the first frame with valid depth the colour candidates are found and scored
    (:func:`~tcmap_cli.perception.choice.choose_object`): without a colour the best object-like
    candidate is chosen; with one (``--color``) it is checked. A background-like or missing
    object stops with :class:`ObjectChoiceError` (listing the candidates) unless ``force``.
    The colour is then fixed for every later frame.

    Parameters
    ----------
    seg_opts : SegmentOptions; ``color_lab`` None = choose automatically.
    mesh_opts : MeshOptions.
    force : bool, go on with a background-like or non-object-like choice (a warning is kept in
        :attr:`choice`).
    where : str, prefix of error messages (e.g. the recording's path).
    later : callable, optional; given the choice's frame, the frames after it that the
        automatic choice looks at for motion (a recording's
        :func:`~tcmap_cli.perception.motion.later_frames`); None: the first frame only (a
        live camera).
    """

    def __init__(
        self,
        seg_opts: SegmentOptions | None = None,
        mesh_opts: MeshOptions | None = None,
        *,
        force: bool = False,
        where: str = "",
        later: Callable[[RgbdFrame], Sequence[RgbdFrame]] | None = None,
    ) -> None:
        self.seg_opts = seg_opts or SegmentOptions()
        self.later = later
        self.mesh_opts = mesh_opts or MeshOptions()
        self.force = force
        self.where = where
        self.choice: ObjectChoice | None = None
        self.choose_ms = 0.0
        self._box: tuple[int, int, int, int] | None = None  # last mask's x, y, w, h (pixels)
        self._table: ColorTable | None = None  # the fixed colour's test, memoised

    @property
    def color_lab(self) -> tuple[float, float, float] | None:
        """The object colour in use (None before the first frame without ``--color``)."""
        return self.seg_opts.color_lab

    def choose(self, frame: RgbdFrame) -> ObjectChoice:
        """Choose (or check) the object colour on ``frame`` and fix it; idempotent.

        Raises
        ------
        PerceptionError
            The frame has no valid depth (or none inside ``depth_range``).
        ObjectChoiceError
            The mask is background-like or nothing object-like is visible (not with ``force``).
        """
        if self.choice is not None:
            return self.choice
        t0 = time.perf_counter()
        auto = self.seg_opts.color_lab is None
        later = self.later(frame) if auto and self.later is not None else ()
        choice = choose_object(frame, self.seg_opts, later)
        self.choose_ms = 1e3 * (time.perf_counter() - t0)
        prefix = f"{self.where}: " if self.where else ""
        chosen = choice.chosen
        if chosen is None and self.force:
            chosen = choice.candidates[0] if choice.candidates else None
        if chosen is None:
            msg = (
                f"{prefix}frame {frame.index}: no saturated colour to segment (chroma >= "
                f"{self.seg_opts.min_chroma:g}); give the object colour with --color"
            )
            if choice.candidates:
                msg = (
                    f"{prefix}frame {frame.index}: nothing object-like is visible; "
                    f"{choice.suggestions()}; check with `tcmap info --preview`, or --force"
                )
            raise ObjectChoiceError(msg)
        if choice.problem and not self.force:
            msg = (
                f"{prefix}frame {frame.index}: {choice.problem}; {choice.suggestions()}; "
                "check with `tcmap info --preview`, or --force to go on"
            )
            raise ObjectChoiceError(msg)
        self.choice = choice
        self.seg_opts = chosen.segment_options(self.seg_opts)
        return choice

    def segment(self, frame: RgbdFrame) -> NDArray[np.bool_]:
        """The object mask (H, W) bool of ``frame`` (choosing the colour on the first call).

        Raises
        ------
        FrameSkipped
            The frame has no valid depth and no colour has been chosen yet.
        ObjectChoiceError
            As :meth:`choose`.
        """
        if self.seg_opts.color_lab is None or self.choice is None:
            try:
                self.choose(frame)
            except ObjectChoiceError:
                raise
            except PerceptionError as err:  # a depth problem: skip, choose on a later frame
                reason = str(err).removeprefix(f"frame {frame.index}: ")
                raise FrameSkipped(reason) from err
        so = self.seg_opts
        assert so.color_lab is not None
        key = ColorTable.key_of(so.color_lab, so.lightness_weight, so.tolerance)
        if self._table is None or self._table.key != key:
            self._table = ColorTable(so.color_lab, so.lightness_weight, so.tolerance)
        roi = self._roi(frame.height, frame.width)
        mask = segment(frame, so, roi, self._table) if roi is not None else None
        if mask is None or not _inside(mask, roi):  # lost or left the window: whole image
            mask = segment(frame, so, table=self._table)
        x, y, w, h = cv2.boundingRect(mask.view(np.uint8))
        self._box = (x, y, w, h) if w and h else None
        return mask

    def _roi(self, height: int, width: int) -> Roi | None:
        """A window around the last mask, ``ROI_MARGIN`` of its size (≥ 24 px) on every side.

        The object moves a little between frames; looking only near where it was saves most of
        the colour conversion and matching (the mask is the same while the object stays inside
        the window, which :func:`_inside` checks).
        """
        if self._box is None:
            return None
        x, y, w, h = self._box
        m = max(24, int(ROI_MARGIN * max(w, h)))
        return slice(max(0, y - m), min(height, y + h + m)), slice(
            max(0, x - m), min(width, x + w + m)
        )

    def perceive(self, frame: RgbdFrame) -> Perceived:
        """Segment and mesh ``frame`` (metres, camera optical frame).

        Raises
        ------
        FrameSkipped
            The frame has no usable mesh (the reason says why).
        ObjectChoiceError
            As :meth:`choose`.
        """
        first = self.choice is None
        t0 = time.perf_counter()
        mask = self.segment(frame)
        t1 = time.perf_counter()
        if not mask.any():
            raise FrameSkipped(
                f"no pixel matches the object colour {lab_to_hex(self.seg_opts.color_lab)}"  # type: ignore[arg-type]
            )
        mesh = mesh_from_depth(frame, mask, self.mesh_opts)
        t2 = time.perf_counter()
        times = {"segment": 1e3 * (t1 - t0), "mesh": 1e3 * (t2 - t1), "total": 1e3 * (t2 - t0)}
        if first:
            times["choose"] = self.choose_ms
        assert self.seg_opts.color_lab is not None
        cover = frame_coverage(mesh, frame, mask)
        return Perceived(mesh, mask, self.seg_opts.color_lab, times, cover)

    def describe(self) -> dict[str, Any]:
        """JSON-able: the segmentation options, the colour in use and the choice."""
        seg: dict[str, Any] = asdict(self.seg_opts)
        if self.seg_opts.color_lab is not None:
            seg["color_hex"] = lab_to_hex(self.seg_opts.color_lab)
        if self.choice is not None:
            seg["choice"] = self.choice.as_dict()
            seg["forced"] = bool(self.force and self.choice.problem)
        return seg


#: Margin of the segmentation window around the last mask, as a fraction of its larger side.
ROI_MARGIN = 0.1


def _inside(mask: NDArray[np.bool_], roi: Roi | None) -> bool:
    """True when ``mask`` is non-empty and keeps off the window's edges inside the image."""
    if roi is None or not mask.any():
        return False
    rows, cols = roi
    h, w = mask.shape
    edges = []
    if rows.start > 0:
        edges.append(mask[rows.start, cols])
    if rows.stop < h:
        edges.append(mask[rows.stop - 1, cols])
    if cols.start > 0:
        edges.append(mask[rows, cols.start])
    if cols.stop < w:
        edges.append(mask[rows, cols.stop - 1])
    return not any(e.any() for e in edges)


def perceive(frame: RgbdFrame, seg_opts: SegmentOptions, mesh_opts: MeshOptions) -> Perceived:
    """Segment and mesh one frame on its own: a fresh :class:`Perceiver` for this frame.

    Without ``seg_opts.color_lab`` the colour is chosen on *this* frame; to keep one colour
    over a sequence use one :class:`Perceiver` for all its frames.
    """
    return Perceiver(seg_opts, mesh_opts).perceive(frame)
