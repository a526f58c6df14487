"""Regression guards of the simulated closed loop: sample yaml, seed 0, the other scenarios.

The whole pipeline (ARAP → render → perceive → TC map → law → MoveL to stub robots), scored on
the TRUE error (the simulated mesh against the target configuration, ``sim.jsonl``).
Sheet-bend (the yaml's own scenario) is ``test_sim_source.py``'s sample run;
``tests/bench/bench_control_sim.py`` runs every seed. Neither scenario reaches its goal (−95 %
hat-lift, −90 % beam-stretch), so these are guards at the measured level, not goal tests: the
floors sit below the measured seed-0 reductions (hat-lift −97.6 %, beam-stretch −79.5 %, with
the sample's damping, rigid prior of L̂, workspace floor at the table and return to the
plateau's mean pose, and the loop's map weight by the kind of object; −94.7 / −81.6 % before
the last two; the loop's brute-force
map steps and the strain fit in every frame of a bending sequence; −79.6 / −76.4 % before the
prior and the table, −73.0 / −68.0 % without the prior) by a margin for the loop's chaos: the seed-0 runs ranged over −58 to −95 % on
the hat and −44 to −83 % on the beam across the mapper, renderer and law variants measured, so
these only catch a loop that no longer converges. (The hat's seed 0 was −92.5 % before the
strain fit ran in every frame; its eight-seed mean went −83.4 → −85.4 %.)
"""

import json
from pathlib import Path

import pytest

from tcmap_cli.control.config import load_config
from tcmap_cli.control.law import StopReason
from tcmap_cli.control.session import SourceChoice, run_session

YAML = Path(__file__).resolve().parents[2] / "sample_data" / "irb120.yaml"
HONEST = {StopReason.CONVERGED, StopReason.PLATEAU, StopReason.MAX_ITERATIONS, StopReason.DIVERGED}


@pytest.mark.slow
@pytest.mark.parametrize(
    ("scenario", "min_true_reduction"),
    [("hat-lift", 0.60), ("beam-stretch", 0.45)],
)
def test_regression_guard_simulated_loop_true_error(tmp_path, scenario, min_true_reduction):
    config = load_config(YAML)
    res = run_session(config, SourceChoice("sim", scenario=scenario), tmp_path)
    assert res.reason in HONEST, res.summary()  # no fault, no refusal
    true = [json.loads(s)["true_error_norm"] for s in (tmp_path / "sim.jsonl").open()]
    assert len(true) == len(res.iterations) + 1
    assert 1 - true[-1] / true[0] >= min_true_reduction, res.summary()
    assert len(res.control_norms) - 1 <= 250
