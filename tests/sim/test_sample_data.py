"""The committed sample is what its README says, and the README's command reproduces it."""

import numpy as np
import pytest
import yaml

from tcmap_cli.io import load_mesh
from tcmap_cli.sim import GROUNDTRUTH_ARRAYS, RenderOptions, d415_camera, load_scenario, simulate


@pytest.fixture(scope="module")
def sample(repo_root):
    return repo_root / "sample_data"


def test_sample_is_small_and_complete(sample):
    files = [p for p in sample.rglob("*") if p.is_file()]
    assert sum(p.stat().st_size for p in files) <= 10 * 1024 * 1024
    names = {p.relative_to(sample).as_posix() for p in files}
    assert {
        "README.md",
        "irb120.yaml",
        "sheet-bend/recording.mcap",
        "sheet-bend/groundtruth.npz",
        "sheet-bend/target.ply",
    } <= names


def test_sample_recording_matches_its_ground_truth(sample, read_recording):
    gt = np.load(sample / "sheet-bend/groundtruth.npz")
    assert set(gt.files) == set(GROUNDTRUTH_ARRAYS)
    assert str(gt["scenario"]) == "sheet-bend" and int(gt["seed"]) == 0
    frames = read_recording(sample / "sheet-bend/recording.mcap")
    assert len(frames) == len(gt["stamps"]) == 40
    for f, stamp in zip(frames, gt["stamps"], strict=True):
        assert f["stamp"] == pytest.approx(stamp, abs=1e-6)
        assert f["color"].shape == (240, 424, 3)
    target = load_mesh(sample / "sheet-bend/target.ply")
    np.testing.assert_allclose(target.vertices, gt["target_vertices"], atol=1e-6)
    np.testing.assert_array_equal(target.faces, gt["faces"])


def test_readme_command_reproduces_the_ground_truth(sample, read_recording):
    # The README's command (424x240, colour noise 0.5, seed 0): same shapes, same first images.
    gt = np.load(sample / "sheet-bend/groundtruth.npz")
    opts = RenderOptions(noise=1.0, color_noise=0.5)
    frames = simulate(load_scenario("sheet-bend"), d415_camera(424, 240), opts, seed=0)
    recorded = read_recording(sample / "sheet-bend/recording.mcap")
    for k, f in enumerate(frames):
        np.testing.assert_allclose(f.vertices, gt["vertices"][k], atol=1e-6)
        if k < 2:
            assert np.abs(f.color.astype(int) - recorded[k]["color"]).max() <= 1


def test_sample_robot_config(sample):
    cfg = yaml.safe_load((sample / "irb120.yaml").read_text(encoding="utf-8"))
    assert [r["name"] for r in cfg["robots"]] == ["left", "right"]
    assert [(r["host"], r["port"]) for r in cfg["robots"]] == [
        ("127.0.0.1", 5000),
        ("127.0.0.1", 5001),
    ]
    assert cfg["camera"] == "sim" and cfg["scenario"] == "sheet-bend"
    assert (sample / cfg["target"]).is_file()
    assert cfg["safety"]["min_tool_distance_mm"] > 0
