"""``tcmap ingest``: a recording in, one mesh per frame out.

Output folder layout::

    DIR/frame_000000.ply   mesh of frame k (metres, camera optical frame; vertex colours from the
                           image), for frames that meshed
    DIR/mask_000000.png    with save_masks: the segmentation mask (255 = object), every frame
    DIR/frames.csv         k, stamp, n_vertices, n_faces, mask_pixels, status, reason,
                           mask_coverage (the share of the mask the mesh covers, empty for a
                           skipped frame; folders written before it have no such column)
    DIR/ingest.json        the recording description, options, object colour, pairing counts
                           and ``mask_coverage`` (:meth:`CoverageCheck.summary`)

The folder is written as a temporary sibling and renamed into place at the end, so an
interrupted or failed run never leaves a half-written result, and an existing folder is
replaced only with ``overwrite`` and only after the new one is complete.
"""

from __future__ import annotations

import csv
import json
import logging
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import FrameSkipped, OutputError, PerceptionError, RecordingError
from tcmap_cli.io.frames import RgbdFrame
from tcmap_cli.io.mesh_io import save_mesh
from tcmap_cli.io.output import make_folder, publish_folder
from tcmap_cli.io.pairing import PairingStats
from tcmap_cli.io.recording import Recording
from tcmap_cli.mesh import Mesh
from tcmap_cli.perception.choice import ObjectChoice, choose_object
from tcmap_cli.perception.coverage import CoverageCheck, frame_coverage
from tcmap_cli.perception.meshing import MeshOptions, mesh_from_depth
from tcmap_cli.perception.motion import later_frames
from tcmap_cli.perception.pipeline import Perceiver
from tcmap_cli.perception.segmentation import SegmentOptions, lab_to_hex, mask_from_match

__all__ = [
    "FrameRecord",
    "IngestSummary",
    "check_output_dir",
    "describe_recording",
    "first_frame_choice",
    "ingest_recording",
]

#: ``mask_coverage`` last: readers of the older seven columns by position keep working.
CSV_FIELDS = (
    "k", "stamp", "n_vertices", "n_faces", "mask_pixels", "status", "reason", "mask_coverage",
)  # fmt: skip


@dataclass(frozen=True)
class FrameRecord:
    """One row of ``frames.csv``: frame index, stamp (s), mesh size, mask pixels, ok/skipped.

    ``mask_coverage``: share of the mask the mesh covers
    (:func:`~tcmap_cli.perception.coverage.frame_coverage`), None for a skipped frame.
    """

    k: int
    stamp: float
    n_vertices: int
    n_faces: int
    mask_pixels: int
    status: str
    reason: str
    mask_coverage: float | None = None

    def row(self) -> list[str | int]:
        """The ``frames.csv`` cells, in :data:`CSV_FIELDS` order."""
        cover = "" if self.mask_coverage is None else f"{self.mask_coverage:.6f}"
        return [self.k, f"{self.stamp:.9f}", self.n_vertices, self.n_faces, self.mask_pixels,
                self.status, self.reason, cover]  # fmt: skip


@dataclass(frozen=True)
class IngestSummary:
    """Result of :func:`ingest_recording`.

    Attributes
    ----------
    out_dir : Path. n_frames, n_meshed, n_skipped : int.
    color_lab : (L*, a*, b*) object colour used. pairing : PairingStats.
    median_ms : float, milliseconds, median segment + mesh time per frame.
    """

    out_dir: Path
    n_frames: int
    n_meshed: int
    n_skipped: int
    color_lab: tuple[float, float, float]
    pairing: PairingStats
    median_ms: float


def check_output_dir(out_dir: Path, overwrite: bool) -> None:
    """Refuse an existing non-empty output (without ``overwrite``) or a file in its place."""
    if out_dir.exists() and not out_dir.is_dir():
        msg = f"{out_dir}: exists and is not a folder"
        raise OutputError(msg)
    if out_dir.is_dir() and any(out_dir.iterdir()) and not overwrite:
        msg = f"{out_dir}: output folder exists and is not empty (use --overwrite)"
        raise OutputError(msg)


