"""What a control run leaves: one record per move, the run's outcome, and its files.

:class:`IterationRecord` and :class:`RunResult` are values; :class:`RunLog` writes them to the
run's folder as the loop goes (``iterations.jsonl``, ``trace.jsonl``) and at its end
(``summary.json`` and the plots). The loop itself is :mod:`tcmap_cli.control.loop`.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.control.law import StopReason
from tcmap_cli.io.output import atomic_path

__all__ = ["CHECK_BLOCKS", "IterationRecord", "RunLog", "RunResult"]

#: The mapping checks' ``summary.json`` blocks (null for a source without a mapper).
CHECK_BLOCKS = ("surface_area", "hidden_share", "hidden_facing", "slide_speed")


@dataclass(frozen=True, eq=False)
class IterationRecord:
    """One move and the observation after it.

    Attributes
    ----------
    k : iteration index (0-based; exploration and control counted together).
    phase : ``explore`` or ``control``.
    gripper : robot name.
    u : (6,) float64, the action applied (Δt m, Δr rad), after the per-step limit.
    clamped : whether u was scaled down.
    target : (7,) float64, the pose sent: x y z mm, q1..q4.
    error_norm : ‖e‖ after the move, metres.
    timings_ms : ``law``, ``move`` (MoveL + pose read back), ``observe``, ``total``.
    """

    k: int
    phase: str
    gripper: str
    u: NDArray[np.float64]
    clamped: bool
    target: NDArray[np.float64]
    error_norm: float
    timings_ms: Mapping[str, float]

    def as_json(self) -> dict[str, Any]:
        """Return a JSON-ready dict."""
        return {
            "k": self.k, "phase": self.phase, "gripper": self.gripper,
            "u": [round(float(v), 9) for v in self.u], "clamped": self.clamped,
            "pose_sent": [round(float(v), 6) for v in self.target],
            "error_norm": self.error_norm,
            "timings_ms": {k: round(v, 3) for k, v in self.timings_ms.items()},
        }  # fmt: skip


@dataclass(frozen=True, eq=False)
class RunResult:
    """Outcome of a run.

    Attributes
    ----------
    reason : why it stopped.
    message : details (the fault or refusal message, if any).
    initial_norm : ‖e‖ before any motion, metres.
    control_norms : (K + 1,) float64: ‖e‖ before the first control action and after each.
    iterations : every move, exploration included.
    n_moves_sent : MoveL requests sent (all robots).
    duration_s : wall time of the whole run.
    control_rate_hz : control iterations per second (control phase only).
    increment_frame : the frame the actions are given in (``wobj`` or ``tool``).
    mask_coverage : :meth:`CoverageCheck.summary` of the observations, numbered as
        ``shapes.npz``'s ``iteration`` (0 = before any move, i = after move i); None if unknown.
    checks : :meth:`~tcmap_cli.mapping.checks.RunChecks.summary` of the observations (the
        ``surface_area``, ``hidden_share``, ``hidden_facing`` and ``slide_speed`` blocks,
        numbered the same way); None for a source without a mapper.
    """

    reason: StopReason
    message: str
    initial_norm: float
    control_norms: NDArray[np.float64]
    iterations: tuple[IterationRecord, ...]
    n_moves_sent: int
    duration_s: float
    control_rate_hz: float
    increment_frame: str = "wobj"
    mask_coverage: Mapping[str, Any] | None = None
    checks: Mapping[str, Any] | None = None

    @property
    def final_norm(self) -> float:
        """‖e‖ after the last move."""
        return float(self.iterations[-1].error_norm) if self.iterations else self.initial_norm

    @property
    def reduction(self) -> float:
        """1 − final ‖e‖ / initial ‖e‖ (before exploration)."""
        return 1.0 - self.final_norm / self.initial_norm if self.initial_norm > 0 else 0.0

    def summary(self, per_frame: bool = True) -> dict[str, Any]:
        """Return a JSON-ready summary (``per_frame`` False: the checks' blocks without it)."""
        checks: dict[str, Any] = dict(self.checks or dict.fromkeys(CHECK_BLOCKS))
        if not per_frame:
            checks = {
                name: None if b is None else {k: v for k, v in b.items() if k != "per_frame"}
                for name, b in checks.items()
            }
        return {
            "reason": self.reason.value, "message": self.message,
            "initial_error_norm": self.initial_norm, "final_error_norm": self.final_norm,
            "reduction": self.reduction,
            "n_iterations": len(self.iterations),
            "n_control_iterations": max(len(self.control_norms) - 1, 0),
            "n_moves_sent": self.n_moves_sent, "duration_s": self.duration_s,
            "control_rate_hz": self.control_rate_hz, "increment_frame": self.increment_frame,
            "mask_coverage": self.mask_coverage,
            **checks,
        }  # fmt: skip


class RunLog:
    """The files of a run in ``out_dir``.

    ``trace.jsonl`` (every request/reply and link event) and ``iterations.jsonl`` (one line per
    move) are appended and flushed line by line while the loop runs, so a crash or Ctrl-C keeps
    them; ``summary.json``, ``error.png`` and ``actions.png`` are written atomically at the end.
    """

    def __init__(self, out_dir: str | Path) -> None:
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._trace = (self.out_dir / "trace.jsonl").open("w", encoding="utf-8")
        self._iters = (self.out_dir / "iterations.jsonl").open("w", encoding="utf-8")

    def trace(self, event: Mapping[str, Any]) -> None:
        """Sink for :class:`~tcmap_cli.robot.link.RobotLink` events (thread-safe)."""
        with self._lock:
            if not self._trace.closed:
                self._trace.write(json.dumps(event) + "\n")
                self._trace.flush()

    def iteration(self, rec: IterationRecord) -> None:
        """Append one iteration."""
        with self._lock:
            self._iters.write(json.dumps(rec.as_json()) + "\n")
            self._iters.flush()

    def finish(self, result: RunResult) -> None:
        """Write the summary and the plots; close the streams."""
        with atomic_path(self.out_dir / "summary.json") as tmp:
            tmp.write_text(json.dumps(result.summary(), indent=2) + "\n", encoding="utf-8")
        if result.iterations:
            from tcmap_cli.control.plots import write_plots

            write_plots(result, self.out_dir)
        self.close()

    def close(self) -> None:
        """Close the streams (idempotent)."""
        with self._lock:
            self._trace.close()
            self._iters.close()
