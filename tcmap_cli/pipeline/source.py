"""Where the per-frame meshes come from: a recording (perceived on the fly) or an ingest folder.

Both yield :class:`SourceFrame` values, one per recording frame, with either a mesh or the
reason it has none, so the run loop does not care which it reads.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tcmap_cli.errors import FrameSkipped, InputError, RecordingError
from tcmap_cli.mesh import Mesh

if TYPE_CHECKING:
    from tcmap_cli.perception import MeshOptions, SegmentOptions
    from tcmap_cli.spectral import SpectralBasis

__all__ = [
    "FrameBasis",
    "FrameSource",
    "IngestFolderSource",
    "RecordingOptions",
    "RecordingSource",
    "SourceFrame",
    "is_ingest_folder",
    "open_frame_source",
]


@dataclass(frozen=True, eq=False)
class FrameBasis:
    """A frame mesh's eigenbasis, solved by the producer ahead of the mapper.

    Attributes
    ----------
    basis : ``frame_basis(mesh, options, prev)`` (:func:`tcmap_cli.mapping.frame_basis`).
    after_k : the ``k`` of the frame whose mesh and basis it was warm-started from (None: solved
        cold, as for the first mapped frame); valid only if that is the mapper's previous frame.
    ms : wall time of the solve, ms.
    """

    basis: SpectralBasis
    after_k: int | None
    ms: float


@dataclass(frozen=True, eq=False)
class SourceFrame:
    """One recording frame as the mapper sees it.

    Attributes
    ----------
    k : int, the frame's 0-based index in the recording (pair index).
    stamp : float, s, header stamp of the colour image.
    mesh : the retrieved (visible-surface) mesh, metres, camera optical frame; None if skipped.
    reason : why there is no mesh ("" when there is one).
    timings_ms : stage -> ms ("read", "segment", "mesh").
    frame_id : the camera optical frame's name.
    basis : the mesh's eigenbasis if a producer solved it ahead, else None.
    coverage : share of the object's mask the mesh covers
        (:func:`~tcmap_cli.perception.frame_coverage`), None where unknown (an ingest folder
        written before ingest recorded it in frames.csv).
    """

    k: int
    stamp: float
    mesh: Mesh | None
    reason: str = ""
    timings_ms: dict[str, float] = field(default_factory=dict)
    frame_id: str = ""
    basis: FrameBasis | None = None
    coverage: float | None = None


@dataclass(frozen=True)
class RecordingOptions:
    """How to open a recording (the options of ``tcmap ingest``; None = automatic)."""

    color_topic: str | None = None
    depth_topic: str | None = None
    info_topic: str | None = None
    intrinsics: str | None = None
    depth_scale: float | None = None
    pair_tolerance: float = 0.02


class FrameSource:
    """Base of the frame sources: ``frames()``, ``describe()``, ``n_frames``, context manager."""

    path: Path

    def frames(self) -> Iterator[SourceFrame]:  # pragma: no cover - interface
        """Yield every frame in order."""
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:  # pragma: no cover - interface
        """JSON-able description: kind, path, streams, options."""
        raise NotImplementedError

    @property
    def n_frames(self) -> int | None:
        """Upper bound on the number of frames, for progress bars (None = unknown)."""
        return None

    def close(self) -> None:
        """Release files."""

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class RecordingSource(FrameSource):
    """Frames of a recording, segmented and meshed as ``tcmap ingest`` does.

    One :class:`~tcmap_cli.perception.Perceiver` chooses (or checks) the object colour on the
    first frame with depth and keeps it for all frames; ``force`` goes on with a
    background-like mask.
    """

    def __init__(
        self,
        path: Path,
        rec_opts: RecordingOptions,
        seg_opts: SegmentOptions,
        mesh_opts: MeshOptions,
        force: bool = False,
    ) -> None:
        from tcmap_cli.io import open_recording
        from tcmap_cli.perception import Perceiver
        from tcmap_cli.perception.motion import later_frames

        self.path = Path(path)
        self.recording = open_recording(
            path,
            color_topic=rec_opts.color_topic,
            depth_topic=rec_opts.depth_topic,
            info_topic=rec_opts.info_topic,
            intrinsics=rec_opts.intrinsics,
            depth_scale=rec_opts.depth_scale,
            pair_tolerance=rec_opts.pair_tolerance,
        )
        recording = self.recording
        self.perceiver = Perceiver(seg_opts, mesh_opts, force=force, where=str(self.path),
                                   later=lambda frame: later_frames(recording, frame))  # fmt: skip
        self.mesh_opts = mesh_opts

    @property
    def n_frames(self) -> int | None:
        """Colour messages in the recording."""
        return self.recording.n_color

    def frames(self) -> Iterator[SourceFrame]:
        """Decode, segment and mesh each frame (skipped frames carry the reason)."""
        from tcmap_cli.perception import frame_coverage, mesh_from_depth

        it = iter(self.recording.frames())
        while True:
            t0 = time.perf_counter()
            frame = next(it, None)
            if frame is None:
                return
            t1 = time.perf_counter()
            times = {"read": 1e3 * (t1 - t0)}
            try:
                mask = self.perceiver.segment(frame)
                t2 = time.perf_counter()
                times["segment"] = 1e3 * (t2 - t1)
                mesh = mesh_from_depth(frame, mask, self.mesh_opts)
            except FrameSkipped as skip:
                times.setdefault("segment", 1e3 * (time.perf_counter() - t1))
                yield SourceFrame(
                    frame.index, frame.stamp, None, skip.reason, times, frame.frame_id
                )
                continue
            times["mesh"] = 1e3 * (time.perf_counter() - t2)
            cover = frame_coverage(mesh, frame, mask)
            yield SourceFrame(frame.index, frame.stamp, mesh, "", times, frame.frame_id,
                              coverage=cover)  # fmt: skip

    def describe(self) -> dict[str, Any]:
        """The recording's description (streams, topics) and the perception options used."""
        from dataclasses import asdict

        desc = self.recording.describe()
        seg = self.perceiver.describe()
        return {
            "kind": "recording",
            "path": str(self.path),
            "container": desc["container"],
            "streams": desc["streams"],
            "duration_s": desc["duration_s"],
            "truncated": desc["truncated"],
            "segmentation": seg,
            "meshing": asdict(self.mesh_opts),
        }

    def close(self) -> None:
        """Close the recording."""
        self.recording.close()


