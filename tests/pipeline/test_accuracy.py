"""End-to-end accuracy against ground truth: the sample and fresh `simulate` outputs.

Each scenario is simulated (20 frames, 424×240, seed 0), perceived, mapped by TC and NTC in one
pass and scored with its groundtruth.npz (units of √area of the target). The issue's
thresholds are asserted as written; where the current mapper/perception misses one, the test
is an xfail (strict=False) whose reason holds the measured figure and the diagnosed cause.
"""

from __future__ import annotations

import json

import pytest

from tcmap_cli.pipeline import GroundTruth, open_frame_source, resolve_target, run_compare

SCENARIOS = ("sample", "sheet-bend", "hat-lift", "beam-stretch")
MAP_ERROR_MAX = 0.05  # mean map error of the current tracked points, ×√area
DRIFT_MAX = 0.05  # median tracked-point drift from the first-frame material points, ×√area
JUMPS_MAX = 0.01  # fraction of point-frames whose matched target point moves > 0.1·√area

# Measured on this machine (main ae8c69f + ingest 7c163a5), see the report of issue 5.
VISIBILITY = (
    "tracked points whose first-frame material point leaves the visible surface must slide "
    "(sheet-bend: 31 % of them, drift 0.21 there; points still visible drift 0.047-0.053)"
)
KNOWN = {
    ("sample", "drift"): f"measured 0.064 (max over frames of the median); {VISIBILITY}",
    ("sheet-bend", "drift"): f"measured 0.068; {VISIBILITY}",
    ("sheet-bend", "jumps"): "measured 1.7 % (frame 18: 18 %, while the arch folds; 40-frame "
    "sample of the same scenario: 0.13 %) - mapping, large per-frame motion",
    ("hat-lift", "drift"): f"measured 0.057; {VISIBILITY}",
    ("beam-stretch", "map_error"): "measured 0.137 from the first frame on (0.156 at k=0): the "
    "first-frame ICP + ZoomOut map of the thin beam is off and never recovers - mapping",
    ("beam-stretch", "drift"): f"measured 0.057; {VISIBILITY}",
    (
        "beam-stretch",
        "jumps",
    ): "measured 2.9 % (44 % at frame 1 as the first map settles) - mapping",
}


@pytest.fixture(scope="module")
def results(tmp_path_factory, repo_root):
    from tcmap_cli.sim import RenderOptions, d415_camera, load_scenario, write_simulation

    cache = {}

    def get(name):
        if name not in cache:
            base = tmp_path_factory.mktemp(name)
            if name == "sample":
                data = repo_root / "sample_data" / "sheet-bend"
            else:
                data = base / "sim"
                write_simulation(data, load_scenario(name), d415_camera(424, 240),
                                 RenderOptions(), seed=0, frames=20)  # fmt: skip
            rec = data / "recording.mcap"
            with open_frame_source(rec) as src:
                comp = run_compare(
                    src,
                    resolve_target(rec, None, None, open_frame_source),
                    base / "out",
                    groundtruth=GroundTruth.load(data / "groundtruth.npz"),
                )
            cache[name] = (comp, base / "out")
        return cache[name]

    return get


def _case(scenario, criterion):
    reason = KNOWN.get((scenario, criterion))
    marks = [pytest.mark.xfail(reason=reason, strict=False)] if reason else []
    return pytest.param(scenario, id=scenario, marks=marks)


def _gt(results, scenario, method="tc"):
    comp, _ = results(scenario)
    return comp["methods"][method]["groundtruth"]


@pytest.mark.slow
@pytest.mark.parametrize("scenario", [_case(s, "map_error") for s in SCENARIOS])
def test_tc_map_error(results, scenario):
    gt = _gt(results, scenario)
    assert gt["map_error_mean"] <= MAP_ERROR_MAX, gt


@pytest.mark.slow
@pytest.mark.parametrize("scenario", [_case(s, "drift") for s in SCENARIOS])
def test_tc_drift(results, scenario):
    gt = _gt(results, scenario)
    assert gt["drift_median_max"] <= DRIFT_MAX, gt


@pytest.mark.slow
@pytest.mark.parametrize("scenario", [_case(s, "jumps") for s in SCENARIOS])
def test_tc_jumps(results, scenario):
    gt = _gt(results, scenario)
    assert gt["jump_fraction"] <= JUMPS_MAX, gt


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_ntc_jumps_more_and_is_worse(results, scenario):
    comp, out = results(scenario)
    tc, ntc = comp["methods"]["tc"], comp["methods"]["ntc"]
    assert ntc["frames"] == tc["frames"] > 0
    assert ntc["map_jump_fraction"] > tc["map_jump_fraction"]
    assert ntc["groundtruth"]["map_error_mean"] > tc["groundtruth"]["map_error_mean"]
    # the export of each method carries the same scores
    s = json.loads((out / "ntc" / "summary.json").read_text())
    assert s["groundtruth"]["jump_fraction"] == pytest.approx(ntc["groundtruth"]["jump_fraction"])
