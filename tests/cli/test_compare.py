"""`tcmap compare --ntc`: both exports, comparison.json, the three plots."""

from __future__ import annotations

import json

import matplotlib.image as mpimg
import numpy as np
import pytest
from click.testing import CliRunner

from tcmap_cli.cli.main import cli
from tests.cli.conftest import short_recording

SHORT = 10


@pytest.fixture(scope="module")
def short(sample, tmp_path_factory):
    return short_recording(sample, tmp_path_factory.mktemp("short"), SHORT)


def test_compare_writes_everything(short, sample, tmp_path):
    out = tmp_path / "cmp"
    args = ["compare", "--ntc", str(short), "--target", str(sample / "target.ply"), "-o", str(out),
            "--groundtruth", str(sample / "groundtruth.npz")]  # fmt: skip
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0, r.output
    assert r.stdout.startswith(
        f"{out}: comparison.json, error_norm.png, rates.png, point_error.png"
    )
    assert "TC :" in r.stdout and "NTC:" in r.stdout and "map error mean" in r.stdout
    comp = json.loads((out / "comparison.json").read_text())
    assert set(comp["methods"]) == {"tc", "ntc"}
    for m in ("tc", "ntc"):
        block = comp["methods"][m]
        assert block["frames"] == SHORT
        for key in ("map_jumps", "map_jump_fraction", "error_norm_total_variation_m",
                    "hz_median", "hz_p5", "groundtruth"):  # fmt: skip
            assert block[key] is not None, key
        with np.load(out / m / "maps.npz") as z:
            assert z["tracked_points"].shape[0] == SHORT
        assert json.loads((out / m / "summary.json").read_text())["method"] == m
    tc, ntc = comp["methods"]["tc"], comp["methods"]["ntc"]
    assert ntc["groundtruth"]["map_error_mean"] > 5 * tc["groundtruth"]["map_error_mean"]
    assert ntc["error_norm_mean_m"] > tc["error_norm_mean_m"]
    for name in ("error_norm.png", "rates.png", "point_error.png"):
        img = mpimg.imread(out / name)
        assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 600, name
        assert img[..., :3].std() > 0.05, name  # not blank
    # the same folder again needs --overwrite
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 2 and "use --overwrite" in r.stderr
