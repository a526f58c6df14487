"""ingest_recording: outputs reopened with the library, atomic replacement, failures."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from tcmap_cli.errors import InputError, PerceptionError
from tcmap_cli.io import load_mesh, open_recording
from tcmap_cli.perception import MeshOptions, SegmentOptions, ingest_recording, perceive
from tcmap_cli.perception.choice import choose_object
from tests.io import recwriters as rw
from tests.io.scene import make_frame


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    frames = [make_frame(k) for k in range(3)]
    return rw.write_bag(tmp_path_factory.mktemp("ing") / "r.bag", frames), frames


def test_ingest_writes_meshes_csv_and_metadata(bag, tmp_path):
    path, frames = bag
    out = tmp_path / "out"
    seen = []
    with open_recording(path) as rec:
        summary = ingest_recording(
            rec,
            out,
            SegmentOptions(),
            MeshOptions(nodes=300),
            save_masks=True,
            on_frame=seen.append,
        )
    assert (summary.n_frames, summary.n_meshed, summary.n_skipped) == (3, 3, 0)
    assert [r.k for r in seen] == [0, 1, 2]
    rows = list(csv.DictReader((out / "frames.csv").open()))
    assert [r["status"] for r in rows] == ["ok"] * 3
    opts = SegmentOptions(color_lab=choose_object(frames[0], SegmentOptions()).chosen.color_lab)
    for row, frame in zip(rows, frames, strict=True):
        mesh = load_mesh(out / f"frame_{int(row['k']):06d}.ply")
        want = perceive(frame, opts, MeshOptions(nodes=300))
        assert int(row["n_vertices"]) == mesh.n_vertices == want.mesh.n_vertices
        assert int(row["mask_pixels"]) == int(want.mask.sum())
        assert float(row["stamp"]) == pytest.approx(frame.stamp)
        np.testing.assert_allclose(mesh.vertices, want.mesh.vertices, atol=1e-6)
        np.testing.assert_array_equal(mesh.occlusion_boundary, want.mesh.occlusion_boundary)
        assert (out / f"mask_{int(row['k']):06d}.png").is_file()
    meta = json.loads((out / "ingest.json").read_text())
    assert meta["meshed"] == 3 and meta["pairing"]["pairs"] == 3
    assert meta["segmentation"]["color_hex"].startswith("#")
    assert not list(tmp_path.glob(".out.*"))  # no temporary left behind


def test_refuses_overwrite_and_replaces_with_it(bag, tmp_path):
    path, _ = bag
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("precious")
    with open_recording(path) as rec, pytest.raises(InputError, match=r"not empty .*--overwrite"):
        ingest_recording(rec, out, SegmentOptions(), MeshOptions())
    assert (out / "keep.txt").read_text() == "precious"
    with open_recording(path) as rec:
        ingest_recording(rec, out, SegmentOptions(), MeshOptions(), overwrite=True)
    assert not (out / "keep.txt").exists() and (out / "frames.csv").is_file()


def test_all_zero_depth_fails_and_writes_nothing(tmp_path):
    frames = [make_frame(k) for k in range(2)]
    frames = [
        type(f)(f.index, f.stamp, f.color, np.full_like(f.depth, np.nan), f.intrinsics, f.frame_id)
        for f in frames
    ]
    path = rw.write_bag(tmp_path / "zero.bag", frames)  # NaN -> 0 in 16UC1
    out = tmp_path / "out"
    with (
        open_recording(path) as rec,
        pytest.raises(
            PerceptionError,
            match=r"zero\.bag: none of the 2 frames gave a mesh \(frame 0: no valid depth \(every "
            r"depth pixel is zero or missing\)",
        ),
    ):
        ingest_recording(rec, out, SegmentOptions(color_lab=(42.7, 63.0, 40.0)), MeshOptions())
    assert not out.exists()
    assert not list(tmp_path.glob(".out.*"))


def test_a_frame_without_depth_is_skipped_with_its_reason(tmp_path):
    frames = [make_frame(k) for k in range(3)]
    f1 = frames[1]
    frames[1] = type(f1)(
        1, f1.stamp, f1.color, np.full_like(f1.depth, np.nan), f1.intrinsics, f1.frame_id
    )
    path = rw.write_mcap_ros(tmp_path / "hole.mcap", frames)
    out = tmp_path / "out"
    with open_recording(path) as rec:
        summary = ingest_recording(rec, out, SegmentOptions(), MeshOptions(nodes=200))
    assert (summary.n_meshed, summary.n_skipped) == (2, 1)
    rows = list(csv.DictReader((out / "frames.csv").open()))
    assert [r["status"] for r in rows] == ["ok", "skipped", "ok"]
    assert rows[1]["reason"].startswith("no valid depth inside the mask")
    assert int(rows[1]["mask_pixels"]) > 5000 and rows[1]["n_vertices"] == "0"
    assert sorted(p.name for p in out.glob("*.ply")) == ["frame_000000.ply", "frame_000002.ply"]
