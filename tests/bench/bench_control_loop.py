"""Benchmark (not collected by pytest): the loopback closed loop and a fault-injection run.

    OMP_NUM_THREADS=1 python tests/bench/bench_control_loop.py [--repeats 5]

Runs the example irb120.yaml against stub robots on 127.0.0.1 with the built-in linear sheet
(M = 64 points), and prints the error reduction, the control rate and per-stage medians; then
the same run with the right robot's connection dropping at its 10th MoveL.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import tempfile
from pathlib import Path

import yaml

from tcmap_cli.control.config import example_config_text, parse_config
from tcmap_cli.control.loop import RunLog, run_control
from tcmap_cli.control.sources import LinearSheetSource
from tcmap_cli.robot.cell import RobotCell
from tcmap_cli.robot.stub import Fault, run_stubs


def one_run(config, out: Path, faults=None):
    with run_stubs(config, ephemeral=True, faults=faults) as (bound, stubs):

        def poses():
            return {r.name: stubs[r.name].tcp_pose(r.tool, r.work_object) for r in bound.robots}

        log = RunLog(out)
        with RobotCell(bound, log.trace) as cell:
            cell.connect()
            res = run_control(LinearSheetSource(bound.robots, poses), cell, bound.control, log)
        moves_at_stubs = {n: sum(r.startswith("01 ") for r in s.requests) for n, s in stubs.items()}
        last = {n: s.requests[-1] for n, s in stubs.items()}
    return res, moves_at_stubs, last


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--iterations", type=int, default=60)
    args = ap.parse_args()
    cfg = parse_config(yaml.safe_load(example_config_text()), "example_irb120.yaml")
    cfg = dataclasses.replace(
        cfg, control=dataclasses.replace(cfg.control, max_iterations=args.iterations, stop_ratio=0)
    )
    rates, reductions, per_stage = [], [], {"law": [], "move": [], "observe": [], "total": []}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeats):
            res, _, _ = one_run(cfg, Path(tmp) / f"run{i}")
            rates.append(res.control_rate_hz)
            reductions.append(res.reduction)
            for rec in res.iterations:
                if rec.phase == "control":
                    for k in per_stage:
                        per_stage[k].append(rec.timings_ms[k])
        print("loopback closed loop:", json.dumps(res.summary()))
        print(
            f"  reduction median {statistics.median(reductions):.3f} "
            f"(min {min(reductions):.3f}) over {args.repeats} runs"
        )
        print(f"  control rate median {statistics.median(rates):.0f} Hz")
        print(
            "  per control iteration, median ms:",
            {k: round(statistics.median(v), 3) for k, v in per_stage.items()},
        )
        faults = {"right": [Fault("drop", code=1, after=9)]}
        res, moves, last = one_run(cfg, Path(tmp) / "fault", faults)
        print("fault injection (right drops at its 10th MoveL):", json.dumps(res.summary()))
        print(
            f"  MoveL seen by stubs {moves} (sum {sum(moves.values())}); iterations logged "
            f"{len(res.iterations)}; last request per stub {last}"
        )


if __name__ == "__main__":
    main()
