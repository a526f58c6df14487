"""Scoring maps against the simulator's ground truth (``groundtruth.npz`` of ``tcmap simulate``).

Each tracked point X(k)[m] lies on the perceived surface. Its material point is taken as the
closest point of the simulated mesh of that frame (``vertices[k]``, ``faces``; both in the
camera optical frame), as a face and barycentric coordinates; the same combination of
``target_vertices`` is its true image on the target. Then, in units of √(area of the true
target):

- map error (frame k): mean over tracked points of ‖Y[Π(k)[m]] − true image of m‖;
- drift (frame k): median over tracked points of the distance, on the target configuration,
  between the true image of the material point the point sits on now and at the first frame;
- tracking error: the same distance per point and frame, summarised over every point-frame
  after the first frame (median and 90th percentile): how far a tracked point has slid off
  its material, hidden points included (they are scored where the mapper carried them);
- jumps: fraction of point-frames whose matched target point Y[Π] moves more than 0.1·√area
  between consecutive mapped frames (see :func:`tcmap_cli.pipeline.metrics.jump_mask`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import InputError
from tcmap_cli.mesh import Mesh
from tcmap_cli.pipeline.metrics import jump_mask

__all__ = ["GroundTruth", "Scores", "score_maps"]

_ZIP_MAGIC = b"PK\x03\x04"


def _read_npz(path: Path, names: tuple[str, ...]) -> dict[str, NDArray[Any]]:
    """The named arrays of an ``.npz`` (no pickles), with one-line errors naming ``path``."""
    import zipfile

    try:
        with path.open("rb") as fh:
            head = fh.read(4)
    except OSError as err:
        msg = f"{path}: cannot read ground truth: {err.strerror or err}"
        raise InputError(msg) from err
    if head != _ZIP_MAGIC:
        msg = f"{path}: not a ground-truth .npz (groundtruth.npz of `tcmap simulate`)"
        raise InputError(msg)
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [n for n in names if n not in z.files]
            if missing:
                msg = f"{path}: not a tcmap ground truth: missing array(s) {', '.join(missing)}"
                raise InputError(msg)
            return {n: np.asarray(z[n]) for n in names}
    except InputError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as err:
        why = str(err).splitlines()[0] if str(err) else type(err).__name__
        if "pickle" in why:
            why = "an array holds Python objects"
        msg = f"{path}: cannot read ground truth: corrupt or not tcmap's .npz ({why})"
        raise InputError(msg) from None


def _surface_distance(
    vertices: NDArray[np.float64], faces: NDArray[np.int64], points: NDArray[np.float64]
) -> NDArray[np.float64]:
    """(P,) float64, m: distance of each point (P, 3) to the triangle mesh (open3d's BVH)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(vertices.astype(np.float32)),  # type: ignore[call-overload]  # open3d stub: no default dtype
        o3d.core.Tensor(faces.astype(np.uint32)),  # type: ignore[call-overload]  # open3d stub: no default dtype
    )
    query = o3d.core.Tensor(points.astype(np.float32))  # type: ignore[call-overload]  # open3d stub: no default dtype
    return np.asarray(scene.compute_distance(query).numpy(), dtype=np.float64)


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """The arrays of ``groundtruth.npz`` used for scoring.

    Attributes
    ----------
    path : the file.
    stamps : (K,) float64, s, header stamp of each simulated frame.
    vertices : (K, n, 3) float64, m, camera optical frame: the simulated object per frame.
    faces : (F, 3) int64.
    target_vertices : (n, 3) float64, m, camera optical frame: the target configuration.
    """

    path: Path
    stamps: NDArray[np.float64]
    vertices: NDArray[np.float64]
    faces: NDArray[np.int64]
    target_vertices: NDArray[np.float64]

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> GroundTruth:
        """Read and check ``groundtruth.npz``.

        Raises
        ------
        InputError
            Missing or unreadable file, missing arrays, inconsistent shapes.
        """
        path = Path(path)
        if not path.is_file():
            msg = f"{path}: no such ground-truth file"
            raise InputError(msg)
        arrays = _read_npz(path, ("stamps", "vertices", "faces", "target_vertices"))
        stamps, v = arrays["stamps"], arrays["vertices"]
        f, t = arrays["faces"], arrays["target_vertices"]
        if (
            stamps.ndim != 1
            or v.ndim != 3
            or v.shape[2] != 3
            or t.shape != v.shape[1:]
            or len(stamps) != len(v)
            or len(v) == 0
            or f.ndim != 2
            or f.shape[1] != 3
        ):
            msg = (
                f"{path}: inconsistent ground truth: vertices {v.shape}, target_vertices "
                f"{t.shape}, faces {f.shape}, stamps {stamps.shape}"
            )
            raise InputError(msg)
        for name in ("stamps", "vertices", "target_vertices"):
            if (
                not np.issubdtype(arrays[name].dtype, np.number)
                or not np.isfinite(arrays[name]).all()
            ):
                msg = f"{path}: ground-truth {name} must be finite numbers"
                raise InputError(msg)
        if not np.issubdtype(f.dtype, np.integer) or (
            f.size and (f.min() < 0 or f.max() >= v.shape[1])
        ):
            msg = f"{path}: ground-truth faces must be vertex indices in 0..{v.shape[1] - 1}"
            raise InputError(msg)
        return cls(
            path,
            stamps.astype(np.float64),
            v.astype(np.float64),
            f.astype(np.int64),
            t.astype(np.float64),
        )

    def check_run(self, target: Mesh, target_path: Path, n_frames: int | None) -> None:
        """Refuse a ground truth that cannot belong to this recording and target.

        Checked before mapping: the recording has no more frames than the ground truth, and the
        target lies on the true target surface: 90 % of its vertices within 5 % of √area of it.
        Measured (90th percentile, ×√area): the sample's perceived last frame 0.002 (its
        target.ply 0.000); the sample's perceived last frame against the hat-lift and
        beam-stretch ground truths 0.087 and 0.22.
        The stamps are checked frame by frame when scoring.

        Raises
        ------
        InputError
            Naming the ground-truth file and the mismatch.
        """
        k = len(self.stamps)
        if n_frames is not None and n_frames > k:
            msg = (
                f"{self.path}: {k} ground-truth frames for a recording of {n_frames}; "
                "is it the ground truth of this recording?"
            )
            raise InputError(msg)
        scale = float(np.sqrt(self.target_mesh.area)) or 1.0
        d = _surface_distance(self.target_vertices, self.faces, np.asarray(target.vertices))
        off = float(np.percentile(d, 90)) / scale
        if off > 0.05:
            n, m = len(self.target_vertices), target.n_vertices
            msg = (
                f"{self.path}: the target {target_path} ({m} vertices) lies {off:.2f} √area off "
                f"the ground truth's target ({n} vertices); is it the ground truth of this "
                "recording?"
            )
            raise InputError(msg)

    @property
    def target_mesh(self) -> Mesh:
        """The true target (same faces as every frame)."""
        return Mesh(self.target_vertices, self.faces)

    def frame_of(self, stamps: NDArray[np.float64], tolerance: float = 1e-3) -> NDArray[np.int64]:
        """Ground-truth frame of each recording stamp (nearest within ``tolerance`` s).

        Raises
        ------
        InputError
            A stamp without a ground-truth frame (the wrong ground truth for this recording).
        """
        stamps = np.asarray(stamps, dtype=np.float64)
        order = np.argsort(self.stamps)
        s = self.stamps[order]
        pos = np.clip(np.searchsorted(s, stamps), 1, max(len(s) - 1, 1))
        lo = np.clip(pos - 1, 0, len(s) - 1)
        hi = np.clip(pos, 0, len(s) - 1)
        pick = np.where(np.abs(s[lo] - stamps) <= np.abs(s[hi] - stamps), lo, hi)
        bad = np.abs(s[pick] - stamps) > tolerance
        if bad.any():
            msg = (
                f"{self.path}: no ground-truth frame within {tolerance} s of stamp "
                f"{stamps[bad][0]:.6f} ({int(bad.sum())} of {len(stamps)} frames); "
                "is it the ground truth of this recording?"
            )
            raise InputError(msg)
        return order[pick].astype(np.int64)

    def true_images(self, frame: int, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """(P, 3) float64, m: true target image of the material points under ``points``.

        ``points`` (P, 3) m camera frame are projected onto the simulated mesh of ``frame``
        (closest point, open3d's BVH: one query per frame, offline only).
        """
        import open3d as o3d

        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(
            o3d.core.Tensor(self.vertices[frame].astype(np.float32)),  # type: ignore[call-overload]  # open3d stub: no default dtype
            o3d.core.Tensor(self.faces.astype(np.uint32)),  # type: ignore[call-overload]  # open3d stub: no default dtype
        )
        out = scene.compute_closest_points(o3d.core.Tensor(points.astype(np.float32)))  # type: ignore[call-overload]  # open3d stub: no default dtype
        face = out["primitive_ids"].numpy().astype(np.int64)
        uv = out["primitive_uvs"].numpy().astype(np.float64)
        w = np.column_stack([1.0 - uv.sum(axis=1), uv])  # open3d: p = (1-u-v)·a + u·b + v·c
        return np.einsum("pk,pkd->pd", w, self.target_vertices[self.faces[face]])


@dataclass(frozen=True, eq=False)
class Scores:
    """Ground-truth scores of one method, per mapped frame and summarised (units of √area).

    Attributes
    ----------
    map_error : (K,) float64, mean map error per frame.
    drift : (K,) float64, median tracked-point drift per frame.
    jump_frac : (K,) float64, fraction of points jumping at each frame (0 at the first).
    scale : √(true target area), m.
    tracking : (K, M) float64, per-point drift (0 at the first frame); empty if not computed.
    """

    map_error: NDArray[np.float64]
    drift: NDArray[np.float64]
    jump_frac: NDArray[np.float64]
    scale: float
    tracking: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))

    def summary(self) -> dict[str, Any]:
        """JSON-able summary (the figures the tests and the report quote)."""
        k = len(self.map_error)
        if k == 0:
            return {"frames": 0}
        n_trans = max(k - 1, 1)
        later = self.tracking[1:].ravel()
        track = (
            {
                "tracking_median": float(np.median(later)),
                "tracking_p90": float(np.percentile(later, 90)),
            }
            if later.size
            else {"tracking_median": 0.0, "tracking_p90": 0.0}
        )
        return {
            "frames": k,
            "unit": "sqrt(target area)",
            "sqrt_area_m": self.scale,
            "map_error_mean": float(self.map_error.mean()),
            "map_error_max": float(self.map_error.max()),
            "map_error_first": float(self.map_error[0]),
            "map_error_last": float(self.map_error[-1]),
            "drift_median_last": float(self.drift[-1]),
            "drift_median_max": float(self.drift.max()),
            "jump_fraction": float(self.jump_frac[1:].sum() / n_trans),
            **track,
        }


