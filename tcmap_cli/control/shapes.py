"""``shapes.npz`` of a control run: the tracked points after every move, for ``tcmap render``.

:class:`ShapeRecorder` wraps a :class:`~tcmap_cli.control.loop.ShapeSource` and keeps every
observation the loop asks for (the one before any motion, then one after each move), so the
loop itself does not change. :meth:`ShapeRecorder.save` writes, atomically:

============== ==================== =========================================================
array          shape, dtype         meaning
============== ==================== =========================================================
iteration      (K+1,) int64         0 = before any move, i = after move i (``k = i − 1`` in
                                    iterations.jsonl)
tracked_points (K+1, M, 3) float64  X(k), m, camera optical frame
matched_target (K+1, M, 3) float64  Y[π(k)] = X(k) − E(k), m: each point's matched target
                                    position
error_norm     (K+1,) float64       ‖e(k)‖, m (norm of all 3M stacked coordinates)
stamp          (K+1,) float64       s, the observation's time stamp
============== ==================== =========================================================
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from tcmap_cli.control.loop import Observation, ShapeSource
from tcmap_cli.control.prior import Grasp, GraspSource
from tcmap_cli.io.output import atomic_path
from tcmap_cli.robot.pose import IncrementFrame

__all__ = ["SHAPES_FILE", "ShapeRecorder"]

SHAPES_FILE = "shapes.npz"


class ShapeRecorder:
    """A shape source that remembers what it returned; :meth:`save` writes ``shapes.npz``.

    Parameters
    ----------
    source : the wrapped source (closed by its owner, not by this wrapper).
    out_dir : the run's output folder.
    """

    def __init__(self, source: ShapeSource, out_dir: str | os.PathLike[str]) -> None:
        self.source = source
        self.path = Path(out_dir) / SHAPES_FILE
        self.observations: list[Observation] = []

    def observe(self) -> Observation:
        """The wrapped source's observation, recorded without its mapper result.

        The result (≈ 0.75 MB at 500 points: meshes, bases) is for the loop's checks only;
        kept for every move it would grow a long run by that much per iteration.
        """
        obs = self.source.observe()
        self.observations.append(dataclasses.replace(obs, mapped=None) if obs.mapped else obs)
        return obs

    def grasps(self, frame: IncrementFrame) -> Sequence[Grasp] | None:
        """The wrapped source's grasps (:class:`~tcmap_cli.control.prior.GraspSource`), or None."""
        if isinstance(self.source, GraspSource):
            return self.source.grasps(frame)
        return None

    def close(self) -> None:
        """Nothing to release (the wrapped source is closed by its owner)."""

    def save(self) -> Path | None:
        """Write ``shapes.npz`` (None when nothing was observed or M changed mid-run)."""
        obs = self.observations
        if not obs or len({o.points.shape for o in obs}) != 1:
            return None
        x = np.array([o.points for o in obs], dtype=np.float64)
        err = np.array([o.error.reshape(-1, 3) for o in obs], dtype=np.float64)
        arrays = {
            "iteration": np.arange(len(obs), dtype=np.int64),
            "tracked_points": x,
            "matched_target": x - err,
            "error_norm": np.linalg.norm(err.reshape(len(obs), -1), axis=1),
            "stamp": np.array([o.stamp for o in obs], dtype=np.float64),
        }
        with atomic_path(self.path) as tmp, tmp.open("wb") as fh:
            np.savez(fh, **arrays)
        return self.path
