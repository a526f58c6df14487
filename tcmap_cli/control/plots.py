"""The pictures of a control run: ``error.png`` and ``actions.png`` (as the paper's figures)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.io.output import atomic_path

if TYPE_CHECKING:
    from tcmap_cli.control.records import IterationRecord, RunResult

__all__ = ["write_plots"]


def write_plots(result: RunResult, out_dir: Path) -> None:
    """``error.png`` (‖e‖ per iteration) and ``actions.png`` (u per iteration, per gripper)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _error_plot(plt, result, out_dir / "error.png")
    _actions_plot(plt, result, out_dir / "actions.png")


def _error_plot(plt, result: RunResult, path: Path) -> None:
    its = result.iterations
    k = np.array([r.k + 1 for r in its])
    norms = np.array([r.error_norm for r in its])
    explore = np.array([r.phase == "explore" for r in its])
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(np.r_[0, k], np.r_[result.initial_norm, norms], color="tab:red", lw=1.5)
    if explore.any():
        ax.axvspan(0, k[explore].max(), color="0.9", label="exploration")
        ax.legend(loc="upper right")
    ax.set_xlabel("iteration k")
    ax.set_ylabel("‖e‖ [m]")
    ax.set_title(f"shape error ({result.reason.value})")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def _with_gaps(k: NDArray[np.int64], v: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
    """Insert NaN between non-consecutive iterations, so a line only joins consecutive moves."""
    if k.size < 2:
        return k.astype(float), v
    cut = np.flatnonzero(np.diff(k) > 1) + 1
    kk = np.insert(k.astype(float), cut, np.nan)
    vv = np.insert(v, cut, np.nan, axis=0)
    return kk, vv


def _actions_plot(plt, result: RunResult, path: Path) -> None:
    its = result.iterations
    grippers = list(dict.fromkeys(r.gripper for r in its))
    fig, axes = plt.subplots(
        2, len(grippers), figsize=(5 * len(grippers), 5), squeeze=False, sharex=True, sharey="row"
    )
    frame = {"wobj": "work-object frame", "tool": "tool frame"}.get(
        result.increment_frame, result.increment_frame
    )
    labels = ["x", "y", "z"]
    for j, g in enumerate(grippers):
        rows: list[IterationRecord] = [r for r in its if r.gripper == g]
        k = np.array([r.k + 1 for r in rows])
        u = np.array([r.u for r in rows])
        values = np.column_stack([1000 * u[:, :3], np.degrees(u[:, 3:])])
        kk, vv = _with_gaps(k, values)
        clamped = np.array([r.clamped for r in rows])
        for row, (off, name) in enumerate(((0, "Δt"), (3, "Δr"))):
            ax = axes[row, j]
            for i in range(3):
                ax.plot(kk, vv[:, off + i], ".-", ms=3, lw=0.8, label=f"{name}{labels[i]}")
            if clamped.any():
                for i in range(3):
                    ax.plot(
                        k[clamped], values[clamped, off + i], "x", color="tab:red", ms=5,
                        label="clamped to the step limit" if i == 0 else None,
                    )  # fmt: skip
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, ncol=2)
        axes[0, j].set_title(f"gripper {g}: increments in its {frame}")
        axes[1, j].set_xlabel("iteration k")
    axes[0, 0].set_ylabel("translation [mm]")
    axes[1, 0].set_ylabel("rotation [deg]")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
