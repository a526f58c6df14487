"""Comparison metrics of mapped sequences (no ground truth needed): jumps, variation, rates."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli._log import listed
from tcmap_cli.mapping.checks import RunChecks
from tcmap_cli.perception.coverage import LOW_COVERAGE, CoverageCheck

__all__ = [
    "JUMP_THRESHOLD",
    "LOW_COVERAGE",
    "SPEEDUP_AFTER",
    "STATIC_MOTION",
    "UNSTABLE_FRAME",
    "CoverageCheck",
    "MapStability",
    "MotionCheck",
    "RejectedFits",
    "jump_mask",
    "method_metrics",
    "rate_stats",
    "rejected_warning",
    "run_warnings",
    "total_variation",
]

#: A matched target point moving more than this many √(target area) between frames is a jump.
JUMP_THRESHOLD = 0.1

#: A frame where more than this share of the points jump is "unstable": the map there is likely
#: wrong. Measured on the stress scenarios (seeds 0–2, 15 runs): in every run whose map held
#: (map error ≤ 0.06 √area in every frame) no frame had more than 1.5 % of its points jump;
#: the three runs of the U that lost their map had 2–4 frames above 5 % (up to 19 %), with a
#: map error of 0.063–0.118 there.
UNSTABLE_FRAME = 0.05


def jump_mask(
    target_vertices: NDArray[np.float64],
    target_index: NDArray[np.int64],
    scale: float,
    threshold: float = JUMP_THRESHOLD,
) -> NDArray[np.bool_]:
    """(K−1, M) bool: Y[Π(k)[m]] moved more than ``threshold · scale`` since frame k−1.

    Parameters
    ----------
    target_vertices : Y (N, 3) float64, m.
    target_index : Π (K, M) int64.
    scale : m, usually √(target area).
    """
    y = np.asarray(target_vertices)
    pi = np.asarray(target_index)
    if len(pi) < 2:
        return np.zeros((0, pi.shape[1] if pi.ndim == 2 else 0), dtype=bool)
    out = np.empty((len(pi) - 1, pi.shape[1]), dtype=bool)
    for a in range(1, len(pi), 512):  # in blocks: memory bounded by a block, not by K
        blk = np.asarray(pi[a - 1 : a + 512])
        out[a - 1 : a - 1 + len(blk) - 1] = (
            np.linalg.norm(y[blk[1:]] - y[blk[:-1]], axis=2) > threshold * scale
        )
    return out


def total_variation(values: NDArray[np.float64]) -> float:
    """Σ_k |v(k) − v(k−1)| (e.g. of ‖e(k)‖, m)."""
    v = np.asarray(values, dtype=np.float64)
    return float(np.abs(np.diff(v)).sum()) if len(v) > 1 else 0.0


def rate_stats(ms: NDArray[np.float64]) -> dict[str, float | None]:
    """Per-frame processing rates from per-frame times (ms): Hz median, p5, p95; ms median, p95."""
    t = np.asarray(ms, dtype=np.float64)
    t = t[np.isfinite(t) & (t > 0)]
    if len(t) == 0:
        return {"hz_median": None, "hz_p5": None, "hz_p95": None, "ms_median": None, "ms_p95": None}
    hz = 1e3 / t
    return {
        "hz_median": float(np.median(hz)),
        "hz_p5": float(np.percentile(hz, 5)),
        "hz_p95": float(np.percentile(hz, 95)),
        "ms_median": float(np.median(t)),
        "ms_p95": float(np.percentile(t, 95)),
    }


def method_metrics(
    target_vertices: NDArray[np.float64],
    target_index: NDArray[np.int64],
    error_norm: NDArray[np.float64],
    mapping_ms: NDArray[np.float64],
    scale: float,
) -> dict[str, Any]:
    """The per-method block of ``comparison.json``.

    Parameters
    ----------
    target_vertices : Y (N, 3). target_index : Π (K, M). error_norm : ‖e(k)‖ (K,) m.
    mapping_ms : (K,) ms per frame of the method's mapping (basis + map).
    scale : √(target area), m.
    """
    jumps = jump_mask(target_vertices, target_index, scale)
    e = np.asarray(error_norm, dtype=np.float64)
    rates = rate_stats(mapping_ms)
    return {
        "frames": len(e),
        "map_jumps": int(jumps.sum()),
        "map_jump_fraction": float(jumps.mean()) if jumps.size else 0.0,
        "frames_with_jumps": int(jumps.any(axis=1).sum()) if jumps.size else 0,
        "error_norm_total_variation_m": total_variation(e),
        "error_norm_mean_m": float(e.mean()) if len(e) else None,
        "error_norm_last_m": float(e[-1]) if len(e) else None,
        "hz_median": rates["hz_median"],
        "hz_p5": rates["hz_p5"],
        "ms_median": rates["ms_median"],
        "ms_p95": rates["ms_p95"],
    }


class MapStability:
    """Jumps of one method's map, frame by frame, without ground truth.

    Call :meth:`add` with each mapped frame's Π(k) in order; :meth:`summary` is the
    ``map_stability`` block of ``summary.json``. A skipped frame is skipped: the next mapped
    frame is compared with the last mapped one.
    """

    def __init__(self, target_vertices: NDArray[np.float64], scale: float) -> None:
        self._y = np.asarray(target_vertices, dtype=np.float64)
        self._scale = scale
        self._prev: NDArray[np.int64] | None = None
        self.jumps = 0
        self.pairs = 0
        self.unstable: list[tuple[int, float]] = []  # (frame k, share of points that jumped)
        self.max_share = 0.0

    def add(self, k: int, pi_cur_to_tgt: NDArray[np.int64]) -> None:
        """Π(k) (M,) int64 of mapped frame ``k`` (recording frame number)."""
        pi = np.asarray(pi_cur_to_tgt)
        if self._prev is not None and len(self._prev) == len(pi):
            moved = jump_mask(self._y, np.stack([self._prev, pi]), self._scale)[0]
            n = int(moved.sum())
            share = n / len(pi) if len(pi) else 0.0
            self.jumps += n
            self.pairs += len(pi)
            self.max_share = max(self.max_share, share)
            if share > UNSTABLE_FRAME:
                self.unstable.append((k, share))
        self._prev = pi.copy()

    def summary(self) -> dict[str, Any]:
        """Jump share over all point-frames, the unstable frames and the largest share."""
        return {
            "jump_fraction": self.jumps / self.pairs if self.pairs else 0.0,
            "max_frame_jump_fraction": self.max_share,
            "unstable_threshold": UNSTABLE_FRAME,
            "unstable_frames": [k for k, _ in self.unstable],
        }

    def warning(self) -> str:
        """One line for the user when some frames are unstable, else ''."""
        if not self.unstable:
            return ""
        k, share = max(self.unstable, key=lambda u: u[1])
        first = self.unstable[0][0]
        return (
            f"the map is unstable in {len(self.unstable)} frame(s) "
            f"({listed([u[0] for u in self.unstable])}): up to "
            f"{100 * share:.0f} % of the points' target images jumped more than "
            f"{JUMP_THRESHOLD} √(target area) at once (frame {k}); the maps from frame {first} "
            "on are likely wrong"
        )


#: A rejected displacement fit was a true speed-up when the fits of the next two frames moved
#: the points (median of the two) at least this fraction as far as the rejected one did. Then
#: the object sped up (a fast start from rest: in a 12-frame recording the minimum-jerk
#: motion more than doubles from frame to frame) and the tracking only lagged a frame; it is
#: not warned about. Measured, next / rejected: the stress and held-out scenarios' bad fits
#: (an occlusion edge taken for the object's own, the corner lift's fold, the moving bar)
#: 0.07–0.16; fast starts (random 12-frame scenes, the fast U) 0.67–1.67; the closing U's
#: frame 26 0.55.
SPEEDUP_AFTER = 0.35


class RejectedFits:
    """Frames whose displacement fit was rejected, told apart from the object speeding up."""

    def __init__(self) -> None:
        self.frames: list[int] = []  # mapped frames, in order
        self.moves: list[float | None] = []  # m, each frame's fitted median move
        self.rejected: list[int] = []  # indices into ``frames``

    def add(self, k: int, fitted_move: float | None, rejected: bool) -> None:
        """Mapped frame ``k``: its fit's median move (m; None: no fit) and whether it was rejected."""
        if rejected:
            self.rejected.append(len(self.frames))
        self.frames.append(k)
        self.moves.append(fitted_move)

    def _sped_up(self, i: int) -> bool:
        after = [m for m in self.moves[i + 1 : i + 3] if m is not None]
        move = self.moves[i]
        return bool(after) and move is not None and float(np.median(after)) >= SPEEDUP_AFTER * move

    def speedups(self) -> list[int]:
        """Rejected frames after which the object kept moving as fast: it sped up."""
        return [self.frames[i] for i in self.rejected if self._sped_up(i)]

    def unexplained(self) -> list[int]:
        """Rejected frames the next frames do not explain (or the last ones): to check."""
        return [self.frames[i] for i in self.rejected if not self._sped_up(i)]

    def summary(self) -> dict[str, Any]:
        """Counts and frames (at most 100 of each) for ``summary.json``'s ``tracking``."""
        return {
            "fits_rejected": len(self.rejected),
            "fits_rejected_frames": [self.frames[i] for i in self.rejected][:100],
            "speedup_frames": self.speedups()[:100],
        }


