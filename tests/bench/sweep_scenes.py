"""Random held-out scenes through ``tcmap simulate`` and ``tcmap map --groundtruth``.

Each seed draws a scene nobody tuned on: a sheet, hat or beam of random size; object, table and
distractor colours drawn at random (0–2 boxes or cylinders beside the object); light; camera
distance, elevation and azimuth; gripper motions; optionally (``--occluders``) a bar above the
object, static or carried by a gripper. ``--close``: the camera 30–40 cm away, aimed off
centre (the object fills up to half the view, is cut by the border, a bar crosses the view).
``--stretch``: the grippers pull the object's ends apart by 8–11 % of its half-length each and
twist them by up to 20° about its axis. ``--grey``: the object grey, white, black or a dull tint
(HSV saturation ≤ 0.25) with one or two saturated distractors beside it. 640×480, ``--frames`` frames (12 by default: fast
motion). One line per scene: the choice, the ground-truth scores and the run's warnings, then a
summary of the runs that are refused, wrong (map error above ``--bad``) or wrong *and silent*.

    OMP_NUM_THREADS=1 python tests/bench/sweep_scenes.py --seeds 0 30 --keep /tmp/sweep
    OMP_NUM_THREADS=1 python tests/bench/sweep_scenes.py --seeds 500 520 --frames 20 --stretch
"""

from __future__ import annotations

import argparse
import colorsys
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import yaml


def _rgb(h: float, s: float, v: float) -> str:
    r, g, b = colorsys.hsv_to_rgb(h, s, v)
    return f"#{int(r * 255):02x}{int(g * 255):02x}{int(b * 255):02x}"


def _shape(rng: np.random.Generator) -> tuple[str, dict[str, Any], float]:
    kind = str(rng.choice(["sheet", "hat", "beam"]))
    if kind == "sheet":
        w, h = rng.uniform(0.15, 0.3), rng.uniform(0.1, 0.2)
        return kind, {"type": "sheet", "width": w, "height": h, "spacing": 0.011}, w / 2
    if kind == "hat":
        r = rng.uniform(0.08, 0.12)
        return kind, {"type": "hat", "radius": r, "bump_height": 0.03, "bump_radius": 0.45 * r}, r
    length = rng.uniform(0.22, 0.32)
    shape = {"type": "beam", "length": length, "width": 0.05, "height": 0.04, "spacing": 0.015}
    return kind, shape, length / 2


def _gripper(name: str, x: float, sign: float, rng: np.random.Generator) -> dict[str, Any]:
    move = [sign * rng.uniform(0.01, 0.04), 0.0, rng.uniform(0.01, 0.04)]
    turn = [0.0, -sign * rng.uniform(10, 30), 0.0]
    return {"name": name, "point": [x, 0.0, 0.0], "radius": 0.03,
            "waypoints": [{"t": 1.0, "translate": move, "rotate_deg": turn}]}  # fmt: skip


def _distractor(half: float, rng: np.random.Generator) -> dict[str, Any]:
    ang, dist = rng.uniform(0, 2 * np.pi), half + rng.uniform(0.07, 0.15)
    x, y, s = dist * np.cos(ang), dist * np.sin(ang), rng.uniform(0.03, 0.06)
    color = _rgb(rng.uniform(), rng.uniform(0.3, 1.0), rng.uniform(0.3, 1.0))
    if rng.uniform() < 0.5:
        return {"type": "box", "center": [x, y, s / 2], "size": [s, s, s], "color": color}
    return {"type": "cylinder", "center": [x, y, s / 2], "radius": s / 2, "height": s,
            "color": color}  # fmt: skip


def scene(seed: int, frames: int, occluders: bool) -> tuple[str, dict[str, Any]]:
    """(kind, scenario mapping) of one random scene."""
    rng = np.random.default_rng(1000 + seed)
    kind, shape, half = _shape(rng)
    # The draws' order fixes each seed's scene: keep it.
    obj = _rgb(rng.uniform(), rng.uniform(0.3, 1.0), rng.uniform(0.35, 1.0))
    table = _rgb(rng.uniform(), rng.uniform(0.0, 0.6), rng.uniform(0.15, 0.85))
    lift = rng.uniform(0.003, 0.04)
    camera = {"distance": rng.uniform(0.5, 0.7), "elevation_deg": rng.uniform(40, 75),
              "azimuth_deg": rng.uniform(-40, 40), "target": [0.0, 0.0, 0.03]}  # fmt: skip
    light = {"intensity": rng.uniform(0.7, 1.2), "ambient": rng.uniform(0.25, 0.45)}
    grippers = [_gripper("left", -half, 1.0, rng), _gripper("right", half, -1.0, rng)]
    sc: dict[str, Any] = {"frames": frames, "shape": shape, "lift": lift, "camera": camera,
                          "object": {"color": obj}, "table": {"color": table}, "light": light,
                          "grippers": grippers}  # fmt: skip
    n = int(rng.integers(0, 3))
    if n:
        sc["distractors"] = [_distractor(half, rng) for _ in range(n)]
    if occluders and rng.uniform() < 0.5:
        x, z = rng.uniform(-0.5, 0.5) * half, rng.uniform(0.08, 0.12)
        attach = None if rng.uniform() < 0.5 else "right"
        sc["occluders"] = [{"center": [x, 0.0, z], "size": [0.04, 0.3, 0.01], "attach": attach}]
    return kind, json.loads(json.dumps(sc, default=float))


