"""``actions.png``: one gripper's points are joined only across its consecutive moves, both
grippers share a y scale per row, the title names the increments' frame, clamps are marked."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

from tcmap_cli.control import plots
from tcmap_cli.control.law import StopReason
from tcmap_cli.control.loop import IterationRecord, RunResult


def _record(k, gripper, u, clamped=False, phase="control"):
    return IterationRecord(
        k=k, phase=phase, gripper=gripper, u=np.asarray(u, dtype=float), clamped=clamped,
        target=np.zeros(7), error_norm=1.0 / (k + 1), timings_ms={},
    )  # fmt: skip


def _result():
    its = [
        _record(0, "left", [0.001, 0, 0, 0, 0, 0], phase="explore"),
        _record(1, "left", [0, 0.001, 0, 0, 0, 0], phase="explore"),
        _record(2, "right", [0, 0, 0.004, 0, 0, 0.01], phase="explore"),
        _record(3, "left", [0.005, 0, 0, 0, 0, 0], clamped=True),
        _record(4, "right", [0, 0, -0.002, 0, 0, 0]),
    ]
    return RunResult(
        reason=StopReason.MAX_ITERATIONS, message="", initial_norm=1.0,
        control_norms=np.array([1.0, 0.5, 0.4]), iterations=tuple(its), n_moves_sent=5,
        duration_s=1.0, control_rate_hz=2.0, increment_frame="wobj",
    )  # fmt: skip


def test_actions_plot(tmp_path, monkeypatch):
    figs = []
    monkeypatch.setattr(plt, "close", figs.append)
    plots._actions_plot(plt, _result(), tmp_path / "actions.png")
    assert (tmp_path / "actions.png").stat().st_size > 0
    (fig,) = figs
    axes = np.array(fig.axes).reshape(2, 2)
    for row in range(2):  # the same y scale on the left and right panels
        assert axes[row, 0].get_ylim() == axes[row, 1].get_ylim()
    assert all("work-object frame" in ax.get_title() for ax in axes[0])
    # left moved at k = 1, 2, 4 (1-based): joined 1–2, a gap before 4
    x = axes[0, 0].get_lines()[0].get_xdata()
    assert np.isnan(x).sum() == 1 and list(x[:2]) == [1.0, 2.0] and x[-1] == 4.0
    labels = [ln.get_label() for ln in axes[0, 0].get_lines()]
    assert "clamped to the step limit" in labels  # the clamped move is marked
    assert "clamped to the step limit" not in [ln.get_label() for ln in axes[0, 1].get_lines()]
