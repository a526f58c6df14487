import numpy as np
import open3d as o3d
import pytest

from tcmap_cli.errors import SimulationError
from tcmap_cli.io import load_mesh
from tcmap_cli.sim import (
    GROUNDTRUTH_ARRAYS,
    RenderOptions,
    d415_camera,
    load_scenario,
    parse_scenario,
    simulate,
    write_simulation,
)

BRIEF_ARRAYS = {
    "stamps",
    "vertices",
    "faces",
    "target_vertices",
    "rest_vertices",
    "K",
    "width",
    "height",
    "camera_pose",
    "handles",
}


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    summary = write_simulation(
        out, load_scenario("sheet-bend"), d415_camera(424, 240), seed=5, frames=6
    )
    return out, summary


def test_outputs_hold_the_documented_ground_truth(sim_dir):
    out, summary = sim_dir
    gt = np.load(out / "groundtruth.npz")
    assert set(gt.files) == set(GROUNDTRUTH_ARRAYS) >= BRIEF_ARRAYS
    k, n = 6, summary.n_vertices
    assert gt["vertices"].shape == (k, n, 3) and gt["faces"].dtype == np.int64
    assert gt["stamps"].shape == (k,) and np.allclose(np.diff(gt["stamps"]), 1 / 30, atol=1e-6)
    np.testing.assert_array_equal(gt["target_vertices"], gt["vertices"][-1])
    np.testing.assert_array_equal(gt["rest_vertices"], gt["vertices"][0])
    assert (int(gt["width"]), int(gt["height"])) == (424, 240)
    np.testing.assert_allclose(gt["K"], d415_camera(424, 240).matrix)
    handles, counts = gt["handles"], gt["handle_counts"]
    assert handles.shape[0] == 2 and handles.dtype == np.int64
    for g in range(2):
        held = handles[g, : counts[g]]
        assert (held >= 0).all() and (handles[g, counts[g] :] == -1).all()
        # camera-frame gripper transforms move the held vertices from rest to each frame
        t = gt["gripper_transforms"][:, g]
        moved = (
            np.einsum("kab,nb->kna", t[:, :3, :3], gt["rest_vertices"][held]) + t[:, None, :3, 3]
        )
        np.testing.assert_allclose(moved, gt["vertices"][:, held], atol=1e-9)
    # Camera frame: the object is in front of the camera, camera_pose maps it onto the table.
    assert gt["vertices"][..., 2].min() > 0.2
    pose = gt["camera_pose"]
    world = gt["vertices"] @ pose[:3, :3].T + pose[:3, 3]
    assert world[..., 2].min() > -1e-3
    target = load_mesh(out / "target.ply")
    np.testing.assert_allclose(target.vertices, gt["target_vertices"], atol=1e-6)  # PLY float32
    np.testing.assert_array_equal(target.faces, gt["faces"])
    assert gt["max_edge_strain"].max() < 0.06


def test_recording_matches_ground_truth_and_depth_lies_on_the_surface(sim_dir, read_recording):
    out, _ = sim_dir
    gt = np.load(out / "groundtruth.npz")
    frames = read_recording(out / "recording.mcap")
    assert len(frames) == len(gt["stamps"])
    sigma = 0.0015 * 0.6**2  # depth noise at the farthest object point (≈ 0.6 m)
    faces = gt["faces"].astype(np.uint32)
    for k, f in enumerate(frames):
        assert f["stamp"] == pytest.approx(gt["stamps"][k], abs=1e-6)
        np.testing.assert_allclose(f["K"], gt["K"])
        mask = gt["masks"][k]
        valid = mask & np.isfinite(f["depth"])
        assert valid.sum() > 0.9 * mask.sum() > 10000
        # back-project the object pixels with K and measure their distance to the true mesh
        v, u = np.nonzero(valid)
        z = f["depth"][valid]
        K = f["K"]
        pts = np.c_[(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z]
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(
            o3d.core.Tensor(gt["vertices"][k].astype(np.float32)), o3d.core.Tensor(faces)
        )
        dist = scene.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy()
        # within noise: Gaussian depth noise plus 1 mm quantisation of 16UC1
        assert np.median(dist) < 0.6745 * sigma + 0.25e-3 + 1e-4
        assert np.percentile(dist, 99) < 3 * sigma + 0.5e-3
        # object pixels are the object's colour
        rgb = f["color"][mask].astype(int)
        assert np.median(rgb[:, 0] - rgb[:, 2]) > 100


def test_same_seed_same_bytes_other_seed_other_noise(tmp_path, sim_dir):
    out, _ = sim_dir
    again = tmp_path / "again"
    write_simulation(again, load_scenario("sheet-bend"), d415_camera(424, 240), seed=5, frames=6)
    assert (again / "recording.mcap").read_bytes() == (out / "recording.mcap").read_bytes()
    a, b = np.load(out / "groundtruth.npz"), np.load(again / "groundtruth.npz")
    for name in a.files:
        np.testing.assert_array_equal(a[name], b[name])
    other = list(simulate(load_scenario("sheet-bend"), d415_camera(160, 120), seed=6, frames=2))
    same = list(simulate(load_scenario("sheet-bend"), d415_camera(160, 120), seed=5, frames=2))
    assert not np.array_equal(other[1].color, same[1].color)
    np.testing.assert_array_equal(
        other[1].vertices, same[1].vertices
    )  # noise never moves the object


def test_noise_free_run_and_bad_frames():
    frames = list(
        simulate(
            load_scenario("hat-lift"), d415_camera(160, 120), RenderOptions(noise=0.0), frames=3
        )
    )
    assert len(frames) == 3 and not np.isnan(frames[-1].depth[frames[-1].mask]).any()
    with pytest.raises(SimulationError, match="frames must be"):
        list(simulate(load_scenario("hat-lift"), frames=1))


def test_scenario_colours_and_distractors_reach_the_frames():
    spec = {
        "shape": {"type": "sheet", "width": 0.2, "height": 0.14, "spacing": 0.02},
        "camera": {"distance": 0.6, "elevation_deg": 80},
        "table": {"color": "#456d50"},
        "object": {"color": "#2050c0"},
        "light": {"direction": [0, 0, 1], "ambient": 0.3},
        "distractors": [
            {"type": "box", "center": [0.17, 0, 0.03], "size": [0.06] * 3, "color": "#c82890"}
        ],
        "grippers": [{"point": [-0.1, 0, 0], "radius": 0.03, "waypoints": [{"t": 1}]}],
    }
    f = next(simulate(parse_scenario(spec), d415_camera(160, 120), RenderOptions(noise=0.0)))
    colours = {tuple(c) for c in f.color.reshape(-1, 3)}
    # The sheet and the table face the light nearly head-on; the box top is lit head-on.
    obj = np.median(f.color[f.mask], axis=0)
    np.testing.assert_allclose(obj, [32, 80, 192], atol=3)
    np.testing.assert_allclose(np.median(f.color[~f.mask], axis=0), [69, 109, 80], atol=3)
    assert (200, 40, 144) in colours and not f.mask[f.color[..., 0] == 200].any()
