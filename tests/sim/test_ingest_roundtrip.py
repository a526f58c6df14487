"""The sample recording read back by the ingest path (tcmap_cli.io + tcmap_cli.perception).

Skipped until the ingest subsystem is merged (it is written in parallel); then it checks the
issue's acceptance criterion: perceived meshes lie within noise of the ground-truth surface.
"""

import numpy as np
import open3d as o3d
import pytest

io = pytest.importorskip("tcmap_cli.io")
perception = pytest.importorskip("tcmap_cli.perception")
if not hasattr(io, "open_recording") or not hasattr(perception, "perceive"):
    pytest.skip("the ingest subsystem is not merged yet", allow_module_level=True)


def test_perceived_meshes_lie_on_the_ground_truth_surface(repo_root):
    sample = repo_root / "sample_data" / "sheet-bend"
    gt = np.load(sample / "groundtruth.npz")
    rec = io.open_recording(sample / "recording.mcap")
    seen = []
    try:
        for k, frame in enumerate(rec.frames()):
            assert frame.stamp == pytest.approx(gt["stamps"][k], abs=1e-6)
            np.testing.assert_allclose(frame.intrinsics.matrix, gt["K"])
            if k not in (0, 20, 39):
                continue
            p = perception.perceive(frame, perception.SegmentOptions(), perception.MeshOptions())
            truth = gt["masks"][k]
            assert (p.mask & truth).sum() / (p.mask | truth).sum() > 0.98
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(
                o3d.core.Tensor(gt["vertices"][k].astype(np.float32)),
                o3d.core.Tensor(gt["faces"].astype(np.uint32)),
            )
            pts = o3d.core.Tensor(p.mesh.vertices.astype(np.float32))
            dist = scene.compute_distance(pts).numpy()
            # depth noise ≈ 0.4 mm at 0.5 m plus 1 mm quantisation; measured median 0.15–0.23 mm
            assert np.median(dist) < 0.6e-3
            assert np.percentile(dist, 99) < 2.0e-3
            assert 350 <= p.mesh.n_vertices <= 650
            seen.append(k)
    finally:
        getattr(rec, "close", lambda: None)()
    assert seen == [0, 20, 39]
