"""Draw one picture per mapped frame: the tracked points coloured by their map, the target, ‖e‖.

Layout (one figure, made once): a panel per method with the tracked points X(k) seen from the
camera (x right, y down), each coloured by the target position it maps to; a panel with the
target in the same colours; below, the ‖e(k)‖ trace up to k. Everything that does not change
between frames (axes, labels, the target, the faint full traces) is drawn once into a background
that each frame restores before drawing its points (matplotlib's blitting, on the Agg canvas:
no display needed). open3d's offscreen renderer needs EGL or Vulkan, which a headless machine
without a GPU driver lacks, so frames are 2-D camera-view projections drawn by matplotlib.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import InputError
from tcmap_cli.render.colors import HIDDEN_RGB
from tcmap_cli.render.outputs import MethodFrames, RenderInput

__all__ = ["DEFAULT_SIZE", "METHOD_COLORS", "FrameRenderer", "parse_size"]

DEFAULT_SIZE = (1280, 720)
#: Trace colours (the paper's: TC red, NTC blue dashed).
METHOD_COLORS = {"TC": "#c0392b", "NTC": "#2e6fd8", "CONTROL": "#c0392b"}
_DPI = 100


def parse_size(text: str) -> tuple[int, int]:
    """``"1280x720"`` → (1280, 720); even sizes from 320×240 to 7680×4320 (H.264 needs even)."""
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError as err:
        msg = f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 1280x720"
        raise InputError(msg) from err
    if not (320 <= w <= 7680 and 240 <= h <= 4320) or w % 2 or h % 2:
        msg = f"--size {text!r}: width 320–7680 and height 240–4320, both even"
        raise InputError(msg)
    return w, h


def _with_gaps(
    index: NDArray[np.int64], values: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """The trace with a NaN wherever frames are missing (skipped), so the line breaks there.

    Returns (x, y, end): row r's trace up to and including it is ``x[: end[r]], y[: end[r]]``.
    """
    gap = np.diff(index) > 1
    n = len(index) + int(gap.sum())
    end = np.arange(1, len(index) + 1) + np.concatenate([[0], np.cumsum(gap)])
    x, y = np.full(n, np.nan), np.full(n, np.nan)
    x[end - 1], y[end - 1] = index, values
    return x, y, end.astype(np.int64)


def _projected(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n, 2): the camera view of camera-frame points (x right, y down; the y axis is inverted)."""
    return p[..., :2]


