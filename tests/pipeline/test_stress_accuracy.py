"""Ground-truth accuracy on the stress scenarios (tests/fixtures/scenarios), 640×480, 40 frames.

Seed 0 of each scenario is simulated, segmented with the object colour given (perception is not
what is tested), mapped by TC and NTC in one pass and scored (units of √target area). Where the
mapper meets the goal (map error ≤ 0.04, tracking median ≤ 0.03 and p90 ≤ 0.08, jumps ≤ 0.3 %)
the goal is asserted (``GOAL_MET``); where it does not yet, ``REGRESSION_GUARDS`` holds the
measured figure plus a margin, so that a regression fails — those are not the goal. ``tests/bench/bench_accuracy.py`` prints the full table (seeds 0–2).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tcmap_cli.perception import SegmentOptions
from tcmap_cli.perception.segmentation import rgb_to_lab
from tcmap_cli.pipeline import GroundTruth, open_frame_source, run_compare
from tcmap_cli.pipeline.target import resolve_target

SCENARIOS = Path(__file__).resolve().parents[1] / "fixtures" / "scenarios"
GOAL = {"map_error_mean": 0.04, "tracking_median": 0.03, "tracking_p90": 0.08,
        "jump_fraction": 0.003}  # fmt: skip
#: Scenarios whose seed 0 meets the goal (the U on every seed): the goal itself is asserted.
#: The U, measured here 0.033 / 0.023 / 0.060 / 0.13 % (seeds 1–2 0.031–0.035 / 0.020–0.023 /
#: 0.050–0.060 / 0.04 %; 0.035 / 0.021 / 0.069 / 0.05 % with the tracking's 3-D term at 3
#: and hidden points at full area in its match); before the strain fit ran in every frame of an isometric
#: sequence 0.043 / 0.031 / 0.195 / 0.82 %, and before its surface came from the closest point
#: 0.039 / 0.020 / 0.100 / 0.15 %.
#: The sheet under the plate, measured here (perceived on the fly) 0.035 / 0.021 / 0.055 / 0.11 %
#: (0.034 / 0.022 / 0.070 / 0.24 % with that tracking term at 3 and no map hysteresis); before a displacement fit much faster than the last frames' was rejected 0.049 / 0.024 /
#: 0.126 / 0.48 % (frame 27: the plate's edge lost its occlusion flag and pinned the sheet).
#: From the ingest folder 0.036 / 0.021 / 0.055 / 0.11 %; seed 2 still misses the goal (p90
#: 0.097, jumps 0.19 %; 0.074 and 0.51 % on the fly before), see docs/mapper.md.
GOAL_MET = {"square-twist": GOAL, "hat-fold": GOAL, "sheet-u": GOAL, "sheet-occluded": GOAL}
#: Regression guards, NOT the goal: scenarios that miss it (bench_accuracy.py, seeds 0–2), with
#: the measured seed-0 figure plus a margin for the seed-to-seed spread, so a regression fails.
REGRESSION_GUARDS = {
    # measured 0.035 / 0.035 / 0.125 / 0.02 % (0.038 / 0.030 / 0.149 / 0.05 % with the tracking's
    # 3-D term at 3; map 0.051 before the normals entered the map)
    "beam-twist": {**GOAL, "map_error_mean": 0.045, "tracking_median": 0.04, "tracking_p90": 0.17},
}
CEILINGS = {**GOAL_MET, **REGRESSION_GUARDS}


@pytest.fixture(scope="module")
def scored(tmp_path_factory):
    from tcmap_cli.sim import RenderOptions, d415_camera, load_scenario, write_simulation

    cache = {}

    def get(name):
        if name not in cache:
            data = tmp_path_factory.mktemp(name)
            write_simulation(data, load_scenario(SCENARIOS / f"{name}.yaml"),
                             d415_camera(640, 480), RenderOptions(), seed=0)  # fmt: skip
            rec = data / "recording.mcap"
            seg = SegmentOptions(color_lab=rgb_to_lab(RenderOptions().object_rgb))
            target = resolve_target(rec, data / "target.ply", None, open_frame_source)
            with open_frame_source(rec, seg_opts=seg) as src:
                comp = run_compare(src, target, data / "out",
                                   groundtruth=GroundTruth.load(data / "groundtruth.npz"))  # fmt: skip
            cache[name] = (comp["methods"], data / "out")
        return cache[name]

    return get


@pytest.mark.slow
@pytest.mark.parametrize("scenario", sorted(CEILINGS))
def test_stress_scenario_accuracy(scored, scenario):
    methods, _ = scored(scenario)
    g = methods["tc"]["groundtruth"]
    for key, ceiling in CEILINGS[scenario].items():
        assert g[key] <= ceiling, (scenario, key, g)
    assert g["map_error_mean"] < methods["ntc"]["groundtruth"]["map_error_mean"], scenario


@pytest.mark.slow
def test_occluded_points_are_flagged_in_maps_npz(scored):
    import numpy as np

    _, out = scored("sheet-occluded")
    with np.load(out / "tc" / "maps.npz") as z:
        vis, x = z["visible"], z["tracked_points"]
    assert vis.dtype == bool and vis.shape == x.shape[:2]
    assert vis[0].all() and 0.01 < 1 - vis.mean() < 0.5  # the plate hides 19–25 % of the image
