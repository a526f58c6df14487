"""The export contract of ``tcmap map``: ``maps.npz``, ``frames.csv`` and ``summary.json``.

Layout of an output folder::

    OUT/maps.npz      one row per MAPPED frame (K rows), arrays below
    OUT/frames.csv    one row per RECORDING frame, mapped or skipped (with the reason)
    OUT/summary.json  inputs, options, versions, streams, frame counts, timings, scores

``maps.npz`` (load with ``numpy.load``; K mapped frames, M tracked points, N target vertices):

============== ==================== =========================================================
array          shape, dtype         meaning
============== ==================== =========================================================
stamp          (K,) float64         s, header stamp of the frame's colour image
frame_index    (K,) int64           the frame's ``k`` in frames.csv (0-based recording frame)
tracked_points (K, M, 3) float64    m, camera optical frame: X(k)
target_index   (K, M) int64         Π(k): target vertex matched to each tracked point
error          (K, M, 3) float64    m: E(k) = X(k) − Y[Π(k)] (paper eq. 21)
error_norm     (K,) float64         m: ‖e(k)‖ (eq. 22)
point_error    (K, M) float64       m: ‖E(k)[m]‖ per tracked point
n_retrieved    (K,) int64           M_ret(k), vertices of the frame's retrieved mesh
target_vertices (N, 3) float64      m, camera optical frame: Y
target_faces   (F, 3) int64         the target's triangles
fmap           (K, I_max, J_max)    float64, C(I_max, k) zero-padded to the largest J
fmap_cols      (K,) int64           J of each frame's C (columns before the zero padding)
visible        (K, M) bool          False where the tracked point's material was not on the
                                    retrieved surface: carried by the smooth displacement
                                    field, its row of X, Π, E is an estimate, not a measurement
============== ==================== =========================================================

Every file is written to a temporary sibling and renamed over the destination
(:func:`~tcmap_cli.io.atomic.atomic_path`), and :class:`MapExport` rewrites ``maps.npz`` and
``frames.csv`` every ``flush_every_s`` seconds (or ten times as long as the last rewrite took,
whichever is longer), so an interrupted or crashed run leaves
complete, loadable files holding the frames done up to the last flush (the caller flushes once
more on the way out).
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import InputError
from tcmap_cli.io.atomic import atomic_path
from tcmap_cli.mesh import Mesh

__all__ = [
    "CSV_FIELDS",
    "MAPS_ARRAYS",
    "TIMING_STAGES",
    "FrameRow",
    "MapExport",
    "MappedFrame",
    "write_json",
]

#: Stages whose wall time (ms) frames.csv reports, as ``<stage>_ms`` columns.
TIMING_STAGES = ("read", "segment", "mesh", "basis", "icp", "track", "map", "export", "total")
CSV_FIELDS = (
    "k",
    "stamp",
    "status",
    "reason",
    "n_retrieved",
    "error_norm",
    "mean_point_error",
    *(f"{s}_ms" for s in TIMING_STAGES),
)
#: Arrays of maps.npz, in the order written.
MAPS_ARRAYS = (
    "stamp",
    "frame_index",
    "tracked_points",
    "target_index",
    "error",
    "error_norm",
    "point_error",
    "n_retrieved",
    "target_vertices",
    "target_faces",
    "fmap",
    "fmap_cols",
    "visible",
)


@dataclass(frozen=True)
class FrameRow:
    """One row of ``frames.csv``.

    Attributes
    ----------
    k : int, the recording frame (0-based pair index).
    stamp : float, s, header stamp of the colour image.
    status : "mapped" or "skipped".
    reason : why a frame was skipped ("" when mapped).
    n_retrieved : M_ret(k), 0 when no mesh.
    error_norm : ‖e(k)‖ m (NaN when skipped).
    mean_point_error : mean over tracked points of ‖E(k)[m]‖, m (NaN when skipped).
    timings_ms : stage -> wall time in ms (stages of :data:`TIMING_STAGES`; missing = blank).
    """

    k: int
    stamp: float
    status: str
    reason: str = ""
    n_retrieved: int = 0
    error_norm: float = math.nan
    mean_point_error: float = math.nan
    timings_ms: dict[str, float] = field(default_factory=dict)

    def cells(self) -> list[str]:
        """The CSV cells, in :data:`CSV_FIELDS` order."""

        def num(x: float, fmt: str) -> str:
            return "" if x is None or not math.isfinite(x) else format(x, fmt)

        return [
            str(self.k),
            f"{self.stamp:.9f}",
            self.status,
            self.reason,
            str(self.n_retrieved),
            num(self.error_norm, ".6g"),
            num(self.mean_point_error, ".6g"),
            *(num(self.timings_ms.get(s, math.nan), ".3f") for s in TIMING_STAGES),
        ]


@dataclass(frozen=True, eq=False)
class MappedFrame:
    """The arrays of one mapped frame (a row of ``maps.npz``).

    Attributes
    ----------
    k : int, recording frame. stamp : float, s.
    tracked_points : X(k) (M, 3) float64, m, camera optical frame.
    target_index : Π(k) (M,) int64 into the target vertices.
    error : E(k) (M, 3) float64, m.
    n_retrieved : int, M_ret(k).
    fmap : C(I_max, k) (I_max, J) float64.
    visible : (M,) bool, measured (True) or carried hidden (False) rows; None = all visible.
    """

    k: int
    stamp: float
    tracked_points: NDArray[np.float64]
    target_index: NDArray[np.int64]
    error: NDArray[np.float64]
    n_retrieved: int
    fmap: NDArray[np.float64]
    visible: NDArray[np.bool_] | None = None

    @property
    def point_error(self) -> NDArray[np.float64]:
        """(M,) float64, m: ‖E(k)[m]‖."""
        return np.linalg.norm(self.error, axis=1)

    @property
    def error_norm(self) -> float:
        """‖e(k)‖, m."""
        return float(np.linalg.norm(self.error))


def write_json(path: str | os.PathLike[str], data: dict[str, Any]) -> Path:
    """Write ``data`` as indented JSON, atomically; NaN/inf become null."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n")
    return path


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, Path):
        return str(x)
    return x


