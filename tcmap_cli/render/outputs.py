"""Read what ``tcmap map``, ``compare`` and ``control`` wrote, as the sequences a frame draws.

Only the files users get are read (``maps.npz``, ``summary.json``, ``frames.csv``; for a control
run ``shapes.npz`` and ``summary.json``), so any output folder renders, old or new:

- a **map** folder: ``maps.npz`` + ``summary.json`` (+ ``frames.csv`` for the skipped frames);
- a **compare** folder: ``tc/`` and ``ntc/``, each a map folder (the frames both mapped);
- a **control** folder: ``shapes.npz`` (the tracked points and their matched target positions
  after every move).

``maps.npz`` may hold ``visible`` (K, M) bool (tracked points whose material is seen in frame
k); without it every point counts as visible.
"""

from __future__ import annotations

import csv
import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import InputError
from tcmap_cli.render.colors import position_palette, target_palette

__all__ = ["MethodFrames", "RenderInput", "load_arrays", "load_output"]

_MAP_ARRAYS = ("frame_index", "tracked_points", "target_index", "error_norm", "target_vertices")
_MAP_FILES = ("maps.npz", "summary.json", "frames.csv")
_SHAPE_ARRAYS = ("iteration", "tracked_points", "matched_target", "error_norm")


@dataclass(frozen=True, eq=False)
class MethodFrames:
    """One method's frames, ready to draw.

    Attributes
    ----------
    name : label ("TC", "NTC", "control").
    index : (K,) int64: the frame k of each row (recording frame, or control iteration).
    points : (K, M, 3) float64, m, camera optical frame: the tracked points X(k).
    colors : (K, M, 3) uint8: each point's colour, the palette colour of its matched target
        position (a map's target vertex Y[π(k)[m]]).
    visible : (K, M) bool: the point's material is seen in frame k (all True when not recorded).
    error_norm : (K,) float64, m: ‖e(k)‖, the norm of all 3M stacked coordinates of E(k).
    target : (N, 3) float64, m: the target positions drawn in the target panel (Y, or for a
        control run the matched positions of the last observation).
    target_colors : (N, 3) uint8: their palette colours.
    target_faces : (F, 3) int64 triangles of ``target`` (empty: draw points).
    """

    name: str
    index: NDArray[np.int64]
    points: NDArray[np.float64]
    colors: NDArray[np.uint8]
    visible: NDArray[np.bool_]
    error_norm: NDArray[np.float64]
    target: NDArray[np.float64]
    target_colors: NDArray[np.uint8]
    target_faces: NDArray[np.int64]

    @property
    def n_points(self) -> int:
        """M, tracked points per frame."""
        return int(self.points.shape[1])


@dataclass(frozen=True, eq=False)
class RenderInput:
    """An output folder's sequences (one per method; TC first), aligned row by row.

    Attributes
    ----------
    kind : "map", "compare" or "control".
    folder : the folder read.
    sequences : one per method, same ``index`` in each.
    index_label : what ``index`` counts ("frame k" or "iteration k").
    n_total : frames in the recording (mapped + skipped), or iterations for control.
    skipped : frame k → reason, for frames that were not mapped (from frames.csv).
    files : the files read (what a render must never overwrite).
    explore : (first, last) index of a control run's exploratory moves (from iterations.jsonl),
        shaded in the trace; None otherwise.
    """

    kind: str
    folder: Path
    sequences: tuple[MethodFrames, ...]
    index_label: str
    n_total: int
    skipped: dict[int, str]
    files: tuple[Path, ...] = ()
    explore: tuple[int, int] | None = None

    @property
    def index(self) -> NDArray[np.int64]:
        """(K,) the k of each row."""
        return self.sequences[0].index

    def row_of(self, k: int) -> int:
        """The row of frame ``k``; :class:`InputError` naming the valid range when absent."""
        hit = np.flatnonzero(self.index == k)
        if len(hit):
            return int(hit[0])
        if k in self.skipped:
            msg = f"--frame {k}: frame {k} of {self.folder} was not mapped ({self.skipped[k]})"
        elif len(self.index):
            msg = (
                f"--frame {k}: out of range for {self.folder} "
                f"({self.index_label} = {int(self.index[0])}..{int(self.index[-1])})"
            )
        else:
            msg = f"{self.folder}: no mapped frames to render"
        raise InputError(msg)


