"""Comparison plots: one y-axis, clipping marked, each format, captions that say what ‖e‖ is."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from tcmap_cli.errors import InputError
from tcmap_cli.render.outputs import load_arrays
from tcmap_cli.render.plots import (
    PLOT_FORMATS,
    error_norm_figure,
    plot_names,
    point_error_figure,
    write_compare_plots,
)


def _arrays(folder):
    return {m: load_arrays(folder / m / "maps.npz") for m in ("tc", "ntc")}


def _with_ntc_error(arrays, scale):
    ntc = dict(arrays["ntc"])
    ntc["error_norm"] = arrays["tc"]["error_norm"] * scale
    return {"tc": arrays["tc"], "ntc": ntc}


def test_error_norms_share_one_y_axis(compare_folder):
    arrays = _with_ntc_error(_arrays(compare_folder), 10.0)
    fig = error_norm_figure(arrays["tc"], arrays["ntc"])
    main = [ax for ax in fig.axes if ax.get_lines()]
    assert len(main) == 1  # both curves on one axis: heights compare directly
    ax = main[0]
    assert len(ax.get_lines()) == 2
    assert ax.get_ylim()[1] >= 10 * arrays["tc"]["error_norm"].max()
    assert ax.get_ylabel() == "‖e(k)‖ [m]"
    # the right-hand axis is the same curve as ‖e‖/√M (M = 4), not a second range
    (sec,) = ax.child_axes
    assert sec.get_ylabel().startswith("RMS point error ‖e‖/√M")
    assert "3M stacked coordinates" in fig.texts[0].get_text()
    norm = error_norm_figure(arrays["tc"], arrays["ntc"], normalised=True)
    (ax,) = [a for a in norm.axes if a.get_lines()]
    first = [line.get_ydata()[0] for line in ax.get_lines()]
    np.testing.assert_allclose(first, [1.0, 1.0])


def test_point_error_colourbar_marks_clipping(compare_folder):
    arrays = _arrays(compare_folder)
    ntc = dict(arrays["ntc"])
    pe = np.array(ntc["point_error"], copy=True)
    pe[0, 0] = 50.0  # one outlier above the 99th percentile
    ntc["point_error"] = pe
    fig = point_error_figure(arrays["tc"], ntc)
    (cbar,) = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
    assert cbar._colorbar.extend == "max"
    assert "clipped at the 99th percentile" in cbar.get_ylabel()
    assert "max 50 m" in cbar.get_ylabel()
    fig = point_error_figure(arrays["tc"], arrays["tc"])  # no outlier: nothing clipped
    (cbar,) = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
    assert cbar._colorbar.extend == "neither" and "clipped" not in cbar.get_ylabel()


@pytest.mark.parametrize("fmt", PLOT_FORMATS)
def test_every_format_is_written(compare_folder, fmt):
    names = write_compare_plots(compare_folder, fmt)
    assert names == [f"error_norm.{fmt}", f"rates.{fmt}", f"point_error.{fmt}"]
    for name in names:
        data = (compare_folder / name).read_bytes()
        if fmt == "png":
            img = Image.open(compare_folder / name)
            assert img.info["dpi"] == pytest.approx((200, 200), abs=0.1)
            assert img.size[0] >= 7 * 200
        elif fmt == "svg":
            assert b"<svg" in data[:400]
        else:
            assert data.startswith(b"%PDF")
    if fmt == "svg":  # text stays text: the caption can be searched and edited
        text = (compare_folder / "error_norm.svg").read_text(encoding="utf-8")
        assert "3M stacked coordinates" in text
    assert not list(compare_folder.glob(".*tmp*"))


def test_bad_format():
    with pytest.raises(InputError, match="--plot-format 'gif': expected one of png, svg, pdf"):
        plot_names("gif")