class MapExport:
    """Accumulates frames and writes ``maps.npz`` + ``frames.csv`` (incrementally, atomically).

    Parameters
    ----------
    out_dir : the output folder (created).
    target : the target mesh the indices refer to (Y, its faces).
    flush_every_s : rewrite the files when this many seconds passed since the last write
        (0 = after every frame), or 10× the last rewrite's duration if longer.
    """

    def __init__(
        self, out_dir: str | os.PathLike[str], target: Mesh, *, flush_every_s: float = 2.0
    ) -> None:
        self.out_dir = Path(out_dir)
        if self.out_dir.exists() and not self.out_dir.is_dir():
            msg = f"{self.out_dir}: exists and is not a folder"
            raise InputError(msg)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.target = target
        self.flush_every_s = flush_every_s
        self.rows: list[FrameRow] = []
        self.frames: list[MappedFrame] = []
        self._last_flush = time.monotonic()
        self._dirty = False
        #: total wall time spent rewriting the files, s (not part of any frame's ``export_ms``)
        self.flush_s = 0.0
        self.n_flushes = 0
        self._last_flush_s = 0.0

    @property
    def maps_path(self) -> Path:
        """OUT/maps.npz."""
        return self.out_dir / "maps.npz"

    @property
    def csv_path(self) -> Path:
        """OUT/frames.csv."""
        return self.out_dir / "frames.csv"

    def add(self, row: FrameRow, frame: MappedFrame | None = None) -> None:
        """Record one recording frame (``frame`` given when it was mapped); flush when due."""
        if frame is not None:
            if self.frames and frame.tracked_points.shape != self.frames[0].tracked_points.shape:
                msg = (
                    f"tracked points changed shape: {frame.tracked_points.shape} after "
                    f"{self.frames[0].tracked_points.shape} (M is fixed after frame 1)"
                )
                raise ValueError(msg)
            self.frames.append(frame)
        self.rows.append(row)
        self._dirty = True
        # Rewriting grows with K: keep it under ~10 % of the run by spacing flushes out.
        due = max(self.flush_every_s, 10.0 * self._last_flush_s) if self.flush_every_s else 0.0
        if time.monotonic() - self._last_flush >= due:
            self.flush()

    def arrays(self) -> dict[str, NDArray[Any]]:
        """The maps.npz arrays of the frames so far (K = 0 gives empty arrays)."""
        fr = self.frames
        m = fr[0].tracked_points.shape[0] if fr else 0
        i_max = fr[0].fmap.shape[0] if fr else 0
        cols = np.array([f.fmap.shape[1] for f in fr], dtype=np.int64)
        j_max = int(cols.max()) if fr else 0
        fmap = np.zeros((len(fr), i_max, j_max))
        for i, f in enumerate(fr):  # K small copies; the padding differs per frame
            fmap[i, :, : f.fmap.shape[1]] = f.fmap
        err = np.array([f.error for f in fr], dtype=np.float64).reshape(len(fr), m, 3)
        return {
            "stamp": np.array([f.stamp for f in fr], dtype=np.float64),
            "frame_index": np.array([f.k for f in fr], dtype=np.int64),
            "tracked_points": np.array([f.tracked_points for f in fr], dtype=np.float64).reshape(
                len(fr), m, 3
            ),
            "target_index": np.array([f.target_index for f in fr], dtype=np.int64).reshape(
                len(fr), m
            ),
            "error": err,
            "error_norm": np.sqrt(np.einsum("kmd,kmd->k", err, err)),
            "point_error": np.linalg.norm(err, axis=2),
            "n_retrieved": np.array([f.n_retrieved for f in fr], dtype=np.int64),
            "target_vertices": np.asarray(self.target.vertices, dtype=np.float64),
            "target_faces": np.asarray(self.target.faces, dtype=np.int64),
            "fmap": fmap,
            "fmap_cols": cols,
            "visible": np.array(
                [np.ones(m, dtype=bool) if f.visible is None else f.visible for f in fr],
                dtype=bool,
            ).reshape(len(fr), m),
        }

    def flush(self) -> None:
        """Rewrite maps.npz and frames.csv with every frame so far (each atomically)."""
        t0 = time.perf_counter()
        arrays = self.arrays()
        with atomic_path(self.maps_path) as tmp, tmp.open("wb") as fh:
            np.savez(fh, **arrays)
        with atomic_path(self.csv_path) as tmp, tmp.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(CSV_FIELDS)
            writer.writerows(r.cells() for r in self.rows)
        self._last_flush = time.monotonic()
        self._dirty = False
        self._last_flush_s = time.perf_counter() - t0
        self.flush_s += self._last_flush_s
        self.n_flushes += 1

    def close(self) -> None:
        """Final flush (if anything is new since the last one)."""
        if self._dirty or not self.maps_path.exists():
            self.flush()