class FrameRenderer:
    """Renders the rows of a :class:`RenderInput` to RGB images of one size.

    Parameters
    ----------
    data : the sequences (one panel each, plus the target and the trace).
    size : (width, height) pixels of every frame.

    Use :meth:`render` (row → (H, W, 3) uint8) for each row; the figure is built once.
    """

    def __init__(self, data: RenderInput, size: tuple[int, int] = DEFAULT_SIZE) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.data = data
        self.size = size
        w, h = size
        self.fig = Figure(figsize=(w / _DPI, h / _DPI), dpi=_DPI, layout="constrained")
        self.canvas = FigureCanvasAgg(self.fig)
        self._font = max(7.0, 10.0 * min(h / 720, w / 1280))
        seqs = data.sequences
        grid = self.fig.add_gridspec(2, len(seqs) + 1, height_ratios=(2.6, 1))
        self.shape_axes = [self.fig.add_subplot(grid[0, i]) for i in range(len(seqs))]
        self.target_ax = self.fig.add_subplot(grid[0, len(seqs)])
        self.trace_ax = self.fig.add_subplot(grid[1, :])
        self._setup_shapes()
        self._setup_trace()
        # a placeholder, so that the layout leaves room for the per-frame title
        self.title = self.fig.suptitle("frame k = 0", fontsize=self._font * 1.15)
        self.title.set_animated(True)
        self.fig.draw_without_rendering()  # the layout, which fixes the data → pixel transforms
        self._set_marker_sizes()
        self.canvas.draw()  # the static background (animated artists excluded)
        self._background = self.canvas.copy_from_bbox(self.fig.bbox)

    # ------------------------------------------------------------------ set-up
    def _limits(self) -> tuple[tuple[float, float], tuple[float, float]]:
        pts = [_projected(s.points).reshape(-1, 2) for s in self.data.sequences]
        pts += [_projected(s.target).reshape(-1, 2) for s in self.data.sequences]
        allp = np.concatenate(pts) if pts else np.zeros((0, 2))
        allp = allp[np.isfinite(allp).all(axis=1)]
        if not len(allp):
            return (-1.0, 1.0), (-1.0, 1.0)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        pad = 0.06 * max(float((hi - lo).max()), 1e-6)
        return (lo[0] - pad, hi[0] + pad), (hi[1] + pad, lo[1] - pad)  # y inverted: y down

    def _draw_target(self, ax: Any, seq: MethodFrames, *, ghost: bool) -> None:
        from matplotlib.collections import PolyCollection

        y, faces = seq.target, seq.target_faces
        if len(faces):
            tri = _projected(y)[faces]
            order = np.argsort(-y[faces, 2].mean(axis=1))  # far first: painter's order
            if ghost:
                coll = PolyCollection(
                    list(tri[order]), facecolors="0.90", edgecolors="0.90", lw=0.3
                )
            else:
                rgb = seq.target_colors[faces].mean(axis=1)[order] / 255.0
                coll = PolyCollection(list(tri[order]), facecolors=rgb, edgecolors=rgb, lw=0.3)
            ax.add_collection(coll)
        elif len(y):
            xy = _projected(y)
            rgb = "0.90" if ghost else seq.target_colors / 255.0
            self._target_points.append(ax.scatter(xy[:, 0], xy[:, 1], s=8, c=rgb, linewidths=0))

    def _setup_shapes(self) -> None:
        xlim, ylim = self._limits()
        self._target_points: list[Any] = []  # targets drawn as points (no faces): sized later
        self._points: list[tuple[Any, Any]] = []
        for ax, seq in zip(self.shape_axes, self.data.sequences, strict=True):
            self._draw_target(ax, seq, ghost=True)
            vis = ax.scatter([], [], s=9, linewidths=0, animated=True, zorder=3)
            hid = ax.scatter([], [], s=9, facecolors="none", edgecolors=[HIDDEN_RGB],
                             linewidths=0.8, animated=True, zorder=2)  # fmt: skip
            self._points.append((vis, hid))
            label = "tracked points X(k)" if self.data.kind != "control" else "shape X(k)"
            ax.set_title(f"{seq.name}: {label}\ncoloured by the target position each maps to",
                         fontsize=self._font)  # fmt: skip
        first = self.data.sequences[0]
        self._draw_target(self.target_ax, first, ghost=False)
        what = "target Y" if self.data.kind != "control" else "matched target positions Y[π]"
        self.target_ax.set_title(f"{what}\nin the same colours", fontsize=self._font)
        for ax in (*self.shape_axes, self.target_ax):
            ax.set_xlim(*xlim)
            ax.set_ylim(*ylim)
            ax.set_aspect("equal", adjustable="box")
            ax.set_xlabel("x [m] (camera, right)", fontsize=self._font * 0.8)
            ax.tick_params(labelsize=self._font * 0.7)
        self.shape_axes[0].set_ylabel("y [m] (camera, down)", fontsize=self._font * 0.8)
        if any(not s.visible.all() for s in self.data.sequences):
            self.shape_axes[0].scatter([], [], s=20, facecolors="none", edgecolors=[HIDDEN_RGB],
                                       label="not visible in frame k")  # fmt: skip
            self.shape_axes[0].legend(loc="lower left", fontsize=self._font * 0.7, frameon=False)

    def _setup_trace(self) -> None:
        ax = self.trace_ax
        self._lines = []
        self.traces = [_with_gaps(s.index, s.error_norm) for s in self.data.sequences]
        top = 0.0
        for seq, (x, y, _) in zip(self.data.sequences, self.traces, strict=True):
            color = METHOD_COLORS.get(seq.name.upper(), "k")
            ls = "--" if seq.name.upper() == "NTC" else "-"
            ax.plot(x, y, color=color, ls=ls, lw=1.0, alpha=0.2)
            (line,) = ax.plot([], [], color=color, ls=ls, lw=1.8, animated=True,
                              label=f"‖e(k)‖ {seq.name}")  # fmt: skip
            self._lines.append(line)
            if len(seq.error_norm) and np.isfinite(seq.error_norm).any():
                top = max(top, float(np.nanmax(seq.error_norm)))
        if self.data.explore is not None:
            lo, hi = self.data.explore
            ax.axvspan(lo, hi, color="0.92", zorder=0, label="exploration")
        self._cursor = ax.axvline(0, color="0.3", lw=0.8, animated=True)
        idx = self.data.index
        if len(idx):
            ax.set_xlim(float(idx[0]) - 0.5, float(idx[-1]) + 0.5)
        ax.set_ylim(0, 1.08 * top if top > 0 else 1.0)
        m = self.data.sequences[0].n_points
        ax.set_xlabel(self.data.index_label, fontsize=self._font * 0.85)
        ax.set_ylabel("‖e(k)‖ [m]", fontsize=self._font * 0.85)
        ax.set_title(f"shape error ‖e(k)‖: norm over all 3M = {3 * m} stacked coordinates of "
                     f"X(k) − Y[π] (M = {m} points), metres", fontsize=self._font * 0.85)  # fmt: skip
        ax.tick_params(labelsize=self._font * 0.7)
        ax.grid(alpha=0.3)
        handles = self._lines + [p for p in ax.patches if p.get_label() == "exploration"]
        ax.legend(handles=handles, loc="upper right", fontsize=self._font * 0.75)

    def _set_marker_sizes(self) -> None:
        """Marker diameter from the pixels per point of the object (2–14 px)."""
        s = 9.0
        self.marker_px = 3.0 * _DPI / 72.0
        for ax, seq, (vis, hid) in zip(self.shape_axes, self.data.sequences, self._points,
                                       strict=True):  # fmt: skip
            if not len(seq.points):
                continue
            xy = self._pixels(ax, _projected(seq.points[0]))
            span = xy.max(axis=0) - xy.min(axis=0)
            area = max(float(span[0] * span[1]) * 0.7, 1.0)
            d_px = float(np.clip(0.9 * np.sqrt(area / max(seq.n_points, 1)), 2.0, 14.0))
            s = (d_px * 72.0 / _DPI) ** 2
            vis.set_sizes([s])
            hid.set_sizes([s])
            self.marker_px = d_px
        for sc in self._target_points:  # before the background is captured
            sc.set_sizes([0.5 * s])

    # ------------------------------------------------------------------ frames
    def _pixels(self, ax: Any, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        disp = ax.transData.transform(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
        return np.column_stack([disp[:, 0], self.size[1] - disp[:, 1]])

    def pixel_of(self, panel: int | str, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """(n, 2) (column, row) pixel centres of camera-frame ``points`` (n, 3), metres.

        ``panel``: the index of a method's panel, or ``"target"``.
        """
        ax = self.target_ax if panel == "target" else self.shape_axes[int(panel)]
        return self._pixels(ax, _projected(np.asarray(points, dtype=np.float64)))

    def render(self, row: int) -> NDArray[np.uint8]:
        """(H, W, 3) uint8 RGB image of row ``row`` (0 ≤ row < K)."""
        import cv2

        return np.asarray(cv2.cvtColor(self.render_rgba(row), cv2.COLOR_RGBA2RGB), dtype=np.uint8)

    def render_rgba(self, row: int) -> NDArray[np.uint8]:
        """(H, W, 4) uint8 RGBA image of row ``row`` (a copy; what the video writer takes)."""
        data = self.data
        k = int(data.index[row])
        self.canvas.restore_region(self._background)
        for ax, seq, (vis_sc, hid_sc), line, (x, y, end) in zip(
            self.shape_axes, data.sequences, self._points, self._lines, self.traces, strict=True
        ):
            p = seq.points[row]
            order = np.argsort(-p[:, 2], kind="stable")  # far first
            vis = seq.visible[row][order]
            xy = _projected(p[order])
            vis_sc.set_offsets(xy[vis])
            vis_sc.set_facecolors(seq.colors[row][order][vis] / 255.0)
            hid_sc.set_offsets(xy[~vis])
            if not vis.all():
                ax.draw_artist(hid_sc)
            ax.draw_artist(vis_sc)
            line.set_data(x[: end[row]], y[: end[row]])
            self.trace_ax.draw_artist(line)
        self._cursor.set_xdata([k, k])
        self.trace_ax.draw_artist(self._cursor)
        errs = ", ".join(f"{s.name} {s.error_norm[row]:.3f} m" for s in data.sequences)
        self.title.set_text(f"{data.index_label} = {k} ({row + 1}/{len(data.index)}), ‖e‖ {errs}")
        self.fig.draw_artist(self.title)
        return np.array(self.canvas.buffer_rgba(), copy=True)
