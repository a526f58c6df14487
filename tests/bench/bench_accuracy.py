"""Ground-truth accuracy of TC and NTC on the stress scenarios: every scenario × seed.

Simulates each scenario of ``tests/fixtures/scenarios`` (640×480, 40 frames, RealSense-like
noise) for seeds 0–2, segments it with the object colour given (so that perception is not what
is measured), maps it with TC and NTC in one pass and scores both against the ground truth.
Distances are in units of √(target area). Columns:

- ``map``: mean over frames of the mean map error of the current tracked points;
- ``trk med`` / ``trk p90``: tracking error (distance between the material point a tracked
  point sits on now and at the first frame) over every point-frame after the first;
- ``jumps``: share of point-frames whose matched target point moves > 0.1 √area;
- ``drift end``: median tracking error at the last frame (a tracking that fails late shows
  here long before it moves the medians over all frames);
- ``hid``: share of point-frames flagged hidden; ``ms``: median TC mapping time per frame.

``--validation`` runs the held-out scenarios of ``tests/fixtures/validation`` instead (other
shapes, a faster bend, a far camera, an occluder that moves with a gripper; never tuned on).

Run from the repository root (recordings and perception are cached in ``--keep``)::

    OMP_NUM_THREADS=1 python tests/bench/bench_accuracy.py [--keep DIR] [--set key=value ...]

``--set`` overrides mapper options (e.g. ``--set tracking=vertex``) for A/B runs.
``--on-the-fly`` maps the recording, perceiving each frame as ``tcmap map recording.mcap``
does (float64 vertices), instead of the cached ingest folder (float32 PLY vertices): the
occluded sheet's figures differ between the two by more than the seeds do.
Not collected by pytest (the file name does not start with ``test_``).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import ast
import json
import sys
import tempfile
from dataclasses import asdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tcmap_cli.io import open_recording
from tcmap_cli.mapping import MapperOptions
from tcmap_cli.perception import MeshOptions, SegmentOptions
from tcmap_cli.perception.ingest import ingest_recording
from tcmap_cli.perception.segmentation import rgb_to_lab
from tcmap_cli.pipeline import GroundTruth, open_frame_source, run_compare
from tcmap_cli.pipeline.target import resolve_target
from tcmap_cli.sim import RenderOptions, d415_camera, load_scenario, write_simulation

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "fixtures" / "scenarios"
SCENARIOS = ("beam-twist", "sheet-occluded", "square-twist", "sheet-u", "hat-fold")
#: Held-out scenarios (``--validation``): never tuned on; a change of the mapper's defaults is
#: checked on them too, so that the stress scenarios' figures do not come from fitting those five.
VALIDATION_DIR = SCENARIO_DIR.parent / "validation"
VALIDATION = tuple(sorted(p.stem for p in VALIDATION_DIR.glob("*.yaml")))
GOAL = {"map": 0.04, "trk med": 0.03, "trk p90": 0.08, "jumps": 0.003}


def prepare(
    scenario: str, seed: int, base: Path, frames: int | None, size: tuple[int, int]
) -> Path:
    """Simulate and ingest once (cached); return the simulation folder.

    ``frames`` None: the scenario's own frame count (the fast bend has 16).
    """
    yaml = SCENARIO_DIR / f"{scenario}.yaml"
    if not yaml.is_file():
        yaml = VALIDATION_DIR / f"{scenario}.yaml"
    spec = load_scenario(yaml)
    k = spec.frames if frames is None else frames
    data = base / f"{scenario}-s{seed}-{k}f-{size[0]}x{size[1]}"
    if not (data / "groundtruth.npz").is_file():
        write_simulation(data, spec, d415_camera(*size), RenderOptions(), seed=seed, frames=k)
    meta = data / "ingest" / "ingest.json"
    if not meta.is_file() or json.loads(meta.read_text()).get("meshing") != asdict(MeshOptions()):
        seg = SegmentOptions(color_lab=rgb_to_lab(RenderOptions().object_rgb))
        with open_recording(data / "recording.mcap") as rec:
            ingest_recording(rec, data / "ingest", seg, MeshOptions(), overwrite=True)
    return data


def score(data: Path, out: Path, options: MapperOptions, on_the_fly: bool = False) -> dict:
    """TC and NTC scores of one prepared recording (its ingest folder, or perceived anew)."""
    rec = data / "recording.mcap"
    target = resolve_target(rec, data / "target.ply", None, open_frame_source)
    if on_the_fly:
        seg = SegmentOptions(color_lab=rgb_to_lab(RenderOptions().object_rgb))
        frames = open_frame_source(rec, seg_opts=seg)
    else:
        frames = open_frame_source(data / "ingest")
    with frames as src:
        comp = run_compare(src, target, out, options,
                           groundtruth=GroundTruth.load(data / "groundtruth.npz"))  # fmt: skip
    tc, ntc = comp["methods"]["tc"], comp["methods"]["ntc"]
    g, gn = tc["groundtruth"], ntc["groundtruth"]
    with open(out / "tc" / "summary.json") as fh:
        hidden = json.load(fh).get("hidden_fraction", 0.0)
    return {
        "map": g["map_error_mean"],
        "trk med": g["tracking_median"],
        "trk p90": g["tracking_p90"],
        "jumps": g["jump_fraction"],
        "drift end": g["drift_median_last"],
        "hid": hidden,
        "ntc map": gn["map_error_mean"],
        "ntc jumps": gn["jump_fraction"],
        "ms": tc["ms_median"],
    }


def _parse_set(items: list[str]) -> dict:
    out = {}
    for item in items:
        key, _, value = item.partition("=")
        try:
            out[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            out[key] = value
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", type=Path, help="cache recordings and outputs in this folder")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--scenarios", nargs="+", help="default: the stress scenarios (or the held-out"
                    " ones with --validation)")  # fmt: skip
    ap.add_argument("--validation", action="store_true",
                    help=f"the held-out scenarios: {', '.join(VALIDATION)}")  # fmt: skip
    ap.add_argument("--frames", type=int, default=None,
                    help="frames per recording (default: each scenario's own)")  # fmt: skip
    ap.add_argument("--size", type=int, nargs=2, default=(640, 480))
    ap.add_argument("--set", nargs="*", default=[], help="mapper option overrides key=value")
    ap.add_argument("--on-the-fly", action="store_true",
                    help="perceive each recording frame by frame instead of the ingest folder")  # fmt: skip
    args = ap.parse_args()
    options = MapperOptions(**_parse_set(args.set))
    scenarios = args.scenarios or list(VALIDATION if args.validation else SCENARIOS)
    cols = ("map", "trk med", "trk p90", "jumps", "drift end", "hid", "ntc map", "ntc jumps", "ms")
    print(f"{'scenario':15s} seed " + " ".join(f"{c:>9s}" for c in cols) + "  goal")
    fails = 0
    with tempfile.TemporaryDirectory() as tmp:
        base = args.keep or Path(tmp)
        base.mkdir(parents=True, exist_ok=True)
        for scenario in scenarios:
            for seed in args.seeds:
                data = prepare(scenario, seed, base, args.frames, tuple(args.size))
                r = score(data, Path(tmp) / f"{scenario}-{seed}", options, args.on_the_fly)
                ok = all(r[k] <= v for k, v in GOAL.items()) and r["map"] < r["ntc map"]
                fails += not ok
                cells = []
                for c in cols:
                    pct = c in ("jumps", "hid", "ntc jumps")
                    cells.append(f"{100 * r[c]:8.2f}%" if pct else f"{r[c]:9.3f}")
                print(f"{scenario:15s} {seed:4d} " + " ".join(cells) + ("  ok" if ok else "  MISS"),
                      flush=True)  # fmt: skip
    print(f"{fails} scenario-seed(s) miss the goal (map ≤ 0.04, tracking median ≤ 0.03, "
          "p90 ≤ 0.08, jumps ≤ 0.3 %, TC map error < NTC's)")  # fmt: skip


if __name__ == "__main__":
    main()
