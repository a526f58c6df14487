"""PNG plots of a TC-vs-NTC comparison, after the paper's Figs. 8, 9 and 15 (matplotlib, Agg).

Each function takes the loaded ``maps.npz`` arrays (dict-like) of both methods and writes one
PNG atomically.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.io.atomic import atomic_path

__all__ = ["plot_error_norms", "plot_point_errors", "plot_rates"]

TC_COLOR = "#c0392b"  # red, as the paper's TC curves
NTC_COLOR = "#2e6fd8"  # blue, as its NTC curves


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: str | os.PathLike[str]) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    _pyplot().close(fig)
    return path


def plot_error_norms(
    tc: Mapping[str, NDArray[Any]], ntc: Mapping[str, NDArray[Any]], path: str | os.PathLike[str]
) -> Path:
    """Fig. 8: ‖e(k)‖ (left axis, red) and ‖e_NTC(k)‖ (right axis, blue) over the frame index."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.6), layout="constrained")
    ax.plot(tc["frame_index"], tc["error_norm"], color=TC_COLOR, lw=1.8, label="‖e‖ (TC)")
    ax.set_xlabel("frame k")
    ax.set_ylabel("‖e‖ TC [m]", color=TC_COLOR)
    ax.tick_params(axis="y", colors=TC_COLOR)
    ax.set_ylim(bottom=0)
    ax2 = ax.twinx()
    ax2.plot(ntc["frame_index"], ntc["error_norm"], color=NTC_COLOR, lw=1.2, ls="--",
             label="‖e_NTC‖ (plain ZoomOut)")  # fmt: skip
    ax2.set_ylabel("‖e_NTC‖ [m]", color=NTC_COLOR)
    ax2.tick_params(axis="y", colors=NTC_COLOR)
    ax2.set_ylim(bottom=0)
    lines = ax.get_lines() + ax2.get_lines()
    ax.legend(lines, [ln.get_label() for ln in lines], loc="center right", fontsize=8)
    ax.set_title("Shape error: time-consistent map vs plain ZoomOut per frame (note the axes)")
    ax.grid(alpha=0.3)
    return _save(fig, path)


def plot_rates(
    tc_ms: NDArray[np.float64],
    ntc_ms: NDArray[np.float64],
    n_retrieved: NDArray[np.int64],
    path: str | os.PathLike[str],
) -> Path:
    """Fig. 9: processing-frequency box plots (TC red, NTC blue dashed) and the M_ret histogram.

    Parameters
    ----------
    tc_ms, ntc_ms : (K,) ms per frame of each method's mapping (basis + map).
    n_retrieved : (K,) M_ret(k).
    """
    plt = _pyplot()
    fig, (ax, axh) = plt.subplots(2, 1, figsize=(7, 5.5), layout="constrained")
    data = [1e3 / np.asarray(v)[np.asarray(v) > 0] for v in (tc_ms, ntc_ms)]
    try:
        bp = ax.boxplot(data, orientation="horizontal", widths=0.6, patch_artist=True)
    except TypeError:  # matplotlib < 3.10
        bp = ax.boxplot(data, vert=False, widths=0.6, patch_artist=True)
    ax.set_yticks([1, 2], ["TC (ours)", "NTC (ZoomOut)"])
    for box, color, ls in zip(bp["boxes"], (TC_COLOR, NTC_COLOR), ("-", "--"), strict=True):
        box.set(facecolor="white", edgecolor=color, linestyle=ls, linewidth=1.5)
    for part in ("medians",):
        for line, color in zip(bp[part], (TC_COLOR, NTC_COLOR), strict=True):
            line.set(color=color, linewidth=2)
    ax.set_xlabel("mapping frequency [Hz] (basis + map, per frame)")
    ax.grid(alpha=0.3, axis="x")
    ax.set_title("Processing frequency")
    n = np.asarray(n_retrieved)
    axh.hist(n, bins=min(30, max(5, len(np.unique(n)))), color="#7f8c8d", edgecolor="white")
    axh.set_xlabel("M_ret (retrieved vertices per frame)")
    axh.set_ylabel("frames")
    axh.grid(alpha=0.3, axis="y")
    return _save(fig, path)


def plot_point_errors(
    tc: Mapping[str, NDArray[Any]], ntc: Mapping[str, NDArray[Any]], path: str | os.PathLike[str]
) -> Path:
    """Fig. 15: per-point error ‖E(k)[m]‖ as images (TC top, NTC middle), mean ± σ below.

    Points are sorted by their mean TC error over the sequence. Hidden point-frames (``visible``
    False: the row is carried, not measured) are shaded grey over both images.
    """
    plt = _pyplot()
    e_tc = np.asarray(tc["point_error"])
    e_ntc = np.asarray(ntc["point_error"])
    k = np.asarray(tc["frame_index"])
    order = np.argsort(e_tc.mean(axis=0)) if len(e_tc) else np.arange(0)
    vmax = (
        float(np.percentile(np.concatenate([e_tc.ravel(), e_ntc.ravel()]), 99))
        if e_tc.size
        else 1.0
    )
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), layout="constrained", sharex=True)
    extent = (float(k[0]) - 0.5, float(k[-1]) + 0.5, -0.5, e_tc.shape[1] - 0.5) if len(k) else None
    for ax, e, title in (
        (axes[0], e_tc, "‖e_m‖ (TC)"),
        (axes[1], e_ntc, "‖e_NTC,m‖ (plain ZoomOut)"),
    ):
        im = ax.imshow(e[:, order].T, aspect="auto", origin="lower", cmap="viridis",
                       vmin=0, vmax=vmax, extent=extent, interpolation="nearest")  # fmt: skip
        if "visible" in tc and np.size(tc["visible"]):
            hidden = ~np.asarray(tc["visible"], dtype=bool)[:, order].T
            ax.imshow(np.ma.masked_where(~hidden, hidden.astype(float)), aspect="auto",
                      origin="lower", cmap="gray", vmin=0, vmax=2, alpha=0.7, extent=extent,
                      interpolation="nearest")  # fmt: skip
        ax.set_ylabel("tracked point m")
        ax.set_title(title + (" — grey: hidden" if "visible" in tc else ""))
    fig.colorbar(im, ax=axes[:2], label="point error [m]")
    ax = axes[2]
    for e, color, label in ((e_tc, TC_COLOR, "TC"), (e_ntc, NTC_COLOR, "NTC")):
        mu, sd = e.mean(axis=1), e.std(axis=1)
        ax.plot(k, mu, color=color, label=f"mean {label}")
        ax.fill_between(k, mu - sd, mu + sd, color=color, alpha=0.2, label=f"±σ {label}")
    ax.set_xlabel("frame k")
    ax.set_ylabel("point error [m]")
    ax.legend(fontsize=8, ncol=2)
    ax.grid(alpha=0.3)
    return _save(fig, path)