def _variant(
    sc: dict[str, Any], seed: int, close: bool, stretch: bool, grey: bool = False
) -> dict[str, Any]:
    """``sc`` seen close, stretched and/or grey; own draws, so the plain scenes stay as they are.

    ``grey``: the object's colour without much chroma (grey, white, black, dull tints) and one or
    two saturated distractors beside it.
    """
    if grey:
        g = np.random.default_rng(7000 + seed)
        sc["object"]["color"] = _rgb(g.uniform(), g.uniform(0.0, 0.25), g.uniform(0.1, 0.95))
        half = abs(sc["grippers"][0]["point"][0])
        boxes = [_distractor(half, g) for _ in range(int(g.integers(1, 3)))]
        sc["distractors"] = json.loads(json.dumps(boxes, default=float))
    rng = np.random.default_rng(5000 + seed)
    if close:
        sc["camera"]["distance"] = float(rng.uniform(0.3, 0.4))
        sc["camera"]["target"] = [float(rng.uniform(-0.08, 0.08)),
                                  float(rng.uniform(-0.05, 0.05)), 0.03]  # fmt: skip
    if stretch:
        half = abs(sc["grippers"][0]["point"][0])
        for g, sign in zip(sc["grippers"], (-1.0, 1.0), strict=True):
            w = g["waypoints"][0]
            w["translate"] = [sign * half * float(rng.uniform(0.08, 0.11)), 0.0,
                              float(rng.uniform(0.0, 0.03))]  # fmt: skip
            w["rotate_deg"] = [sign * float(rng.uniform(0, 20)), 0.0, 0.0]
    return sc


def _tcmap(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "tcmap_cli", *args], capture_output=True,
                          text=True, check=False)  # fmt: skip


def run_one(
    seed: int,
    base: Path,
    frames: int,
    occluders: bool,
    close: bool = False,
    stretch: bool = False,
    grey: bool = False,
) -> dict[str, Any]:
    """Simulate and map one scene; its scores and warnings."""
    kind, sc = scene(seed, frames, occluders)
    sc = _variant(sc, seed, close, stretch, grey)
    d = base / f"s{seed:03d}-{kind}"
    d.mkdir(parents=True, exist_ok=True)
    (d / "scene.yaml").write_text(yaml.safe_dump(sc))
    sim = _tcmap("-q", "simulate", str(d / "scene.yaml"), "-o", str(d / "sim"), "--overwrite",
                 "--seed", str(seed))  # fmt: skip
    out: dict[str, Any] = {"seed": seed, "kind": kind, "object": sc["object"]["color"],
                           "table": sc["table"]["color"]}  # fmt: skip
    if sim.returncode:
        return {**out, "error": "simulate: " + sim.stderr.strip()[-200:]}
    r = _tcmap("map", str(d / "sim" / "recording.mcap"), "--groundtruth",
               str(d / "sim" / "groundtruth.npz"), "-o", str(d / "map"), "--overwrite")  # fmt: skip
    out["exit"] = r.returncode
    out["warnings"] = [ln for ln in r.stderr.splitlines() if "warning" in ln or "error" in ln]
    if r.returncode == 0:
        summary = json.loads((d / "map" / "summary.json").read_text())
        g = summary["groundtruth"]
        out["map"], out["p90"] = g["map_error_mean"], g["tracking_p90"]
        out["chosen"] = summary["inputs"]["source"]["segmentation"]["color_hex"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs=2, default=(0, 30), metavar=("FIRST", "END"))
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--occluders", action="store_true")
    ap.add_argument("--close", action="store_true", help="the camera 30–40 cm away")
    ap.add_argument("--stretch", action="store_true", help="the ends pulled apart and twisted")
    ap.add_argument("--grey", action="store_true", help="a grey object, saturated distractors")
    ap.add_argument("--bad", type=float, default=0.07, help="map error counted as wrong")
    ap.add_argument("--keep", type=Path, help="keep the scenes and outputs here")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base = args.keep or Path(tmp)
        runs = []
        for seed in range(*args.seeds):
            r = run_one(seed, base, args.frames, args.occluders, args.close, args.stretch,
                        args.grey)  # fmt: skip
            runs.append(r)
            score = (f"map {r['map']:.3f} p90 {r['p90']:.3f}" if "map" in r
                     else r.get("error") or f"exit {r['exit']}")  # fmt: skip
            warned = " | ".join(w[:90] for w in r.get("warnings", []))
            print(f"{r['seed']:4d} {r['kind']:5s} {r['object']} on {r['table']}: {score}"
                  f"{'  | ' + warned if warned else ''}", flush=True)  # fmt: skip
    refused = [r["seed"] for r in runs if "map" not in r]
    wrong = [r for r in runs if r.get("map", 0) > args.bad]
    silent = [r["seed"] for r in wrong if not r["warnings"]]
    print(f"{len(runs)} scenes: {len(refused)} refused {refused}, {len(wrong)} with map error > "
          f"{args.bad} {[r['seed'] for r in wrong]}, of them silent {silent}")  # fmt: skip


if __name__ == "__main__":
    main()
