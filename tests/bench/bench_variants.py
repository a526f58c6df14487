"""Accuracy of the mapper variants on synthetic ground truth (not collected by pytest).

Run: ``OMP_NUM_THREADS=1 python tests/bench/bench_variants.py``. Prints, per scenario and
variant, the TC map error (mean and max over frames), the tracked-point drift after the last
frame and the worst per-frame jump fraction, in units of √(target area); and the same for the
NTC baseline computed on the default variant's tracked points.
"""

from __future__ import annotations

import numpy as np

from tcmap_cli._threads import single_thread_blas
from tcmap_cli.bench.synthetic import SheetMotion, make_sequence, score_sequence
from tcmap_cli.mapping import MapperOptions, TargetModel, TimeConsistentMapper

SCENARIOS = {
    "sheet bend": SheetMotion(kind="bend"),
    "sheet bend+twist": SheetMotion(kind="bend-twist"),
    "sheet stretch 18%": SheetMotion(kind="stretch"),
    "thin beam stretch 18%": SheetMotion(kind="stretch", width=0.4, height=0.08, stretch=0.18),
}
VARIANTS = {
    "default": MapperOptions(),
    "paper (literal)": MapperOptions.literal(),
    "sign alignment": MapperOptions(align="sign"),
    "block warm start": MapperOptions(warm="block"),
    "vertex tracking": MapperOptions(tracking="vertex"),
    "no extrinsic": MapperOptions(
        extrinsic_weight=0.0, first_extrinsic_weight=0.0, track_extrinsic_weight=0.0
    ),
    "no 1st-frame extr.": MapperOptions(first_extrinsic_weight=0.0),
    "rigid extrinsic fit": MapperOptions(extrinsic_fit="rigid"),
    "J = I (no slant)": MapperOptions(slant=False),
    "step 4 (fast)": MapperOptions(step=4),
}


def main() -> None:
    print(
        f"{'scenario':22s} {'variant':20s} {'err mean':>8} {'err max':>8} {'drift':>6} {'jumps':>6}"
    )
    for sname, motion in SCENARIOS.items():
        for seed in (0, 1):
            seq = make_sequence(motion, n_frames=30, n_nodes=500, seed=seed)
            for vname, opts in VARIANTS.items():
                with single_thread_blas():
                    mapper = TimeConsistentMapper(TargetModel.from_mesh(seq.target, opts), opts)
                    res = [mapper.step(m) for m in seq.frames]
                    ntc = [mapper.ntc(r) for r in res] if vname == "default" else None
                s = score_sequence(seq, res)
                print(
                    f"{sname + f' #{seed}':22s} {vname:20s} {s['map_error'].mean():8.3f}"
                    f" {s['map_error'].max():8.3f} {s['drift'][-1]:6.3f} {s['jump_frac'].max():6.3f}"
                )
                if ntc is not None:
                    sn = score_sequence(seq, res, ntc)
                    print(
                        f"{'':22s} {'NTC (plain ZoomOut)':20s} {sn['map_error'].mean():8.3f}"
                        f" {sn['map_error'].max():8.3f} {'':6s} {sn['jump_frac'].max():6.3f}"
                    )
    np.set_printoptions()


if __name__ == "__main__":
    main()
