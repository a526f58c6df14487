"""Per-frame checks of a mapping run that need no ground truth, each ending in one warning.

Each check gets one number per mapped frame from what the mapper already computed (no extra
pass over the data), keeps the values for ``summary.json`` and names the frames where the
number crosses its threshold. ``tcmap map`` / ``compare`` feed them each mapped frame
(:func:`~tcmap_cli.pipeline.metrics.run_warnings` collects the lines), ``tcmap control`` each
observation (:mod:`tcmap_cli.control.loop`); both say in which of their frames a check fired.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli._log import listed
from tcmap_cli.mesh import Mesh

if TYPE_CHECKING:
    from tcmap_cli.mapping.state import FrameResult

__all__ = [
    "CONTROL_WORDING",
    "FACING_FRAMES",
    "FACING_HIDDEN",
    "FACING_LOSS",
    "HIDDEN_FRAMES",
    "HIGH_HIDDEN",
    "LARGE_SURFACE",
    "MAP_WORDING",
    "SLIDE_FRAMES",
    "SLIDE_SPEED",
    "SMALL_SURFACE",
    "HiddenFacingCheck",
    "HiddenShareCheck",
    "RunChecks",
    "SlideSpeedCheck",
    "SurfaceAreaCheck",
    "Wording",
    "facing_of_hidden",
    "slide_speed",
]


@dataclass(frozen=True)
class Wording:
    """How a command's warnings name its frames and what a fired check means for its results.

    ``unit`` / ``one``: what is counted, as in "in 3 mapped frame(s)" / "in frame 12";
    ``surface``, ``small``, ``hidden``, ``facing``, ``slide``: each check's line after its
    finding (the likely cause, the consequence for the command's output, what to do).
    """

    unit: str
    one: str
    surface: str
    small: str
    hidden: str
    facing: str
    slide: str


#: ``tcmap map`` / ``compare``: recording frames, maps.
MAP_WORDING = Wording(
    "mapped frame",
    "frame",
    surface="the mask likely holds something besides the object (a touching object of its "
    "colour) or the target lacks part of the object, and the maps are likely wrong (in those "
    "frames at least): check the mask with `tcmap info --preview`, and the target",
    small="the mask likely holds a different, smaller object (a distractor taken for the "
    "object) or little of the object is in view, and the maps are likely wrong: check the "
    "choice with `tcmap info --preview` and pass --color, or check the target",
    hidden="their positions and maps there are estimates carried from the frames before, not "
    "measured (`visible` is False on those rows of maps.npz), and drift as the hidden part "
    "deforms: check those frames before relying on the hidden points",
    facing="the colour test likely dropped a shaded or differently lit part of the object, so "
    "those points are carried estimates and their maps drift: check those frames' meshes "
    "(--ply) and the light, or widen --tolerance",
    slide="the tracking falls behind its material at such speeds, so the tracked points there "
    "likely lag and the maps drift: record at a higher frame rate, move more slowly, or check "
    "with --groundtruth on a simulated motion like it",
)

#: ``tcmap control``: observations (``shapes.npz``'s ``iteration``), the shape error it acts on.
CONTROL_WORDING = Wording(
    "observation",
    "observation",
    surface="the mask likely holds something besides the object (a touching object of its "
    "colour) or the target lacks part of the object or is at another scale, so the shape error "
    "and the actions taken on it are likely wrong: check the mask with `tcmap info --preview`, "
    "and the target",
    small="the mask likely holds a different, smaller object (a distractor taken for the "
    "object) or little of the object is in view, so the shape error and the actions taken on it "
    "are likely wrong: check the choice with `tcmap info --preview` and set the perception's "
    "colour, or check the target",
    hidden="their positions and shape error there are estimates carried from the observations "
    "before, not measured, and drift as the hidden part deforms, so the actions taken on them "
    "are likely off: keep the object in the camera's view",
    facing="the colour test likely dropped a shaded or differently lit part of the object, or "
    "that part went under a surface flush with it (a table), so those points are carried "
    "estimates and the shape error there drifts: check the light and the object's contact with "
    "the table, or widen the perception's tolerance",
    slide="the tracking falls behind its material at such speeds, so the tracked points there "
    "likely lag and the shape error drifts: take smaller steps (control alpha, "
    "explore_translation_mm)",
)


class _FrameValues:
    """One quantity per mapped frame, and the frames above ``threshold``."""

    def __init__(self, threshold: float, words: Wording = MAP_WORDING) -> None:
        self.threshold = threshold
        self.words = words
        self.values: list[float | None] = []
        self.frames: list[int] = []  # the frame k of each value
        self.flagged: list[tuple[int, float]] = []  # (frame k, value)

    def add(self, k: int, value: float | None) -> None:
        """The value of mapped frame ``k`` (recording frame number); None: not measured."""
        self.values.append(value)
        self.frames.append(k)
        if value is not None and value > self.threshold:
            self.flagged.append((k, value))

    def _summary(self) -> dict[str, Any]:
        known = [v for v in self.values if v is not None]
        return {
            "threshold": self.threshold,
            "max": round(max(known), 4) if known else None,
            "flagged_frames": [k for k, _ in self.flagged[:100]],
            "flagged_count": len(self.flagged),
            "per_frame": [None if v is None else round(v, 4) for v in self.values],
        }

    def _most(self) -> tuple[int, float]:
        return max(self.flagged, key=lambda u: u[1])


#: A retrieved surface larger than this share of the target's area is reported: the mesh holds
#: the visible side of the object only, so it is smaller than the whole object. Measured
#: (retrieved area / target area, largest over the frames; 640×480, default nodes) on the 62
#: runs whose mask held the object alone (stress scenarios, every seed; held-out scenarios seeds 0–2; the built-in
#: ones; the sweep's scenes): sheets and hats 0.70–0.97 (the half-stride band the grid leaves
#: inside the silhouette costs a fully visible sheet 4–10 %), closed beams 0.26–0.44; a box of
#: the sheet's own colour touching it (merged into the mask, map error 0.076 √area against
#: ≈ 0.03) 1.04; another object mapped instead 1.08–3.6. Margin: 3 % below, 4 % above.
LARGE_SURFACE = 1.0

#: A retrieved surface that stays under this share of the target's area in every frame is
#: reported as well. Measured (largest over the frames; random unseen scenes at 640×480,
#: ``tests/bench/sweep_scenes.py``, 138 runs, with and without occluders): every run that
#: mapped the object 0.27 or more (closed beams seen from one side 0.27–0.44; the stress
#: scenarios' beams 0.26 and up); a small static distractor chosen instead of the object
#: 0.066–0.158 (map error 0.19–0.32 √area; three of the four runs said nothing), one face of
#: a beam 0.175 (0.33). Margin: 0.045 above the distractors, 0.04 below the beams. A beam seen
#: end-on is reported too, rightly: little of its target is in view.
SMALL_SURFACE = 0.22


class SurfaceAreaCheck(_FrameValues):
    """Retrieved mesh area / target area per mapped frame (``summary.json`` ``surface_area``).

    ``applies`` False: the target is itself a retrieved mesh (a recording's frame), a visible
    side like the others, so a frame may hold more of the object than it; nothing is counted.
    """

    def __init__(self, applies: bool = True, words: Wording = MAP_WORDING) -> None:
        super().__init__(LARGE_SURFACE, words)
        self.applies = applies

    def summary(self) -> dict[str, Any]:
        """Thresholds, largest ratio, the frames above it (first 100) and every frame's ratio."""
        return {**self._summary(), "small_threshold": SMALL_SURFACE, "applies": self.applies}

    def _small(self) -> str:
        known = [(k, v) for k, v in zip(self.frames, self.values, strict=True) if v is not None]
        if not known or max(v for _, v in known) >= SMALL_SURFACE:
            return ""
        k, ratio = max(known, key=lambda u: u[1])
        w = self.words
        return (
            f"the retrieved surface stays under {100 * SMALL_SURFACE:.0f} % of the target's area "
            f"in every {w.unit} (at most {100 * ratio:.0f} %, {w.one} {k}), while the object's "
            f"visible side is at least 26 % of it on the test recordings: {w.small}"
        )

    def warning(self) -> str:
        """One line when the surface is larger than the target, or small in every frame, else ''."""
        if not self.applies:
            return ""
        if not self.flagged:
            return self._small()
        k, ratio = self._most()
        w = self.words
        return (
            f"in {len(self.flagged)} {w.unit}(s) ({listed([u[0] for u in self.flagged])}) "
            f"the retrieved surface is larger than the whole target ({ratio:.2f}× its area in "
            f"{w.one} {k}), while it holds only the object's visible side (at most 0.97× on the "
            f"test recordings): {w.surface}"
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

    def __init__(self, words: Wording = MAP_WORDING) -> None:
        super().__init__(HIGH_HIDDEN, words)

    def summary(self) -> dict[str, Any]:
        """Threshold, largest share, the frames above it (first 100) and every frame's share."""
        return {**self._summary(), "min_frames": HIDDEN_FRAMES}

    def fraction(self) -> float:
        """Share of all tracked point-frames hidden (the tracked points are one set of M)."""
        known = [v for v in self.values if v is not None]
        return float(np.mean(known)) if known else 0.0

    def warning(self) -> str:
        """One line when :data:`HIDDEN_FRAMES` or more frames are above the threshold, else ''."""
        if len(self.flagged) < HIDDEN_FRAMES:
            return ""
        k, share = self._most()
        w = self.words
        return (
            f"in {len(self.flagged)} {w.unit}(s) ({listed([u[0] for u in self.flagged])}) "
            f"more than {100 * HIGH_HIDDEN:.0f} % of the tracked points were out of view (up to "
            f"{100 * share:.0f} %, {w.one} {k}): {w.hidden}"
        )


#: Hidden share from which :func:`facing_of_hidden` looks where the points went (below it a few
#: points at a silhouette say little).
FACING_HIDDEN = 0.1

#: A frame whose hidden points lie beside retrieved surface facing the camera more squarely
#: than this (median |cos| of the angle between the view ray and the normal of the retrieved
#: face closest to each), with no occlusion edge on the mesh, lost them to the colour
#: test: nothing covers them, the image border is not near, and the surface does not turn
#: away there. Measured in the frames with ≥ 10 % hidden and no occlusion edge: a sheet
#: whose shaded side left the mask as it bent (white on a light table, light grey on white,
#: strong side light; drift 0.04–0.11 √area) 0.71–0.82 in 10–13 frames; the U, whose hidden
#: side turns away, 0.40–0.46; the fast bend 0.33–0.36; a lifted corner folding back 0.17–0.25;
#: a sheet seen at 15° elevation 0.17–0.26 (seeds 0–2 of the held-out and stress scenarios;
#: on every other correct run no such frame: an occluder or the border flags an edge, or
#: fewer than 10 % are hidden). Margin: 0.14 above the U, 0.11 below the shaded sheets.
FACING_LOSS = 0.6

#: Frames above :data:`FACING_LOSS` before the run says so.
FACING_FRAMES = 3


def facing_of_hidden(
    mesh: Mesh, visible: NDArray[np.bool_], track_vertices: NDArray[np.int64]
) -> float | None:
    """How squarely the surface beside a frame's hidden points faces the camera, or None.

    Parameters
    ----------
    mesh : the frame's retrieved mesh (camera optical frame, m).
    visible : (M,) bool, the tracked points' visibility.
    track_vertices : (M, 3) int64, the retrieved vertices each point is interpolated from
        (a hidden point: those of its closest surface point).

    Returns
    -------
    The median over the hidden points (up to :data:`MEDIAN_POINTS` of them, evenly spread)
    of |cos| between the view ray and the normal of the retrieved face closest to them; None
    when fewer than :data:`FACING_HIDDEN` of the points
    are hidden or the mesh has an occlusion edge (an occluder or the image border explains
    them).
    """
    hidden = ~np.asarray(visible)
    if np.count_nonzero(hidden) < FACING_HIDDEN * len(hidden) or mesh.occlusion_mask.any():
        return None
    n, c = _face_normals(mesh, track_vertices[_spread(hidden)])
    dot = np.einsum("md,md->m", n, c)
    norms = np.einsum("md,md->m", n, n) * np.einsum("md,md->m", c, c)
    return _median(np.abs(dot) / np.sqrt(np.maximum(norms, 1e-300)))


def _median(values: NDArray[np.float64]) -> float:
    """The upper median of ``values`` (one partition: np.median costs 4× it at 500 values)."""
    mid = len(values) // 2
    return float(np.partition(values, mid)[mid])


#: Points a per-frame median is taken over at most, evenly spread over the rows: a median of
#: 128 is as good a summary as of thousands, and each numpy call costs per row.
MEDIAN_POINTS = 128


def _spread(rows: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Indices of ``rows`` (M,) bool, every n-th so that at most :data:`MEDIAN_POINTS` remain."""
    idx = np.flatnonzero(rows)
    return idx[:: -(-len(idx) // MEDIAN_POINTS)] if len(idx) > MEDIAN_POINTS else idx


def _face_normals(
    mesh: Mesh, ids: NDArray[np.int64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Normals (P, 3), not unit, and first corners (P, 3) m of the faces ``ids`` (P, 3).

    Only the P faces asked for. A face given as one vertex three times (vertex tracking)
    takes that vertex's normal.
    """
    v = mesh.vertices
    a = v[ids[:, 0]]
    e, f = v[ids[:, 1]] - a, v[ids[:, 2]] - a
    normal = np.empty_like(a)
    normal[:, 0] = e[:, 1] * f[:, 2] - e[:, 2] * f[:, 1]
    normal[:, 1] = e[:, 2] * f[:, 0] - e[:, 0] * f[:, 2]
    normal[:, 2] = e[:, 0] * f[:, 1] - e[:, 1] * f[:, 0]
    flat = ~normal.any(axis=1)
    if flat.any():
        normal[flat] = mesh.vertex_normals[ids[flat, 0]]
    return normal, a


class HiddenFacingCheck(_FrameValues):
    """:func:`facing_of_hidden` per mapped frame (``summary.json`` ``hidden_facing``)."""

    def __init__(self, words: Wording = MAP_WORDING) -> None:
        super().__init__(FACING_LOSS, words)
        self.shares: dict[int, float] = {}  # hidden share of the flagged frames

    def add_frame(
        self, k: int, mesh: Mesh, visible: NDArray[np.bool_], track_vertices: NDArray[np.int64]
    ) -> None:
        """Measure mapped frame ``k`` (recording frame number) and count it."""
        value = facing_of_hidden(mesh, visible, track_vertices)
        self.add(k, value)
        if value is not None and value > self.threshold:
            self.shares[k] = 1.0 - np.count_nonzero(visible) / len(visible)

    def summary(self) -> dict[str, Any]:
        """Threshold, largest value, flagged frames (first 100), every frame's value or null."""
        return {**self._summary(), "min_hidden": FACING_HIDDEN, "min_frames": FACING_FRAMES}

    def warning(self) -> str:
        """One line when :data:`FACING_FRAMES` or more frames are above the threshold, else ''."""
        if len(self.flagged) < FACING_FRAMES:
            return ""
        k, cos = self._most()
        share = max(self.shares.values())
        w = self.words
        return (
            f"in {len(self.flagged)} {w.unit}(s) ({listed([u[0] for u in self.flagged])}) "
            f"tracked points went out of view (up to {100 * share:.0f} %) beside surface that "
            f"faces the camera (|cos| {cos:.2f} in {w.one} {k}), with no occluder or image "
            f"border near: {w.facing}"
        )


#: A frame whose surface slid along itself faster than this (median over the visible tracked
#: points of the tangential part of their move, in grid spacings √(area / vertices) of the
#: retrieved mesh per frame) is counted; :data:`SLIDE_FRAMES` such frames in a row are
#: reported. Measured (`tcmap map`, 640×480, default nodes): a sheet slid 17 cm over 20 frames
#: (with or without an occluder entering, or growing out of view) 0.9–1.5 in 8–11 frames in a
#: row, its tracking median 0.045–0.052 √area behind the material (p90 0.11–0.13) against
#: ≤ 0.03 elsewhere; the fast bend (16 frames) 6–7 in a row (tracking median 0.017–0.020 but
#: p90 0.078–0.081 and drift 0.06–0.09 at the last frame); every correct run at most 2 in a
#: row (the U closing, the sheet under a plate; 0 on the others, up to 0.7 there). Margin: 3
#: frames above the correct runs, 1 below the fast bend, 3 below the slides. The lag follows
#: the spacing: at --nodes 2000 the sheet under a plate went 9 in a row and tracked 0.040
#: behind (0.017 at the default), so the unit is the spacing, not millimetres.
SLIDE_SPEED = 0.7

#: Consecutive mapped frames above :data:`SLIDE_SPEED` before the run says so.
SLIDE_FRAMES = 5


def slide_speed(res: FrameResult) -> float | None:
    """Median tangential move of the visible tracked points in frame k, in grid spacings.

    Over up to :data:`MEDIAN_POINTS` of them, evenly spread. The move is X(k) − X(k−1) (``res.motion``) without its part along the normal of the
    retrieved face each point lies on; the grid spacing is √(area / vertices) of the
    retrieved mesh. None on the first frame (no move yet) or without visible points.
    """
    visible = res.visible_mask
    if res.motion is None or not visible.any():
        return None
    mesh = res.retrieved
    rows = _spread(visible)
    n, _ = _face_normals(mesh, res.track_vertices[rows])
    m = res.motion[rows]
    # |m − (m·n̂) n̂|² = |m|² − (m·n)² / |n|²
    mn = np.einsum("md,md->m", m, n)
    along = np.einsum("md,md->m", m, m) - mn * mn / np.maximum(np.einsum("md,md->m", n, n), 1e-300)
    spacing = float(np.sqrt(mesh.area / max(mesh.n_vertices, 1)))
    return float(np.sqrt(max(_median(along), 0.0))) / spacing if spacing > 0 else None


class SlideSpeedCheck(_FrameValues):
    """:func:`slide_speed` per mapped frame (``summary.json`` ``slide_speed``)."""

    def __init__(self, words: Wording = MAP_WORDING) -> None:
        super().__init__(SLIDE_SPEED, words)
        self._run: list[int] = []  # the current streak of frames above the threshold
        self.longest: list[int] = []  # the longest streak

    def add(self, k: int, value: float | None) -> None:
        """The value of mapped frame ``k``; a frame at or below the threshold ends a streak."""
        super().add(k, value)
        if value is not None and value > self.threshold:
            self._run.append(k)
            if len(self._run) > len(self.longest):
                self.longest = list(self._run)
        elif value is not None:
            self._run = []

    def summary(self) -> dict[str, Any]:
        """Threshold, largest speed, flagged frames, every frame's speed, the longest streak."""
        return {**self._summary(), "min_frames": SLIDE_FRAMES, "longest_run": len(self.longest)}

    def warning(self) -> str:
        """One line when :data:`SLIDE_FRAMES` or more frames in a row are fast, else ''."""
        if len(self.longest) < SLIDE_FRAMES:
            return ""
        fast = [v for k, v in self.flagged if k in set(self.longest)]
        lo, hi = f"{min(fast):.1f}", f"{max(fast):.1f}"
        w = self.words
        return (
            f"in {len(self.longest)} consecutive {w.unit}(s) ({listed(self.longest)}) the "
            f"surface slid along itself by {lo if lo == hi else f'{lo}–{hi}'} mesh grid spacings "
            f"per {w.one} (above {SLIDE_SPEED}): {w.slide}"
        )


class RunChecks:
    """The checks of one mapping run, fed each mapped frame's result.

    ``whole_target``: the target is a mesh of the whole object (a file), not a recording's
    frame or a camera view (see :class:`SurfaceAreaCheck`). ``words``: how the lines name the
    frames and the consequences (:data:`MAP_WORDING`, :data:`CONTROL_WORDING`).

    ``summary()`` gives their ``summary.json`` blocks, ``warnings()`` their lines and
    ``newly_fired()`` the lines of the checks that fired with the last frame added.
    ``segmentation``: () → the perception's block (``Perceiver.describe()``), whose object
    choice's doubt then comes first among the lines (for ``tcmap control``; ``tcmap map``
    says it with its source).
    """

    def __init__(
        self,
        target_area: float,
        whole_target: bool = True,
        words: Wording = MAP_WORDING,
        segmentation: Callable[[], Mapping[str, Any]] | None = None,
    ) -> None:
        self.target_area = target_area  # m², of the target mesh the frames are mapped to
        # The perception's block (``Perceiver.describe``: the colour in use and the object
        # choice), for a run whose own output has no other place for it (``tcmap control``):
        # the choice's doubt is then the first line, and the block goes into the summary.
        self._segmentation = segmentation
        # frames whose surface is larger than the target: only against a whole object's mesh
        self.surface = SurfaceAreaCheck(whole_target, words)
        self.hidden = HiddenShareCheck(words)  # frames where most points are carried
        self.facing = HiddenFacingCheck(words)  # points lost with nothing there to hide them
        # the surface sliding faster than the tracking follows
        self.slide = SlideSpeedCheck(words)
        self._fired: set[int] = set()  # indices into warnings()' order of those already said

    def add(self, k: int, res: FrameResult) -> None:
        """Mapped frame ``k`` (recording frame number) and the mapper's result for it."""
        visible = res.visible_mask
        if self.surface.applies:
            self.surface.add(k, res.retrieved.area / self.target_area)
        self.hidden.add(k, 1.0 - np.count_nonzero(visible) / len(visible) if len(visible) else 0.0)
        self.facing.add_frame(k, res.retrieved, visible, res.track_vertices)
        self.slide.add(k, slide_speed(res))

    def summary(self) -> dict[str, Any]:
        """The ``surface_area``, ``hidden_share``, ``hidden_facing`` and ``slide_speed`` blocks.

        With ``segmentation`` given, also ``segmentation`` (the perception's block).
        """
        out: dict[str, Any] = {
            "surface_area": self.surface.summary(),
            "hidden_share": self.hidden.summary(),
            "hidden_facing": self.facing.summary(),
            "slide_speed": self.slide.summary(),
        }
        if self._segmentation is not None:
            out["segmentation"] = dict(self._segmentation())
        return out

    def warnings(self) -> list[str]:
        """The checks' lines, in that order ([] when none fired)."""
        return [line for line in self._lines() if line]

    def _lines(self) -> list[str]:
        seg = self._segmentation() if self._segmentation is not None else {}
        doubt = str((seg.get("choice") or {}).get("doubt") or "")
        return [doubt, self.surface.warning(), self.facing.warning(),
                self.hidden.warning(), self.slide.warning()]  # fmt: skip

    def newly_fired(self) -> list[str]:
        """The lines of the checks that fire now and did not before (each check once a run).

        For a live run: called after each :meth:`add`, it names a check the frame it first
        fires, with the frames so far; :meth:`warnings` at the end has the whole run.
        """
        new = [(i, line) for i, line in enumerate(self._lines()) if line and i not in self._fired]
        self._fired.update(i for i, _ in new)
        return [line for _, line in new]
