"""Benchmark (not collected by pytest): the simulated closed loop, scenario × seed.

    OMP_NUM_THREADS=1 python tests/bench/bench_control_sim.py [--scenarios sheet-bend ...]
        [--seeds 0 1 2 3] [--max-iterations N] [--fault-after 15] [--robots YAML]

Each run is ``tcmap control --robots sample_data/irb120.yaml --sim SCENARIO`` with the seed
set in the yaml's ``control.seed`` (ARAP → render → perceive → TC map → control law → MoveL
over loopback to stub robots). Prints one row per run: stop reason, control iterations, the
reduction of the mapper's ‖e‖ and of the TRUE error (simulated mesh against the target,
``sim.jsonl``), the control rate, the per-stage medians (ms), the mapping checks that
warned (``tcmap_cli.mapping.checks``: area, hidden, facing, slide) with the observation each
first fired at and the thread CPU the checks took per observation. Then, unless
``--fault-after 0``, the first scenario and seed again with the right robot's connection
dropping at one of its MoveL (executed, no reply): stop reason and what the stubs received.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tcmap_cli._threads import single_thread_blas
from tcmap_cli.control.config import load_config
from tcmap_cli.control.session import SourceChoice, run_session
from tcmap_cli.mapping.checks import RunChecks
from tcmap_cli.robot.stub import Fault

YAML = Path(__file__).resolve().parents[2] / "sample_data" / "irb120.yaml"
STAGES = ("arap", "render", "perceive", "map", "law", "move", "checks", "total")
#: warning line openings → the check's short name
CHECKS = {"the retrieved surface is larger": "area", "more than 40 %": "hidden",
          "beside surface that faces": "facing", "the surface slid along": "slide"}  # fmt: skip


class _Warned(logging.Handler):
    """The checks' live lines of a run: short name → observation it first fired at."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.fired: dict[str, int] = {}

    def emit(self, record: logging.LogRecord) -> None:
        msg = record.getMessage()
        if "the run goes on)" in msg:
            name = next((v for k, v in CHECKS.items() if k in msg), "?")
            self.fired.setdefault(name, int(msg.rsplit("(observation ", 1)[1].split(";")[0]))


_cpu = [0.0, 0]  # thread CPU s in RunChecks.add + newly_fired, calls of add


def _timed(fn):
    def wrapper(*a, **kw):
        t0 = time.thread_time()
        try:
            return fn(*a, **kw)
        finally:
            _cpu[0] += time.thread_time() - t0
            _cpu[1] += fn.__name__ == "add"

    return wrapper


RunChecks.add = _timed(RunChecks.add)  # type: ignore[method-assign]
RunChecks.newly_fired = _timed(RunChecks.newly_fired)  # type: ignore[method-assign]


def _change(reduction: float) -> str:
    """A reduction (0.9 = the error fell by 90 %) as the error's change: "−90.0 %", "+55.8 %"."""
    return f"{-100 * reduction + 0.0:+.1f} %".replace("-", "−")  # + 0.0: no "−0.0"


def one_run(config, scenario: str, out: Path, faults=None):
    warned = _Warned()
    logging.getLogger("tcmap_cli.control.loop").addHandler(warned)
    _cpu[:] = [0.0, 0]
    try:
        res = run_session(config, SourceChoice("sim", scenario=scenario), out, faults=faults)
    finally:
        logging.getLogger("tcmap_cli.control.loop").removeHandler(warned)
    lines = (out / "sim.jsonl").read_text().splitlines()
    true = [json.loads(s)["true_error_norm"] for s in lines]
    return res, true, (warned.fired, 1000 * _cpu[0] / max(_cpu[1], 1))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenarios", nargs="+", default=["sheet-bend", "hat-lift", "beam-stretch"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    ap.add_argument("--max-iterations", type=int, default=None)
    ap.add_argument("--fault-after", type=int, default=15, help="right's MoveL that fails")
    ap.add_argument(
        "--set", nargs="+", default=[], metavar="KEY=VALUE",
        help="override control options of the yaml, e.g. --set dither=0.3",
    )  # fmt: skip
    ap.add_argument("--keep", type=Path, default=None, help="keep every run's files here")
    ap.add_argument(
        "--robots", type=Path, default=YAML,
        help="the robots yaml to run (default sample_data/irb120.yaml)",
    )  # fmt: skip
    args = ap.parse_args()
    base = load_config(args.robots)
    base = dataclasses.replace(base, control=_override(base.control, args.set))
    if args.max_iterations is not None:
        base = dataclasses.replace(
            base, control=dataclasses.replace(base.control, max_iterations=args.max_iterations)
        )
    print(
        "| scenario | seed | ‖e‖ | true error | control iterations | stop | Hz | median ms "
        "| warned (first observation) | checks CPU ms/observation |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    means: dict[str, list[float]] = {}
    with single_thread_blas(), tempfile.TemporaryDirectory() as tmp_dir:
        tmp = args.keep if args.keep is not None else Path(tmp_dir)
        for scenario in args.scenarios:
            for seed in args.seeds:
                cfg = dataclasses.replace(
                    base, control=dataclasses.replace(base.control, seed=seed)
                )
                res, true, (warned, cpu_ms) = one_run(cfg, scenario, tmp / f"{scenario}-{seed}")
                means.setdefault(scenario, []).append(1 - true[-1] / true[0])
                ctrl = [r for r in res.iterations if r.phase == "control"]
                med = {
                    k: statistics.median(r.timings_ms.get(k, np.nan) for r in ctrl) for k in STAGES
                }
                print(
                    f"| {scenario} | {seed} | {_change(res.reduction)} | "
                    f"{_change(1 - true[-1] / true[0])} | {len(ctrl)} | "
                    f"{res.reason.value} | {res.control_rate_hz:.1f} | "
                    + " ".join(
                        f"{k} {v:.1f}" if k == "checks" else f"{k} {v:.0f}" for k, v in med.items()
                    )
                    + f" | {', '.join(f'{k} {v}' for k, v in warned.items()) or '-'} | "
                    + f"{cpu_ms:.2f} |",
                    flush=True,
                )
        print(
            "mean true error reduction: "
            + ", ".join(f"{k} {_change(statistics.mean(v))}" for k, v in means.items())
        )
        if args.fault_after > 0:
            fault_run(base, args.scenarios[0], args.seeds[0], args.fault_after, tmp)


def _override(opts, pairs: list[str]):
    """``opts`` with ``KEY=VALUE`` pairs applied (each value parsed as the field's type)."""
    changes = {}
    for pair in pairs:
        key, _, text = pair.partition("=")
        kind = type(getattr(opts, key))
        changes[key] = text.lower() in ("1", "true", "yes") if kind is bool else kind(text)
    return dataclasses.replace(opts, **changes)


def fault_run(base, scenario: str, seed: int, after: int, tmp: Path) -> None:
    cfg = dataclasses.replace(base, control=dataclasses.replace(base.control, seed=seed))
    faults = {"right": [Fault("drop", code=1, after=after - 1)]}
    res, _, _ = one_run(cfg, scenario, tmp / "fault", faults)
    trace = [json.loads(s) for s in (tmp / "fault" / "trace.jsonl").read_text().splitlines()]
    print(
        f"fault injection (right's MoveL #{after} executed, connection dropped before the "
        f"reply): stop {res.reason.value} after {len(res.iterations)} recorded iterations, "
        f"{res.n_moves_sent} MoveL sent by tcmap, {len(trace)} trace events; {res.message}"
    )


if __name__ == "__main__":
    main()