def score_maps(
    gt: GroundTruth,
    stamps: NDArray[np.float64],
    tracked_points: NDArray[np.float64],
    target_index: NDArray[np.int64],
    target_vertices: NDArray[np.float64],
) -> Scores:
    """Score a mapped sequence against ground truth.

    Parameters
    ----------
    gt : the ground truth.
    stamps : (K,) float64 s, stamps of the mapped frames (matched to ground-truth frames).
    tracked_points : X (K, M, 3) float64, m, camera optical frame.
    target_index : Π (K, M) int64, into ``target_vertices``.
    target_vertices : Y (N, 3) float64, m: the target mesh the map points into (need not be
        the ground truth's mesh, only in the same frame).
    """
    scale = float(np.sqrt(gt.target_mesh.area))
    k = len(stamps)
    if k == 0:
        z = np.zeros(0)
        return Scores(z, z, z, scale)
    frames = gt.frame_of(stamps)
    y = np.asarray(target_vertices)
    err = np.empty(k)
    track = np.empty(np.shape(target_index), dtype=np.float64)
    first = None
    for i in range(k):  # one closest-point query per frame (vectorised over the points)
        img = gt.true_images(int(frames[i]), tracked_points[i])
        err[i] = np.linalg.norm(y[target_index[i]] - img, axis=1).mean() / scale
        first = img if first is None else first
        track[i] = np.linalg.norm(img - first, axis=1) / scale
    jumps = jump_mask(y, target_index, scale)
    frac = np.concatenate([[0.0], jumps.mean(axis=1)]) if k > 1 else np.zeros(1)
    return Scores(err, np.median(track, axis=1), frac, scale, track)