def rejected_warning(frames: list[int]) -> str:
    """One line for the user naming the frames whose displacement fit was rejected."""
    return (
        f"the tracking rejected its motion estimate in {len(frames)} frame(s) ({listed(frames)}) "
        "as much faster than the frames before (e.g. an occluder's edge taken for the object's "
        "own edge); the tracked points there moved as in the frame before: check those frames"
    )


#: An automatically chosen object whose tracked points moved less than this (median over
#: the points, largest over the frames, in √(target area)) stood still: with another
#: object-like colour in view it is likely a static distractor, not the manipulated object.
#: Measured: a blue box chosen beside an orange sheet 0.015 (mesh jitter); every manipulated
#: object of the sweep and the stress scenarios ≥ 0.09 (a beam seen end-on), most 0.23–0.7.
STATIC_MOTION = 0.04


class MotionCheck:
    """How far the tracked points got from where they were on the first mapped frame."""

    def __init__(self, scale: float) -> None:
        self.scale = scale  # √(target area), m
        self.first: NDArray[np.float64] | None = None
        self.most = 0.0  # m
        self.frames = 0

    def add(self, points: NDArray[np.float64]) -> None:
        """The tracked points X(k) (M, 3) m of the next mapped frame."""
        self.frames += 1
        if self.first is None:
            self.first = points.copy()
            return
        moved = float(np.median(np.linalg.norm(points - self.first, axis=1)))
        self.most = max(self.most, moved)

    def summary(self) -> dict[str, Any]:
        """The largest per-frame median displacement from the first frame, in √(target area)."""
        return {"max_median_displacement": self.most / self.scale if self.scale > 0 else 0.0}

    def warning(self, choice: dict[str, Any]) -> str:
        """One line when an automatically chosen object stood still beside other candidates."""
        chosen = choice.get("chosen") or {}
        if choice.get("source") != "auto" or self.frames < 2 or not chosen:
            return ""
        moved = self.summary()["max_median_displacement"]
        others = [
            c["color_hex"]
            for c in choice.get("candidates", [])
            if c.get("score", 0) > 0 and c.get("color_hex") != chosen.get("color_hex")
        ]
        if moved >= STATIC_MOTION or not others:
            return ""
        return (
            f"the object ({chosen.get('color_hex')}) neither moved nor deformed over the "
            f"{self.frames} mapped frames (its tracked points moved {moved:.3f} √(target area) "
            f"at most) while other object-like colours are in view ({', '.join(others[:3])}): "
            "if one of those is the manipulated object, pass it as --color (check with "
            "`tcmap info --preview`)"
        )


def run_warnings(
    source: dict[str, Any],
    stability: MapStability | None,
    rejected: list[int],
    coverage: CoverageCheck | None = None,
    motion: MotionCheck | None = None,
    checks: RunChecks | None = None,
) -> list[str]:
    """The lines a mapping run ends with on stderr ([] when nothing is in doubt).

    ``source``: the source's description (its ``segmentation.choice.doubt``, when the object
    choice was a close call); ``stability``: the TC map's jumps; ``rejected``: the frames whose
    motion estimate was rejected; ``coverage``: the frames whose mesh covers little of the mask;
    ``motion``: whether the chosen object moved at all; ``checks``: the per-frame checks
    (:mod:`tcmap_cli.mapping.checks`).
    """
    choice = (source.get("segmentation") or {}).get("choice") or {}
    lines = [
        choice.get("doubt") or "",
        motion.warning(choice) if motion is not None else "",
        coverage.warning() if coverage is not None else "",
        stability.warning() if stability is not None else "",
        rejected_warning(rejected) if rejected else "",
        *(checks.warnings() if checks is not None else []),
    ]
    return [line for line in lines if line]