def _vertex_colors(frame: RgbdFrame, mesh: Mesh) -> NDArray[np.uint8]:
    """(n, 3) uint8 RGB of the pixel each vertex was back-projected from."""
    k = frame.intrinsics
    x, y, z = mesh.vertices.T
    u = np.clip(np.rint(k.fx * x / z + k.cx).astype(np.int64), 0, frame.width - 1)
    v = np.clip(np.rint(k.fy * y / z + k.cy).astype(np.int64), 0, frame.height - 1)
    return frame.color[v, u]


def _ingest_frame(
    perceiver: Perceiver,
    frame: RgbdFrame,
    mesh_opts: MeshOptions,
    tmp: Path,
    save_masks: bool,
) -> tuple[FrameRecord, float | None]:
    """Segment and mesh one frame into ``tmp``: its record and its ms (None when skipped)."""
    t0 = time.perf_counter()
    n_mask = 0
    try:
        mask = perceiver.segment(frame)
        n_mask = int(mask.sum())
        if save_masks:
            cv2.imwrite(str(tmp / f"mask_{frame.index:06d}.png"), mask.view("u1") * 255)
        mesh = mesh_from_depth(frame, mask, mesh_opts)
    except FrameSkipped as skip:
        return FrameRecord(frame.index, frame.stamp, 0, 0, n_mask, "skipped", skip.reason), None
    ms = 1e3 * (time.perf_counter() - t0)
    save_mesh(tmp / f"frame_{frame.index:06d}.ply", mesh, vertex_colors=_vertex_colors(frame, mesh))
    cover = frame_coverage(mesh, frame, mask)
    rec = FrameRecord(frame.index, frame.stamp, mesh.n_vertices, mesh.n_faces, n_mask, "ok", "",
                      cover)  # fmt: skip
    return rec, ms


