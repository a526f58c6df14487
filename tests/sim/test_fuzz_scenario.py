"""Fuzzed scenario descriptions: a valid Scenario, or a SimulationError naming the key."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from tcmap_cli.sim import SCENARIOS, Scenario, parse_scenario
from tests.fuzzing import fuzz, mutated, parse_or_tcmap_error

BASES = [{"name": k, **v} for k, v in SCENARIOS.items()]
#: the perception helper's scene options, so mutations reach them too
BASES[0] = {
    **BASES[0],
    "object": {"color": "#eb5014"},
    "light": {"direction": [1, 0, 1], "intensity": 0.8, "ambient": 0.3},
    "distractors": [
        {
            "type": "box",
            "center": [0.2, 0.1, 0.03],
            "size": [0.05, 0.05, 0.06],
            "color": [32, 80, 192],
        }
    ],
    "occluders": [{"center": [0, 0, 0.1], "size": [0.05, 0.05, 0.05], "attach": "left"}],
}


@fuzz(60)
@given(doc=st.sampled_from(BASES).flatmap(mutated))
def test_scenarios(doc):
    sc = parse_or_tcmap_error(parse_scenario, doc)
    if sc is not None:
        assert isinstance(sc, Scenario) and sc.frames >= 2 and sc.grippers
        assert np.isfinite(sc.rest.vertices).all() and np.isfinite(sc.camera_pose).all()
