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

Streaming: :class:`MapExport` keeps at most one chunk of frames in memory. Every
``chunk_frames`` mapped frames, or every ``flush_every_s`` seconds, it appends the chunk to disk
(``OUT/.maps.chunks.*/chunk_NNNNNN.npz``, each written whole) and the new rows to a hidden
``frames.csv`` part, so every byte is written once while running and the memory does not grow
with the recording. :meth:`MapExport.close` (called at the end, and on Ctrl-C or an error)
assembles ``maps.npz`` from the chunks, streaming one chunk at a time into an uncompressed zip,
renames the finished ``frames.csv`` into place and removes the chunks. Every final file is
written to a temporary sibling and renamed over the destination
(:func:`~tcmap_cli.io.atomic.atomic_path`): a reader sees the previous file or the new one,
never half of one. Only a hard kill (power loss, SIGKILL) leaves the hidden parts instead of
``maps.npz``; :func:`assemble_chunks` turns them into the files.

``maps.npz`` is an uncompressed zip, so :func:`load_maps` can memory-map its arrays instead of
reading them (``numpy.load`` reads it as well).
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import shutil
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import InputError
from tcmap_cli.io.atomic import atomic_path
from tcmap_cli.io.npz_stream import load_maps, write_npz_streamed
from tcmap_cli.mesh import Mesh