def is_ingest_folder(path: Path) -> bool:
    """True for a ``tcmap ingest`` output folder (frames.csv + ingest.json)."""
    return path.is_dir() and (path / "frames.csv").is_file() and (path / "ingest.json").is_file()


class IngestFolderSource(FrameSource):
    """The meshes of a ``tcmap ingest`` output folder (``frame_NNNNNN.ply`` + ``frames.csv``)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        try:
            with (self.path / "frames.csv").open(newline="") as fh:
                self.rows = list(csv.DictReader(fh))
            self.meta = json.loads((self.path / "ingest.json").read_text())
        except (OSError, ValueError) as err:
            msg = f"{self.path}: cannot read the ingest folder: {err}"
            raise RecordingError(msg) from err
        need = {"k", "stamp", "status", "reason"}
        if self.rows and not need <= set(self.rows[0]):
            msg = f"{self.path / 'frames.csv'}: expected columns {sorted(need)}"
            raise RecordingError(msg)

    @property
    def n_frames(self) -> int | None:
        """Rows of frames.csv."""
        return len(self.rows)

    def frames(self) -> Iterator[SourceFrame]:
        """Load each meshed frame's PLY; skipped frames carry ingest's reason.

        Each frame's mask coverage is the one ingest recorded (None in an older folder).

        Raises
        ------
        RecordingError
            A row's ``k``, ``stamp`` or ``mask_coverage`` is not a number.
        """
        from tcmap_cli.io import load_mesh

        for row in self.rows:
            try:
                k, stamp = int(row["k"]), float(row["stamp"])
            except ValueError as err:
                msg = f"{self.path / 'frames.csv'}: bad row {row}: {err}"
                raise RecordingError(msg) from err
            if row["status"] != "ok":
                yield SourceFrame(k, stamp, None, row["reason"] or row["status"])
                continue
            cover = self._coverage(row)
            t0 = time.perf_counter()
            mesh = load_mesh(self.path / f"frame_{k:06d}.ply")
            yield SourceFrame(k, stamp, mesh, "", {"read": 1e3 * (time.perf_counter() - t0)},
                              coverage=cover)  # fmt: skip

    def _coverage(self, row: dict[str, str]) -> float | None:
        """The row's ``mask_coverage`` (None: a folder written before ingest recorded it)."""
        cell = (row.get("mask_coverage") or "").strip()
        if not cell:
            return None
        try:
            cover = float(cell)
        except ValueError:
            cover = math.nan
        if not 0.0 <= cover < math.inf:
            msg = (
                f"{self.path / 'frames.csv'}: frame {row['k']}: mask_coverage {cell!r} is not "
                "a number >= 0"
            )
            raise RecordingError(msg)
        return cover

    def describe(self) -> dict[str, Any]:
        """The ingest folder and the recording description ingest stored."""
        rec = self.meta.get("recording", {})
        return {
            "kind": "ingest folder",
            "path": str(self.path),
            "container": rec.get("container"),
            "streams": rec.get("streams"),
            "recording": rec.get("path"),
            "segmentation": self.meta.get("segmentation"),
            "meshing": self.meta.get("meshing"),
        }


def open_frame_source(
    path: str | os.PathLike[str],
    rec_opts: RecordingOptions | None = None,
    seg_opts: SegmentOptions | None = None,
    mesh_opts: MeshOptions | None = None,
    force: bool = False,
) -> FrameSource:
    """Open a recording (any container ingest reads) or an ingest output folder.

    ``force``: go on when the object mask looks like background (see ``Perceiver``).

    Raises
    ------
    InputError
        The path does not exist.
    RecordingError
        Unreadable recording or folder.
    """
    from tcmap_cli.perception import MeshOptions, SegmentOptions

    path = Path(path)
    if not path.exists():
        msg = f"{path}: no such recording"
        raise InputError(msg)
    if is_ingest_folder(path):
        return IngestFolderSource(path)
    seg = seg_opts if seg_opts is not None else SegmentOptions()
    return RecordingSource(
        path, rec_opts or RecordingOptions(), replace(seg), mesh_opts or MeshOptions(), force
    )