def ingest_recording(
    recording: Recording,
    out_dir: str | os.PathLike[str],
    seg_opts: SegmentOptions,
    mesh_opts: MeshOptions,
    *,
    save_masks: bool = False,
    overwrite: bool = False,
    force: bool = False,
    on_frame: Callable[[FrameRecord], None] | None = None,
) -> IngestSummary:
    """Segment and mesh every frame of a recording and write the results (layout above).

    The object colour is chosen (or, given, checked) on the first frame with depth by a
    :class:`~tcmap_cli.perception.pipeline.Perceiver` and kept for all frames; the choice, its
    score and the candidates go into ``ingest.json``. Each meshed frame's mask coverage goes into
    ``frames.csv`` (a later ``tcmap map`` of the folder reports it as when perceiving the
    recording); frames below :data:`~tcmap_cli.perception.coverage.LOW_COVERAGE` end the run
    with one warning line (:meth:`CoverageCheck.warning`), after the object choice's doubt.

    Parameters
    ----------
    recording : Recording from :func:`~tcmap_cli.io.open_recording`.
    out_dir : the output folder.
    seg_opts, mesh_opts : perception settings.
    save_masks : bool, also write each mask as a PNG.
    overwrite : bool, replace an existing non-empty ``out_dir``.
    force : bool, go on when the object mask looks like background.
    on_frame : called after each frame (progress reporting).

    Raises
    ------
    OutputError
        ``out_dir`` exists without ``overwrite``.
    RecordingError
        Unreadable messages, or no colour/depth pair in the recording.
    PerceptionError
        No frame gave a mesh (the first frame's reason, e.g. a depth problem, is named).
    ObjectChoiceError
        The object mask looks like background or nothing object-like is visible (not with
        ``force``); the message lists the candidate colours.
    """
    out_dir = Path(out_dir)
    check_output_dir(out_dir, overwrite)
    make_folder(out_dir.parent)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.tmp-", dir=out_dir.parent))
    stats = PairingStats()
    n_ok = 0
    times: list[float] = []
    first_reason = ""
    records = 0
    coverage = CoverageCheck(
        "meshed frame",
        "those meshes hold a part of the object and maps made from them are likely wrong",
    )
    try:
        with (tmp / "frames.csv").open("w", newline="") as fcsv:
            writer = csv.writer(fcsv)
            writer.writerow(CSV_FIELDS)
            perceiver = Perceiver(seg_opts, mesh_opts, force=force, where=str(recording.path),
                                  later=lambda f: later_frames(recording, f))  # fmt: skip
            for frame in recording.frames(stats):
                rec, ms = _ingest_frame(perceiver, frame, mesh_opts, tmp, save_masks)
                if ms is None:
                    first_reason = first_reason or f"frame {frame.index}: {rec.reason}"
                else:
                    times.append(ms)
                    n_ok += 1
                coverage.add(rec.k, rec.mask_coverage)
                writer.writerow(rec.row())
                records += 1
                if on_frame is not None:
                    on_frame(rec)
        if records == 0:
            msg = (
                f"{recording.path}: no colour/depth pair within {recording.pair_tolerance} s "
                f"({stats.color} colour, {stats.depth} depth messages)"
            )
            raise RecordingError(msg)
        if n_ok == 0:
            msg = f"{recording.path}: none of the {records} frames gave a mesh ({first_reason})"
            raise PerceptionError(msg)
        seg_opts = perceiver.seg_opts
        assert seg_opts.color_lab is not None
        meta: dict[str, Any] = {
            "recording": recording.describe(),
            "segmentation": perceiver.describe(),
            "meshing": asdict(mesh_opts),
            "pairing": asdict(stats),
            "frames": records,
            "meshed": n_ok,
            "mask_coverage": coverage.summary(),
        }
        (tmp / "ingest.json").write_text(json.dumps(meta, indent=2) + "\n")
        publish_folder(tmp, out_dir)
        doubt = perceiver.choice.doubt if perceiver.choice is not None else ""
        for line in (doubt, coverage.warning()):  # as map/compare end (run_warnings)
            if line:
                logging.getLogger(__name__).warning("%s", line)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    times.sort()
    median = times[len(times) // 2] if times else 0.0
    return IngestSummary(out_dir, records, n_ok, records - n_ok, seg_opts.color_lab, stats, median)


def first_frame_choice(
    recording: Recording, seg_opts: SegmentOptions
) -> tuple[RgbdFrame | None, ObjectChoice | None, str]:
    """The first frame, the object choice on it and an error ('' if none) — never raises.

    The error says why there is no choice: no colour/depth pair, or a depth problem.
    """
    frame = next(iter(recording.frames(PairingStats())), None)
    if frame is None:
        return None, None, "no colour/depth pair"
    try:
        later = later_frames(recording, frame) if seg_opts.color_lab is None else []
        return frame, choose_object(frame, seg_opts, later), ""
    except PerceptionError as err:
        return frame, None, str(err)


def describe_recording(recording: Recording, seg_opts: SegmentOptions) -> dict[str, Any]:
    """``Recording.describe()`` plus the object choice that ingest would make (``segmentation``).

    ``segmentation`` holds the colour (``color_hex``, ``color_lab``), its first-frame mask
    size, the candidates with their scores (``choice``) and a ``warning`` when ingest would
    refuse the colour or the choice is in doubt (``ObjectChoice.doubt``); ``error`` says why there is no choice at all (no frame, depth problems).
    """
    desc = recording.describe()
    seg: dict[str, Any] = {"source": "--color" if seg_opts.color_lab else "auto (first frame)"}
    frame, choice, error = first_frame_choice(recording, seg_opts)
    if choice is None or frame is None:
        seg["error"] = error
    else:
        seg["choice"] = choice.as_dict()
        if choice.still is not None:
            seg["source"] = "auto (by motion in later frames)"
        seg["intrinsics"] = asdict(frame.intrinsics)
        seg["first_frame_stamp"] = frame.stamp
        seg["tolerance"] = seg_opts.tolerance
        seg["lightness_weight"] = seg_opts.lightness_weight
        if choice.problem:
            seg["warning"] = f"{choice.problem}; {choice.suggestions()}"
        elif choice.doubt:
            seg["warning"] = choice.doubt
        if choice.chosen is not None:
            test = choice.chosen.segment_options(seg_opts)  # the test ingest would segment with
            lab = choice.chosen.color_lab
            lab8 = np.asarray(cv2.cvtColor(frame.color, cv2.COLOR_RGB2Lab), dtype=np.uint8)
            seg.update(
                color_lab=[round(x, 2) for x in lab],
                color_hex=lab_to_hex(lab),
                tolerance=test.tolerance,
                lightness_weight=test.lightness_weight,
                first_frame_mask_pixels=int(mask_from_match(frame, lab8, lab, test).sum()),
            )
    desc["segmentation"] = seg
    return desc
