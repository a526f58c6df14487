"""End-to-end accuracy against ground truth: the sample and fresh `simulate` outputs.

Each scenario is simulated (20 frames, 424×240, seed 0), perceived with the default segmentation,
mapped by TC and NTC in one pass and scored with its groundtruth.npz (units of √area of the
target). The issue's thresholds are asserted as written. (With the earlier segmentation default,
ΔE 25 with lightness weight 0.5, the shaded steep parts were lost late in each sequence and the
drift missed 0.05 on every scenario: 0.055–0.077.)
"""

from __future__ import annotations

import json

import pytest

from tcmap_cli.perception import SegmentOptions
from tcmap_cli.pipeline import GroundTruth, open_frame_source, resolve_target, run_compare

SCENARIOS = ("sample", "sheet-bend", "hat-lift", "beam-stretch")
MAP_ERROR_MAX = 0.05  # mean map error of the current tracked points, ×√area
DRIFT_MAX = 0.05  # median tracked-point drift from the first-frame material points, ×√area
JUMPS_MAX = 0.01  # fraction of point-frames whose matched target point moves > 0.1·√area


@pytest.fixture(scope="module")
def results(tmp_path_factory, repo_root):
    from tcmap_cli.sim import RenderOptions, d415_camera, load_scenario, write_simulation

    cache = {}

    data_dirs = {}

    def get(name):
        if name not in data_dirs:
            if name == "sample":
                data_dirs[name] = repo_root / "sample_data" / "sheet-bend"
            else:
                data_dirs[name] = tmp_path_factory.mktemp(name) / "sim"
                write_simulation(data_dirs[name], load_scenario(name), d415_camera(424, 240),
                                 RenderOptions(), seed=0, frames=20)  # fmt: skip
        if name not in cache:
            data = data_dirs[name]
            out = tmp_path_factory.mktemp(f"{name}-map") / "out"
            rec = data / "recording.mcap"
            with open_frame_source(rec, seg_opts=SegmentOptions()) as src:
                comp = run_compare(
                    src,
                    resolve_target(rec, None, None, open_frame_source),
                    out,
                    groundtruth=GroundTruth.load(data / "groundtruth.npz"),
                )
            cache[name] = (comp, out)
        return cache[name]

    return get


def _gt(results, scenario, method="tc"):
    comp, _ = results(scenario)
    return comp["methods"][method]["groundtruth"]


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_tc_map_error(results, scenario):
    gt = _gt(results, scenario)
    assert gt["map_error_mean"] <= MAP_ERROR_MAX, gt


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_tc_drift(results, scenario):
    gt = _gt(results, scenario)
    assert gt["drift_median_max"] <= DRIFT_MAX, gt


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_tc_jumps(results, scenario):
    gt = _gt(results, scenario)
    assert gt["jump_fraction"] <= JUMPS_MAX, gt


# Plain ZoomOut from C = I depends on the arbitrary signs of the eigenvectors, which are not
# reproducible from run to run (measured on the sample at ΔE 40 before eigsh got a fixed start vector, three identical runs: NTC jumps
# 0.33 %, 12.07 %, 12.07 %; TC 0.00 % each time). So NTC is compared with TC per scenario as
# "jumpier, or consistently wrong", and strictly on the jumps summed over the scenarios.


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_ntc_is_worse(results, scenario):
    comp, out = results(scenario)
    tc, ntc = comp["methods"]["tc"], comp["methods"]["ntc"]
    assert ntc["frames"] == tc["frames"] > 0
    jumpier = ntc["map_jump_fraction"] > tc["map_jump_fraction"]
    wrong = ntc["groundtruth"]["map_error_mean"] > 2 * tc["groundtruth"]["map_error_mean"]
    assert jumpier or wrong, (ntc, tc)
    # the export of each method carries the same scores
    s = json.loads((out / "ntc" / "summary.json").read_text())
    assert s["groundtruth"]["jump_fraction"] == pytest.approx(ntc["groundtruth"]["jump_fraction"])


@pytest.mark.slow
def test_ntc_jumps_more_over_the_scenarios(results):
    total = {"tc": 0.0, "ntc": 0.0}
    for scenario in SCENARIOS:
        comp, _ = results(scenario)
        for m in total:
            total[m] += comp["methods"][m]["map_jump_fraction"]
    assert total["ntc"] > 2 * total["tc"], total


@pytest.mark.slow
def test_tc_map_is_closer_than_ntc_everywhere(results, capsys):
    """TC's map error is below plain ZoomOut's on every scenario; prints the figures (-s)."""
    lines = []
    for scenario in SCENARIOS:
        comp, _ = results(scenario)
        tc, ntc = comp["methods"]["tc"], comp["methods"]["ntc"]
        g, gn = tc["groundtruth"], ntc["groundtruth"]
        lines.append(
            f"{scenario:13s} TC map error {g['map_error_mean']:.3f} drift {g['drift_median_max']:.3f}"
            f" jumps {100 * g['jump_fraction']:.2f} % | NTC map error {gn['map_error_mean']:.3f}"
            f" jumps {100 * gn['jump_fraction']:.2f} %"
        )
        assert g["map_error_mean"] < gn["map_error_mean"], (scenario, g, gn)
    with capsys.disabled():
        print("\n" + "\n".join(lines))
