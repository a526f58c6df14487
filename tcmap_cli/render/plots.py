"""Plots of a TC-vs-NTC comparison, after the paper's Figs. 8, 9 and 15 (matplotlib, no display).

Each plot function takes the loaded ``maps.npz`` arrays (dict-like) and writes one file, in the
format of its suffix: PNG at 200 dpi, or SVG/PDF (vector; the per-point error images inside stay
raster at 200 dpi). :func:`write_compare_plots` makes all three from a compare folder's files.

‖e(k)‖ is the Euclidean norm of all 3M stacked coordinates of E(k) = X(k) − Y[π(k)], in metres,
so it grows with √M: a 30 cm sheet with 500 tracked points 7 cm off each has ‖e‖ ≈ 1.6 m. The
plots say so and also show ‖e‖/√M, the RMS distance of a tracked point to its matched target
vertex, which does not depend on M.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import InputError
from tcmap_cli.io.output import atomic_path

__all__ = [
    "PLOT_FORMATS",
    "PNG_DPI",
    "error_norm_figure",
    "mapping_ms",
    "plot_error_norms",
    "plot_names",
    "plot_point_errors",
    "plot_rates",
    "point_error_figure",
    "render_plots",
    "write_compare_plots",
]

PLOT_FORMATS = ("png", "svg", "pdf")
PNG_DPI = 200
TC_COLOR = "#c0392b"  # red, as the paper's TC curves
NTC_COLOR = "#2e6fd8"  # blue, as its NTC curves
_STEMS = ("error_norm", "rates", "point_error")


def plot_names(fmt: str = "png") -> tuple[str, str, str]:
    """The three plot file names of a compare folder in format ``fmt``."""
    if fmt not in PLOT_FORMATS:
        msg = f"--plot-format {fmt!r}: expected one of {', '.join(PLOT_FORMATS)}"
        raise InputError(msg)
    return tuple(f"{s}.{fmt}" for s in _STEMS)  # type: ignore[return-value]


def _figure(**kw: Any) -> Any:
    from matplotlib.figure import Figure  # no pyplot: no global figure state, no display

    return Figure(layout="constrained", **kw)


def _save(fig: Any, path: str | os.PathLike[str]) -> Path:
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    if fmt not in PLOT_FORMATS:
        msg = f"{path}: plots are written as {', '.join(PLOT_FORMATS)}"
        raise InputError(msg)
    import matplotlib

    # SVG/PDF text stays text (editable, searchable), fonts embedded as TrueType in PDF
    with (
        atomic_path(path) as tmp,
        matplotlib.rc_context({"svg.fonttype": "none", "pdf.fonttype": 42}),
    ):
        fig.savefig(tmp, dpi=PNG_DPI, format=fmt, metadata=_metadata(fmt))
    return path


def _metadata(fmt: str) -> dict[str, Any]:
    """Reproducible files: no creation date in SVG/PDF."""
    if fmt == "svg":
        return {"Date": None}
    if fmt == "pdf":
        return {"CreationDate": None}
    return {}


def _caption(fig: Any, text: str) -> None:
    fig.get_layout_engine().set(rect=(0, 0.07, 1, 0.93))
    fig.text(0.01, 0.01, text, fontsize=7.5, color="0.25", wrap=True, va="bottom")


def plot_error_norms(
    tc: Mapping[str, NDArray[Any]],
    ntc: Mapping[str, NDArray[Any]],
    path: str | os.PathLike[str],
    *,
    normalised: bool = False,
) -> Path:
    """Fig. 8: ‖e(k)‖ of TC and NTC over the frame index, on one y-axis.

    Parameters
    ----------
    tc, ntc : maps.npz arrays of each method (``frame_index``, ``error_norm``, ``point_error``).
    path : the file to write (``.png``, ``.svg`` or ``.pdf``).
    normalised : plot ‖e(k)‖ / ‖e(k₀)‖ (each method over its first mapped frame) instead of
        metres.
    """
    return _save(error_norm_figure(tc, ntc, normalised=normalised), path)


def error_norm_figure(
    tc: Mapping[str, NDArray[Any]], ntc: Mapping[str, NDArray[Any]], *, normalised: bool = False
) -> Any:
    """The figure of :func:`plot_error_norms` (a matplotlib ``Figure``)."""
    fig = _figure(figsize=(8, 4.0))
    ax = fig.add_subplot()
    m = int(np.asarray(tc["point_error"]).shape[1]) if np.ndim(tc["point_error"]) == 2 else 0
    for arrays, color, ls, label in (
        (tc, TC_COLOR, "-", "TC (time-consistent)"),
        (ntc, NTC_COLOR, "--", "NTC (plain ZoomOut per frame)"),
    ):
        e = np.asarray(arrays["error_norm"], dtype=np.float64)
        if normalised and len(e) and e[0] > 0:
            e = e / e[0]
        ax.plot(arrays["frame_index"], e, color=color, ls=ls, lw=1.6, label=label)
    ax.set_xlabel("frame k")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if normalised:
        ax.set_ylabel("‖e(k)‖ / ‖e(first frame)‖")
        ax.set_title("Shape error relative to the first frame: TC vs plain ZoomOut")
    else:
        ax.set_ylabel("‖e(k)‖ [m]")
        ax.set_title("Shape error: time-consistent map vs plain ZoomOut per frame")
        if m:
            root = float(np.sqrt(m))
            sec = ax.secondary_yaxis("right", functions=(lambda v: v / root, lambda v: v * root))
            sec.set_ylabel("RMS point error ‖e‖/√M [m]")
    _caption(
        fig,
        f"‖e(k)‖: Euclidean norm of all 3M stacked coordinates of E(k) = X(k) − Y[π(k)] "
        f"(M = {m} tracked points), metres; it grows with √M. Right axis: the same curve as "
        "‖e‖/√M, the RMS distance from a tracked point to its matched target vertex."
        if not normalised
        else f"‖e(k)‖: Euclidean norm of all 3M stacked coordinates of E(k) = X(k) − Y[π(k)] "
        f"(M = {m}), divided by its value at the first mapped frame.",
    )
    return fig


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
    path : the file to write (``.png``, ``.svg`` or ``.pdf``).
    """
    fig = _figure(figsize=(7, 5.5))
    ax, axh = fig.subplots(2, 1)
    data = [1e3 / np.asarray(v)[np.asarray(v) > 0] for v in (tc_ms, ntc_ms)]
    try:
        bp = ax.boxplot(data, orientation="horizontal", widths=0.6, patch_artist=True)
    except TypeError:  # matplotlib < 3.10
        bp = ax.boxplot(data, vert=False, widths=0.6, patch_artist=True)
    ax.set_yticks([1, 2], ["TC (ours)", "NTC (ZoomOut)"])
    for box, color, ls in zip(bp["boxes"], (TC_COLOR, NTC_COLOR), ("-", "--"), strict=True):
        box.set(facecolor="white", edgecolor=color, linestyle=ls, linewidth=1.5)
    for line, color in zip(bp["medians"], (TC_COLOR, NTC_COLOR), strict=True):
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

    Points are sorted by their mean TC error over the sequence. The colour scale ends at the
    99th percentile of both methods' errors; when larger errors exist the colourbar has an arrow
    and its label gives the clip value and the maximum. Hidden point-frames (``visible`` False:
    the row is carried by the smooth displacement field, not measured) are shaded grey.
    """
    return _save(point_error_figure(tc, ntc), path)


def point_error_figure(tc: Mapping[str, NDArray[Any]], ntc: Mapping[str, NDArray[Any]]) -> Any:
    """The figure of :func:`plot_point_errors` (a matplotlib ``Figure``)."""
    e_tc = np.asarray(tc["point_error"])
    e_ntc = np.asarray(ntc["point_error"])
    k = np.asarray(tc["frame_index"])
    order = np.argsort(e_tc.mean(axis=0)) if len(e_tc) else np.arange(0)
    both = np.concatenate([e_tc.ravel(), e_ntc.ravel()])
    vmax = float(np.percentile(both, 99)) if both.size else 1.0
    vmax = vmax if vmax > 0 else 1.0
    top = float(both.max()) if both.size else 0.0
    clipped = top > vmax * (1 + 1e-9)
    fig = _figure(figsize=(8, 7.5))
    axes = fig.subplots(3, 1, sharex=True)
    extent = (float(k[0]) - 0.5, float(k[-1]) + 0.5, -0.5, e_tc.shape[1] - 0.5) if len(k) else None
    for ax, e, title in (
        (axes[0], e_tc, "‖E(k)[m]‖, TC"),
        (axes[1], e_ntc, "‖E(k)[m]‖, NTC (plain ZoomOut)"),
    ):
        im = ax.imshow(e[:, order].T, aspect="auto", origin="lower", cmap="viridis",
                       vmin=0, vmax=vmax, extent=extent, interpolation="nearest")  # fmt: skip
        if "visible" in tc and np.size(tc["visible"]) and not np.all(tc["visible"]):
            hidden = ~np.asarray(tc["visible"], dtype=bool)[:, order].T
            ax.imshow(np.ma.masked_where(~hidden, hidden.astype(float)), aspect="auto",
                      origin="lower", cmap="gray", vmin=0, vmax=2, alpha=0.7, extent=extent,
                      interpolation="nearest")  # fmt: skip
            title += " (grey: hidden, carried)"
        ax.set_ylabel("tracked point m\n(sorted by mean TC error)")
        ax.set_title(title)
    label = "point error ‖X(k)[m] − Y[π(k)[m]]‖ [m]"
    if clipped:
        label += f"\nclipped at the 99th percentile {vmax:.3g} m (max {top:.3g} m)"
    fig.colorbar(im, ax=axes[:2], label=label, extend="max" if clipped else "neither")
    ax = axes[2]
    for e, color, name in ((e_tc, TC_COLOR, "TC"), (e_ntc, NTC_COLOR, "NTC")):
        mu, sd = e.mean(axis=1), e.std(axis=1)
        ax.plot(k, mu, color=color, label=f"mean {name}")
        ax.fill_between(k, mu - sd, mu + sd, color=color, alpha=0.2, label=f"±σ {name}")
    ax.set_xlabel("frame k")
    ax.set_ylabel("point error [m]")
    ax.legend(fontsize=8, ncol=2)
    ax.grid(alpha=0.3)
    return fig


def mapping_ms(folder: str | os.PathLike[str]) -> NDArray[np.float64]:
    """(K,) ms of basis + icp + track + map of each mapped frame, from ``folder/frames.csv``."""
    path = Path(folder) / "frames.csv"
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.DictReader(fh) if r["status"] == "mapped"]
        stages = ("basis_ms", "icp_ms", "track_ms", "map_ms")
        ms = [sum(float(r[s]) for s in stages if r.get(s)) for r in rows]
    except (OSError, UnicodeDecodeError, KeyError, ValueError, csv.Error) as err:
        msg = f"{path}: not a tcmap frames.csv ({err})"
        raise InputError(msg) from err
    return np.array(ms, dtype=np.float64)


def write_compare_plots(
    folder: str | os.PathLike[str],
    fmt: str = "png",
    *,
    arrays: Mapping[str, Mapping[str, NDArray[Any]]] | None = None,
    normalised: bool = False,
    out_dir: str | os.PathLike[str] | None = None,
) -> list[str]:
    """Write the three plots of a compare folder (``tc/``, ``ntc/``); return their names.

    ``arrays``: the two methods' maps.npz arrays when already loaded (else read from the folder).
    ``out_dir``: where to write them (default: the compare folder). Nothing is written for a
    run without mapped frames.
    """
    out = Path(folder)
    dest = Path(out_dir) if out_dir is not None else out
    names = plot_names(fmt)
    if arrays is None:
        from tcmap_cli.render.outputs import load_arrays

        arrays = {m: load_arrays(out / m / "maps.npz") for m in ("tc", "ntc")}
    tc, ntc = arrays["tc"], arrays["ntc"]
    if not len(tc["frame_index"]):
        return []
    ms = {m: mapping_ms(out / m) for m in ("tc", "ntc")}
    plot_error_norms(tc, ntc, dest / names[0], normalised=normalised)
    plot_rates(ms["tc"][1:], ms["ntc"][1:], tc["n_retrieved"], dest / names[1])
    plot_point_errors(tc, ntc, dest / names[2])
    return list(names)


def render_plots(
    folder: str | os.PathLike[str],
    out_dir: str | os.PathLike[str] | None = None,
    *,
    fmt: str = "png",
    normalised: bool = False,
    overwrite: bool = False,
) -> list[Path]:
    """``tcmap render --plots``: (re)draw a compare folder's plots, e.g. as SVG or normalised.

    The three files are claimed under the output policy (an existing one is refused without
    ``overwrite``; the files read are never written). Returns the paths written.

    Raises
    ------
    InputError
        ``folder`` is not a compare output, or has no mapped frames; OutputError for a refused
        destination.
    """
    import contextlib

    from tcmap_cli.io.output import claim_file, make_folder
    from tcmap_cli.render.outputs import load_output

    data = load_output(folder)
    if data.kind != "compare":
        msg = f"{data.folder}: --plots compares TC and NTC: give a `tcmap compare` output folder"
        raise InputError(msg)
    if not len(data.index):
        msg = f"{data.folder}: no mapped frames to plot"
        raise InputError(msg)
    dest = Path(out_dir) if out_dir is not None else data.folder
    paths = [dest / name for name in plot_names(fmt)]
    with contextlib.ExitStack() as stack:
        for path in paths:
            stack.enter_context(claim_file(path, overwrite=overwrite, inputs=data.files))
        make_folder(dest)
        write_compare_plots(data.folder, fmt, normalised=normalised, out_dir=dest)
    return paths
