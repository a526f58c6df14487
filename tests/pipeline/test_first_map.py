"""The first frame's map of an open object, scored against the simulator's ground truth."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from tcmap_cli.io.mesh_io import load_mesh
from tcmap_cli.mapping import MapperOptions
from tcmap_cli.mapping.state import TargetModel
from tcmap_cli.mapping.tc import map_first_frame
from tcmap_cli.pipeline.groundtruth import GroundTruth
from tcmap_cli.pipeline.source import open_frame_source

# A 17 cm hat on a grey-blue table, its brim's ends pushed together and tilted, seen from 52 cm
# at 50° (a random scene of the held-out sweep, seed 303: nothing was tuned on it).
HAT = {
    "name": "hat-held-out",
    "shape": {"type": "hat", "radius": 0.085, "bump_height": 0.03, "bump_radius": 0.038},
    "lift": 0.016,
    "camera": {
        "distance": 0.523,
        "elevation_deg": 50.45,
        "azimuth_deg": -31.8,
        "target": [0.0, 0.0, 0.03],
    },
    "object": {"color": "#b98f5e"},
    "table": {"color": "#5c6778"},
    "light": {"intensity": 0.734, "ambient": 0.393},
    "grippers": [
        {
            "name": "left",
            "point": [-0.085, 0.0, 0.0],
            "radius": 0.03,
            "waypoints": [{"t": 1.0, "translate": [0.03, 0.0, 0.018], "rotate_deg": [0, -22.3, 0]}],
        },
        {
            "name": "right",
            "point": [0.085, 0.0, 0.0],
            "radius": 0.03,
            "waypoints": [
                {"t": 1.0, "translate": [-0.026, 0.0, 0.016], "rotate_deg": [0, 15.6, 0]}
            ],
        },
    ],
}


def _first_frame(tmp_path_factory, seed: int):
    from tcmap_cli.sim import parse_scenario, write_simulation

    out = tmp_path_factory.mktemp(f"hat{seed}")
    write_simulation(out, parse_scenario(HAT), seed=seed, frames=2)
    with open_frame_source(out / "recording.mcap") as src:
        first = next(f for f in src.frames() if f.mesh is not None)
    return first, load_mesh(out / "target.ply"), GroundTruth.load(out / "groundtruth.npz")


def _first_map_error(hat, opts: MapperOptions) -> float:
    first, target_mesh, gt = hat
    target = TargetModel.from_mesh(target_mesh, opts)
    res = map_first_frame(first.mesh, target, opts)
    truth = gt.true_images(int(gt.frame_of(np.array([first.stamp]))[0]), res.tracked_points)
    err = np.linalg.norm(target.vertices[res.pi_cur_to_tgt] - truth, axis=1).mean()
    return float(err / np.sqrt(gt.target_mesh.area))


def test_the_first_map_of_an_open_object_is_not_moved_by_affine_refits(tmp_path_factory):
    # The affine re-fits of the extrinsic alignment (kept for closed targets, where a partial
    # view needs them) move an open object's first map, more often away than towards the
    # truth: here 0.034 / 0.034 / 0.040 √area without them, 0.032 / 0.038 / 0.052 with two.
    hats = [_first_frame(tmp_path_factory, seed) for seed in (1, 2, 3)]
    default = [_first_map_error(h, MapperOptions()) for h in hats]
    refitted = [_first_map_error(h, replace(MapperOptions(), first_refits_open=2)) for h in hats]
    assert max(default) < 0.045
    assert np.mean(refitted) > np.mean(default) + 0.003
