"""Ground-truth scoring on a synthetic plane with known material motion."""

import numpy as np
import pytest

from tcmap_cli.errors import InputError
from tcmap_cli.mesh import Mesh
from tcmap_cli.pipeline.groundtruth import GroundTruth, score_maps
from tests.conftest import make_grid


@pytest.fixture
def gt_file(tmp_path):
    """A 1 × 0.7 m grid sliding along x by 1 cm per frame; the target is the grid lifted by 5 cm."""
    v, f = make_grid(11, 8)
    frames = np.stack([v + [0.01 * k, 0, 0.5] for k in range(4)])
    path = tmp_path / "groundtruth.npz"
    np.savez(path, stamps=np.arange(4) / 30 + 5.0, vertices=frames, faces=f,
             target_vertices=v + [0, 0, 0.55])  # fmt: skip
    return path, frames, v + [0, 0, 0.55]


def test_perfect_map_scores_zero(gt_file):
    path, frames, y = gt_file
    gt = GroundTruth.load(path)
    # Tracked points fixed to material vertices, the map is the identity.
    ids = np.array([12, 30, 47, 60])
    x = frames[:, ids] + [0, 0, 0.0005]  # a bit off the surface (depth noise)
    pi = np.tile(ids, (4, 1))
    s = score_maps(gt, gt.stamps, x, pi, y)
    assert s.scale == pytest.approx(np.sqrt(0.7))
    np.testing.assert_allclose(s.map_error, 0, atol=1e-6)
    np.testing.assert_allclose(s.drift, 0, atol=1e-6)
    assert s.summary()["jump_fraction"] == 0.0


def test_sliding_points_drift_and_bad_map_error(gt_file):
    path, frames, y = gt_file
    gt = GroundTruth.load(path)
    # The tracked points stay put in space while the sheet slides: they drift 1 cm per frame
    # over the material; a map to the neighbouring vertex (0.1 m away) is 0.1 m wrong.
    ids = np.array([12, 30, 47, 60])
    x = np.repeat(frames[:1, ids], 4, axis=0)
    pi = np.tile(ids + 1, (4, 1))
    pi[2, 0] = 0  # one jump at frame 2 (0.1 m·... far), one back at frame 3
    s = score_maps(gt, gt.stamps, x, pi, y)
    np.testing.assert_allclose(s.drift * s.scale, [0, 0.01, 0.02, 0.03], atol=1e-6)
    assert s.map_error[0] * s.scale == pytest.approx(0.1, abs=1e-6)
    assert s.jump_frac.tolist() == [0.0, 0.0, 0.25, 0.25]
    assert s.summary()["jump_fraction"] == pytest.approx(2 / 12)


def test_stamps_are_matched_not_indexed(gt_file):
    path, _, _ = gt_file
    gt = GroundTruth.load(path)
    assert gt.frame_of(gt.stamps[[3, 1]] + 1e-4).tolist() == [3, 1]
    with pytest.raises(InputError, match="no ground-truth frame within"):
        gt.frame_of(np.array([99.0]))


def test_load_errors(tmp_path, gt_file):
    with pytest.raises(InputError, match="no such ground-truth file"):
        GroundTruth.load(tmp_path / "nope.npz")
    bad = tmp_path / "bad.npz"
    bad.write_text("not a zip")
    with pytest.raises(InputError, match=r"bad.npz: not a ground-truth \.npz"):
        GroundTruth.load(bad)
    bad.write_bytes(b"PK\x03\x04" + bytes(range(256)) * 8)  # a zip header, then noise
    with pytest.raises(InputError, match=r"bad.npz: cannot read ground truth: corrupt") as info:
        GroundTruth.load(bad)
    assert "pickle" not in str(info.value)
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, stamps=np.array([{"a": 1}], dtype=object), vertices=np.zeros((1, 3, 3)),
             faces=np.zeros((1, 3), int), target_vertices=np.zeros((3, 3)))  # fmt: skip
    with pytest.raises(InputError, match="an array holds Python objects"):
        GroundTruth.load(pickled)
    partial = tmp_path / "partial.npz"
    np.savez(partial, stamps=np.zeros(2))
    with pytest.raises(InputError, match=r"missing array\(s\) vertices, faces, target_vertices"):
        GroundTruth.load(partial)
    _, frames, y = gt_file
    wrong = tmp_path / "wrong.npz"
    np.savez(wrong, stamps=np.zeros(3), vertices=frames, faces=np.zeros((1, 3), int),
             target_vertices=y)  # fmt: skip
    with pytest.raises(InputError, match="inconsistent ground truth"):
        GroundTruth.load(wrong)


def test_ground_truth_of_another_run_is_refused(tmp_path, gt_file):
    path, frames, _ = gt_file
    gt = GroundTruth.load(path)
    target = gt.target_mesh
    gt.check_run(target, tmp_path / "target.ply", len(frames))  # its own target: fine
    with pytest.raises(InputError, match=rf"{len(frames)} ground-truth frames for a recording of"):
        gt.check_run(target, tmp_path / "target.ply", len(frames) + 5)
    moved = Mesh(target.vertices + [0.0, 0.0, 0.2], target.faces)
    with pytest.raises(InputError, match=r"the target .*target.ply .* √area off the ground truth"):
        gt.check_run(moved, tmp_path / "target.ply", None)