def load_arrays(
    path: str | os.PathLike[str], required: tuple[str, ...] = ()
) -> dict[str, NDArray[Any]]:
    """The arrays of a tcmap ``.npz`` (no pickles); :class:`InputError` when unreadable/incomplete."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        msg = f"{path}: not a readable .npz file ({err})"
        raise InputError(msg) from err
    missing = [k for k in required if k not in arrays]
    if missing:
        msg = f"{path}: missing arrays {', '.join(missing)} (not written by tcmap?)"
        raise InputError(msg)
    return arrays


def _read_json(path: Path) -> dict[str, Any]:
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        msg = f"{path}: not readable JSON ({err})"
        raise InputError(msg) from err
    return data if isinstance(data, dict) else {}


def _skipped(path: Path) -> tuple[int, dict[int, str]]:
    """(frames in the recording, skipped frame k → reason) from frames.csv (absent: 0, {})."""
    if not path.is_file():
        return 0, {}
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
        skipped = {
            int(r["k"]): r.get("reason") or "skipped" for r in rows if r["status"] != "mapped"
        }
    except (OSError, UnicodeDecodeError, KeyError, ValueError, csv.Error) as err:
        msg = f"{path}: not a tcmap frames.csv ({err})"
        raise InputError(msg) from err
    return len(rows), skipped


def _visible(a: dict[str, NDArray[Any]], shape: tuple[int, int], path: Path) -> NDArray[np.bool_]:
    if "visible" not in a:
        return np.ones(shape, dtype=bool)
    vis = np.asarray(a["visible"])
    if vis.shape != shape:
        msg = f"{path}: visible has shape {vis.shape}, expected {shape} (K, M)"
        raise InputError(msg)
    return vis.astype(bool)


def _map_sequence(folder: Path, name: str) -> tuple[MethodFrames, int, dict[int, str]]:
    path = folder / "maps.npz"
    a = load_arrays(path, _MAP_ARRAYS)
    x = np.asarray(a["tracked_points"], dtype=np.float64)
    pi = np.asarray(a["target_index"], dtype=np.int64)
    y = np.asarray(a["target_vertices"], dtype=np.float64)
    k = len(a["frame_index"])
    if x.ndim != 3 or x.shape[0] != k or x.shape[2] != 3 or pi.shape != x.shape[:2]:
        msg = f"{path}: tracked_points {x.shape} and target_index {pi.shape} do not match K = {k}"
        raise InputError(msg)
    if pi.size and (pi.min() < 0 or pi.max() >= len(y)):
        msg = f"{path}: target_index out of range for {len(y)} target vertices"
        raise InputError(msg)
    faces = np.asarray(a.get("target_faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    palette = target_palette(y)
    n_total, skipped = _skipped(folder / "frames.csv")
    seq = MethodFrames(
        name=name,
        index=np.asarray(a["frame_index"], dtype=np.int64),
        points=x,
        colors=palette[pi],
        visible=_visible(a, pi.shape, path),
        error_norm=np.asarray(a["error_norm"], dtype=np.float64),
        target=y,
        target_colors=palette,
        target_faces=faces,
    )
    return seq, max(n_total, k), skipped


def _method_name(folder: Path, default: str) -> str:
    method = _read_json(folder / "summary.json").get("method", default)
    return str(method).upper()


def _rows(seq: MethodFrames, keep: NDArray[np.bool_]) -> MethodFrames:
    return MethodFrames(seq.name, seq.index[keep], seq.points[keep], seq.colors[keep],
                    seq.visible[keep], seq.error_norm[keep], seq.target, seq.target_colors,
                    seq.target_faces)  # fmt: skip


def _load_compare(folder: Path) -> RenderInput:
    (tc, n_total, skipped), (ntc, _, _) = (
        _map_sequence(folder / m, m.upper()) for m in ("tc", "ntc")
    )
    common = np.intersect1d(tc.index, ntc.index)
    tc, ntc = _rows(tc, np.isin(tc.index, common)), _rows(ntc, np.isin(ntc.index, common))
    files = tuple(folder / m / f for m in ("tc", "ntc") for f in _MAP_FILES)
    return RenderInput("compare", folder, (tc, ntc), "frame k", n_total, skipped, files)


def _load_control(folder: Path) -> RenderInput:
    path = folder / "shapes.npz"
    a = load_arrays(path, _SHAPE_ARRAYS)
    x = np.asarray(a["tracked_points"], dtype=np.float64)
    y_pi = np.asarray(a["matched_target"], dtype=np.float64)
    if x.ndim != 3 or x.shape[2] != 3 or y_pi.shape != x.shape:
        msg = f"{path}: tracked_points {x.shape} and matched_target {y_pi.shape} differ"
        raise InputError(msg)
    flat = y_pi.reshape(-1, 3)
    lo, hi = (flat.min(axis=0), flat.max(axis=0)) if len(flat) else (np.zeros(3), np.ones(3))
    colors = position_palette(flat, lo, hi).reshape(x.shape)
    last = y_pi[-1] if len(y_pi) else np.zeros((0, 3))
    seq = MethodFrames(
        name="control",
        index=np.asarray(a["iteration"], dtype=np.int64),
        points=x,
        colors=colors,
        visible=_visible(a, x.shape[:2], path),
        error_norm=np.asarray(a["error_norm"], dtype=np.float64),
        target=last,
        target_colors=colors[-1] if len(colors) else np.zeros((0, 3), np.uint8),
        target_faces=np.zeros((0, 3), dtype=np.int64),
    )
    files = (path, folder / "summary.json", folder / "iterations.jsonl")
    explore = _explore_span(folder / "iterations.jsonl")
    return RenderInput("control", folder, (seq,), "iteration k", len(x), {}, files, explore)


def _explore_span(path: Path) -> tuple[int, int] | None:
    """(0, last observation after an exploratory move) from iterations.jsonl; None if absent.

    Observation i of shapes.npz follows move ``k = i − 1``. A line that is not JSON (a run cut
    mid-write) ends the reading: the span is only a shading.
    """
    if not path.is_file():
        return None
    last = None
    try:
        with path.open(encoding="utf-8") as fh:
            for line in fh:
                rec = json.loads(line)
                if rec.get("phase") == "explore":
                    last = int(rec["k"]) + 1
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, ValueError):
        pass
    return (0, last) if last is not None else None


def load_output(folder: str | os.PathLike[str]) -> RenderInput:
    """Read a ``tcmap map``, ``compare`` or ``control`` output folder.

    Raises
    ------
    InputError
        When ``folder`` is none of these, or its files are not tcmap's (one line naming the file).
    """
    folder = Path(folder)
    if not folder.is_dir():
        msg = f"{folder}: no such output folder"
        raise InputError(msg)
    if (folder / "maps.npz").is_file():
        seq, n_total, skipped = _map_sequence(folder, _method_name(folder, "tc"))
        files = tuple(folder / f for f in _MAP_FILES)
        return RenderInput("map", folder, (seq,), "frame k", n_total, skipped, files)
    if (folder / "tc" / "maps.npz").is_file() and (folder / "ntc" / "maps.npz").is_file():
        return _load_compare(folder)
    if (folder / "shapes.npz").is_file():
        return _load_control(folder)
    msg = (
        f"{folder}: not a tcmap output folder (no maps.npz, tc/ + ntc/ or shapes.npz; "
        "give the -o folder of tcmap map, compare or control)"
    )
    raise InputError(msg)
