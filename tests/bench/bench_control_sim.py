"""Benchmark (not collected by pytest): the full simulated closed loop and a fault-injection run.

    OMP_NUM_THREADS=1 python tests/bench/bench_control_sim.py [--seeds 0 1 2] [--fault-after 15]

Runs ``sample_data/irb120.yaml`` (scenario sheet-bend: ARAP → render 424×240 → perceive → TC
map → control law → MoveL over loopback to stub robots) once per seed and prints the error
reduction seen by the loop (mapper's ‖e‖), the true one (simulated mesh against the target),
the control rate and per-stage medians. Then the first seed again with the right robot's
connection dropping at one of its MoveL (executed, no reply): the stop reason, the moves each
stub received and the last request each stub saw.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from tcmap_cli.control.config import load_config
from tcmap_cli.control.loop import RunLog, run_control
from tcmap_cli.control.sim_source import SimShapeSource
from tcmap_cli.robot.cell import RobotCell
from tcmap_cli.robot.stub import Fault, run_stubs

YAML = Path(__file__).resolve().parents[2] / "sample_data" / "irb120.yaml"
STAGES = ("arap", "render", "perceive", "map", "law", "move", "observe", "total")


def one_run(config, out: Path, faults=None):
    with run_stubs(config, ephemeral=True, faults=faults) as (bound, stubs):

        def poses():
            return {r.name: stubs[r.name].tcp_pose(r.tool, r.work_object) for r in bound.robots}

        source = SimShapeSource.from_scenario(
            config.scenario, robots=bound.robots, poses=poses, seed=config.control.seed
        )
        log = RunLog(out)
        with RobotCell(bound, log.trace) as cell:
            cell.connect()
            t0 = time.monotonic()
            res = run_control(source, cell, bound.control, log)
            wall = time.monotonic() - t0
        log.finish(res)
        source.close()
        moves = {n: sum(r.startswith("01 ") for r in s.requests) for n, s in stubs.items()}
        last = {n: s.requests[-1] for n, s in stubs.items()}
    return res, source.true_error_norms, moves, last, wall


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    ap.add_argument("--fault-after", type=int, default=15, help="right's MoveL that fails")
    args = ap.parse_args()
    base = load_config(YAML)
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            cfg = dataclasses.replace(base, control=dataclasses.replace(base.control, seed=seed))
            res, true, _, _, wall = one_run(cfg, Path(tmp) / f"run{seed}")
            ctrl = [r for r in res.iterations if r.phase == "control"]
            med = {k: statistics.median(r.timings_ms.get(k, np.nan) for r in ctrl) for k in STAGES}
            print(
                f"seed {seed}: {res.reason.value}, {len(ctrl)} control iterations "
                f"(+{len(res.iterations) - len(ctrl)} exploratory), ‖e‖ {res.initial_norm:.3f} → "
                f"{res.final_norm:.3f} m (−{100 * res.reduction:.1f} %), true "
                f"{true[0]:.3f} → {true[-1]:.3f} m (−{100 * (1 - true[-1] / true[0]):.1f} %), "
                f"{res.control_rate_hz:.1f} Hz, run {wall:.1f} s"
            )
            print("   median ms: " + "  ".join(f"{k} {v:.1f}" for k, v in med.items()))
        seed = args.seeds[0]
        cfg = dataclasses.replace(base, control=dataclasses.replace(base.control, seed=seed))
        faults = {"right": [Fault("drop", code=1, after=args.fault_after - 1)]}
        res, _, moves, last, wall = one_run(cfg, Path(tmp) / "fault", faults)
        print(
            f"fault injection (right's MoveL #{args.fault_after} executed, connection dropped "
            f"before the reply): stop {res.reason.value} after {len(res.iterations)} recorded "
            f"iterations, {res.n_moves_sent} MoveL sent by tcmap, received by the stubs {moves}, "
            f"last request per stub {last}; message: {res.message}"
        )
        print(
            f"   ‖e‖ {res.initial_norm:.3f} → {res.final_norm:.3f} m at the fault, run {wall:.1f} s"
        )


if __name__ == "__main__":
    main()