__all__ = [
    "CSV_FIELDS",
    "MAPS_ARRAYS",
    "PARTS_DIR",
    "TIMING_STAGES",
    "FrameRow",
    "MapExport",
    "MappedFrame",
    "assemble_chunks",
    "load_maps",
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


def skip_kind(reason: str) -> str:
    """The kind of a skip reason, for counting: its text before the first ':' or '('.

    ``"no usable mesh: 12 vertices … (need 30; …)"`` → ``"no usable mesh"``, so reasons that
    differ only by their figures are counted together.
    """
    kind = re.split(r"[:(]", reason, maxsplit=1)[0].strip()
    return kind or reason.strip() or "unknown"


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


#: Hidden folder of a running export: the chunks, the frames.csv part and the target.
PARTS_DIR = ".maps-parts"
#: Per-frame arrays a chunk stores (error_norm and point_error are derived from ``error``).
_CHUNK_ARRAYS = ("stamp", "frame_index", "tracked_points", "target_index", "error",
                 "n_retrieved", "fmap", "fmap_cols")  # fmt: skip


class MapExport:
    """Streams frames to disk in chunks; writes ``maps.npz`` + ``frames.csv`` on :meth:`close`.

    Memory holds at most ``chunk_frames`` mapped frames and a few numbers per recording frame
    (status and stage timings, for the summary), whatever the recording's length.

    Parameters
    ----------
    out_dir : the output folder (created).
    target : the target mesh the indices refer to (Y, its faces).
    flush_every_s : also write the pending chunk when this many seconds passed since the last
        write (0 = after every frame), so a hard kill loses at most that much.
    chunk_frames : mapped frames per chunk (a 500-point frame is ≈ 40 kB).
    """

    def __init__(
        self,
        out_dir: str | os.PathLike[str],
        target: Mesh,
        *,
        flush_every_s: float = 2.0,
        chunk_frames: int = 256,
    ) -> None:
        self.out_dir = Path(out_dir)
        if self.out_dir.exists() and not self.out_dir.is_dir():
            msg = f"{self.out_dir}: exists and is not a folder"
            raise InputError(msg)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.target = target
        self.flush_every_s = flush_every_s
        self.chunk_frames = max(1, int(chunk_frames))
        self.parts = self.out_dir / PARTS_DIR
        if self.parts.exists():  # the leftovers of a killed run in this folder: start anew
            shutil.rmtree(self.parts)
        self.parts.mkdir()
        np.savez(self.parts / "target.npz", vertices=np.asarray(target.vertices, np.float64),
                 faces=np.asarray(target.faces, np.int64))  # fmt: skip
        self._csv = (self.parts / "frames.csv").open("w", newline="")
        csv.writer(self._csv).writerow(CSV_FIELDS)
        self._pending_rows: list[FrameRow] = []
        self._pending: list[MappedFrame] = []
        self._n_chunks = 0
        self._closed = False
        self._last_flush = time.monotonic()
        #: recording frames seen, mapped frames, tracked points per frame (M, 0 before any)
        self.n_rows = 0
        self.n_mapped = 0
        self.n_points = 0
        #: kind of skip reason (:func:`skip_kind`) -> count of skipped frames, and its first
        #: example as "frame k: reason" (bounded by the kinds, not by the recording)
        self.skipped_reasons: Counter[str] = Counter()
        self.skipped_examples: dict[str, str] = {}
        self._timings: list[NDArray[np.float32]] = []  # (c, S) ms of the mapped rows, per flush
        #: total wall time spent writing chunks and assembling, s (not in any ``export_ms``)
        self.flush_s = 0.0
        self.n_flushes = 0

    @property
    def maps_path(self) -> Path:
        """OUT/maps.npz."""
        return self.out_dir / "maps.npz"

    @property
    def csv_path(self) -> Path:
        """OUT/frames.csv."""
        return self.out_dir / "frames.csv"

    def add(self, row: FrameRow, frame: MappedFrame | None = None) -> None:
        """Record one recording frame (``frame`` given when it was mapped); write when due."""
        if frame is not None:
            m = frame.tracked_points.shape[0]
            if self.n_mapped and m != self.n_points:
                msg = (
                    f"tracked points changed shape: {frame.tracked_points.shape} after "
                    f"({self.n_points}, 3) (M is fixed after frame 1)"
                )
                raise ValueError(msg)
            self.n_points = m
            self.n_mapped += 1
            self._pending.append(frame)
        elif row.status != "mapped":
            kind = skip_kind(row.reason)
            self.skipped_reasons[kind] += 1
            self.skipped_examples.setdefault(kind, f"frame {row.k}: {row.reason}")
        self.n_rows += 1
        self._pending_rows.append(row)
        full = len(self._pending) >= self.chunk_frames
        if full or time.monotonic() - self._last_flush >= self.flush_every_s:
            self.flush()

    def timings_ms(self) -> NDArray[np.float32]:
        """(K, S) float32 ms: the :data:`TIMING_STAGES` of every mapped frame written so far.

        NaN where a stage was not timed; after :meth:`close`, every mapped frame.
        """
        if not self._timings:
            return np.zeros((0, len(TIMING_STAGES)), dtype=np.float32)
        return np.concatenate(self._timings)

    def flush(self) -> None:
        """Append the pending frames as one chunk and the pending rows to the CSV part."""
        if self._closed:
            return
        t0 = time.perf_counter()
        if self._pending:
            name = self.parts / f"chunk_{self._n_chunks:06d}.npz"
            chunk: dict[str, Any] = _chunk_arrays(self._pending)  # numpy's stub: **kwds as bool
            with atomic_path(name) as tmp, tmp.open("wb") as fh:
                np.savez(fh, **chunk)
            self._n_chunks += 1
            self._pending = []
        rows, self._pending_rows = self._pending_rows, []
        mapped = [r for r in rows if r.status == "mapped"]
        if mapped:
            t = [[r.timings_ms.get(s, math.nan) for s in TIMING_STAGES] for r in mapped]
            self._timings.append(np.array(t, dtype=np.float32))
        csv.writer(self._csv).writerows(r.cells() for r in rows)
        self._csv.flush()
        self._last_flush = time.monotonic()
        self.flush_s += time.perf_counter() - t0
        self.n_flushes += 1

    def close(self) -> None:
        """Write the last chunk, assemble ``maps.npz``, move ``frames.csv`` in place (once)."""
        if self._closed:
            return
        self.flush()
        self._csv.close()
        self._closed = True
        t0 = time.perf_counter()
        assemble_chunks(self.out_dir)
        self.flush_s += time.perf_counter() - t0


def _chunk_arrays(frames: Sequence[MappedFrame]) -> dict[str, NDArray[Any]]:
    """The per-frame arrays of a chunk (fmap zero-padded to the chunk's largest J)."""
    c = len(frames)
    m = frames[0].tracked_points.shape[0]
    cols = np.array([f.fmap.shape[1] for f in frames], dtype=np.int64)
    fmap = np.zeros((c, frames[0].fmap.shape[0], int(cols.max())))
    for i, f in enumerate(frames):  # c small copies; the padding differs per frame
        fmap[i, :, : f.fmap.shape[1]] = f.fmap
    return {
        "stamp": np.array([f.stamp for f in frames], dtype=np.float64),
        "frame_index": np.array([f.k for f in frames], dtype=np.int64),
        "tracked_points": np.array([f.tracked_points for f in frames], np.float64).reshape(c, m, 3),
        "target_index": np.array([f.target_index for f in frames], np.int64).reshape(c, m),
        "error": np.array([f.error for f in frames], np.float64).reshape(c, m, 3),
        "n_retrieved": np.array([f.n_retrieved for f in frames], dtype=np.int64),
        "fmap": fmap,
        "fmap_cols": cols,
        "visible": np.array(
            [np.ones(m, dtype=bool) if f.visible is None else f.visible for f in frames], dtype=bool
        ).reshape(c, m),
    }


def _chunk_member(chunk: Path, name: str, j_max: int) -> NDArray[Any]:
    """One maps.npz array's rows from one chunk (derived arrays computed, fmap padded)."""
    with np.load(chunk) as z:
        if name in ("error_norm", "point_error"):
            err = z["error"]
            if name == "error_norm":
                return np.sqrt(np.einsum("kmd,kmd->k", err, err))
            return np.linalg.norm(err, axis=2)
        a = z[name]
    if name == "fmap" and a.shape[2] < j_max:
        a = np.pad(a, ((0, 0), (0, 0), (0, j_max - a.shape[2])))
    return a


def assemble_chunks(out_dir: str | os.PathLike[str]) -> Path:
    """Write ``OUT/maps.npz`` and ``OUT/frames.csv`` from the parts of an export; remove them.

    :meth:`MapExport.close` calls it; after a hard kill it recovers the frames whose chunks
    were written. Memory: one chunk at a time.

    Raises
    ------
    InputError
        ``out_dir`` has no export parts.
    """
    out = Path(out_dir)
    parts = out / PARTS_DIR
    if not (parts / "target.npz").is_file():
        msg = f"{out}: no export parts ({PARTS_DIR}/) to assemble"
        raise InputError(msg)
    chunks = sorted(parts.glob("chunk_*.npz"))
    with np.load(parts / "target.npz") as z:
        y, faces = z["vertices"], z["faces"]
    k, m, i_max, j_max = 0, 0, 0, 0
    for c in chunks:  # shapes first: K and the largest J of the whole run
        with np.load(c) as z:
            fs = z["fmap"].shape
            k, m, i_max, j_max = k + fs[0], z["target_index"].shape[1], fs[1], max(j_max, fs[2])
    f64, i64 = np.dtype(np.float64), np.dtype(np.int64)
    shapes = {
        "stamp": ((k,), f64), "frame_index": ((k,), i64), "tracked_points": ((k, m, 3), f64),
        "target_index": ((k, m), i64), "error": ((k, m, 3), f64), "error_norm": ((k,), f64),
        "point_error": ((k, m), f64), "n_retrieved": ((k,), i64),
        "target_vertices": (y.shape, f64), "target_faces": (faces.shape, i64),
        "fmap": ((k, i_max, j_max), f64), "fmap_cols": ((k,), i64),
        "visible": ((k, m), np.dtype(bool)),
    }  # fmt: skip

    def pieces(name: str) -> Iterator[NDArray[Any]]:
        if name in ("target_vertices", "target_faces"):
            yield y if name == "target_vertices" else faces
            return
        for c in chunks:
            yield _chunk_member(c, name, j_max)

    write_npz_streamed(out / "maps.npz", shapes, pieces)
    if (parts / "frames.csv").is_file():
        os.replace(parts / "frames.csv", out / "frames.csv")
    shutil.rmtree(parts)
    return out / "maps.npz"
