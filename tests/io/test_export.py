"""The export contract: maps.npz / frames.csv / summary.json, and the Foxglove results MCAP."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from tcmap_cli.errors import InputError
from tcmap_cli.io.export import (
    CSV_FIELDS,
    MAPS_ARRAYS,
    PARTS_DIR,
    TIMING_STAGES,
    FrameRow,
    MapExport,
    MappedFrame,
    assemble_chunks,
    load_maps,
    write_json,
)
from tcmap_cli.io.results_mcap import (
    ERROR_TOPIC,
    MATCHED_TOPIC,
    TARGET_TOPIC,
    TRACKED_TOPIC,
    ResultsMcap,
)
from tcmap_cli.mesh import Mesh
from tests.conftest import make_grid

M = 7


@pytest.fixture
def target():
    v, f = make_grid(5, 4)
    return Mesh(v, f)


def _frame(rng, k, target, j):
    pi = rng.integers(0, target.n_vertices, M).astype(np.int64)
    x = target.vertices[pi] + rng.normal(0, 0.01, (M, 3))
    return MappedFrame(
        k, 100.0 + k / 30, x, pi, x - target.vertices[pi], 400 + k, rng.normal(size=(6, j))
    )


def test_maps_contract_shapes_dtypes_padding(tmp_path, target):
    rng = np.random.default_rng(0)
    exp = MapExport(tmp_path / "out", target, flush_every_s=1e9)
    frames = [_frame(rng, 0, target, 6), _frame(rng, 2, target, 9), _frame(rng, 3, target, 7)]
    exp.add(FrameRow(0, frames[0].stamp, "mapped", n_retrieved=400), frames[0])
    exp.add(FrameRow(1, 100.1, "skipped", "empty mask: no pixel matched"))
    exp.add(FrameRow(2, frames[1].stamp, "mapped"), frames[1])
    exp.add(FrameRow(3, frames[2].stamp, "mapped"), frames[2])
    assert not exp.maps_path.exists()  # not due yet
    exp.close()
    with np.load(exp.maps_path) as z:
        assert tuple(z.files) == MAPS_ARRAYS
        k, n = 3, target.n_vertices
        expect = {
            "stamp": ((k,), np.float64),
            "frame_index": ((k,), np.int64),
            "tracked_points": ((k, M, 3), np.float64),
            "target_index": ((k, M), np.int64),
            "error": ((k, M, 3), np.float64),
            "error_norm": ((k,), np.float64),
            "point_error": ((k, M), np.float64),
            "n_retrieved": ((k,), np.int64),
            "target_vertices": ((n, 3), np.float64),
            "target_faces": ((target.n_faces, 3), np.int64),
            "fmap": ((k, 6, 9), np.float64),
            "fmap_cols": ((k,), np.int64),
        }
        for name, (shape, dtype) in expect.items():
            assert z[name].shape == shape, name
            assert z[name].dtype == dtype, name
        assert z["frame_index"].tolist() == [0, 2, 3]
        assert z["fmap_cols"].tolist() == [6, 9, 7]
        np.testing.assert_array_equal(z["fmap"][0, :, :6], frames[0].fmap)
        assert not z["fmap"][0, :, 6:].any() and not z["fmap"][2, :, 7:].any()
        np.testing.assert_allclose(
            z["error"], z["tracked_points"] - z["target_vertices"][z["target_index"]]
        )
        np.testing.assert_allclose(z["error_norm"][1], np.linalg.norm(frames[1].error))
    df = pd.read_csv(exp.csv_path)
    assert tuple(df.columns) == CSV_FIELDS
    assert df["k"].tolist() == [0, 1, 2, 3]
    assert df["status"].tolist() == ["mapped", "skipped", "mapped", "mapped"]
    assert df.loc[1, "reason"].startswith("empty mask")
    assert math.isnan(df.loc[1, "error_norm"])
    assert df.loc[0, "stamp"] == pytest.approx(100.0)
    assert [p.name for p in exp.out_dir.iterdir() if p.name.startswith(".")] == []


def test_chunks_are_written_as_produced_and_assembled_at_close(tmp_path, target):
    rng = np.random.default_rng(1)
    exp = MapExport(tmp_path, target, flush_every_s=1e9, chunk_frames=2)
    frames = [_frame(rng, k, target, 6 + k % 3) for k in range(5)]
    for k, f in enumerate(frames):
        exp.add(FrameRow(k, f.stamp, "mapped"), f)
        assert len(exp._pending) <= 2  # memory: one chunk at most
    chunks = sorted((tmp_path / PARTS_DIR).glob("chunk_*.npz"))
    assert len(chunks) == 2  # 4 frames written in 2 chunks, the 5th pending
    assert not exp.maps_path.exists()
    exp.close()
    assert not (tmp_path / PARTS_DIR).exists()
    with np.load(exp.maps_path) as z:
        assert z["fmap"].shape == (5, 6, 8)  # padded to the run's largest J, across chunks
        assert z["fmap_cols"].tolist() == [6, 7, 8, 6, 7]
        for k, f in enumerate(frames):
            np.testing.assert_array_equal(z["tracked_points"][k], f.tracked_points)
            np.testing.assert_array_equal(z["fmap"][k, :, : f.fmap.shape[1]], f.fmap)
            np.testing.assert_allclose(z["error_norm"][k], f.error_norm)
    assert pd.read_csv(exp.csv_path)["k"].tolist() == [0, 1, 2, 3, 4]
    assert exp.timings_ms().shape == (5, len(TIMING_STAGES))


def test_writes_grow_linearly_with_frames(tmp_path, target):
    """Each frame is written once while running (chunks), plus once in the final maps.npz."""
    rng = np.random.default_rng(4)
    written = []
    for n in (40, 80):
        exp = MapExport(tmp_path / str(n), target, flush_every_s=0, chunk_frames=8)
        for k in range(n):
            exp.add(FrameRow(k, float(k), "mapped"), _frame(rng, k, target, 6))
        total = sum(p.stat().st_size for p in (tmp_path / str(n) / PARTS_DIR).glob("chunk_*"))
        exp.close()
        written.append(total + exp.maps_path.stat().st_size)
    assert written[1] / written[0] == pytest.approx(2.0, rel=0.15)


def test_load_maps_memory_maps_the_same_arrays(tmp_path, target):
    rng = np.random.default_rng(5)
    exp = MapExport(tmp_path, target, chunk_frames=3)
    for k in range(7):
        exp.add(FrameRow(k, float(k), "mapped"), _frame(rng, k, target, 6))
    exp.close()
    mm = load_maps(exp.maps_path)
    assert isinstance(mm["tracked_points"], np.memmap)
    with np.load(exp.maps_path) as z:
        assert set(z.files) == set(mm)
        for name in z.files:
            np.testing.assert_array_equal(mm[name], z[name])


def test_load_maps_reads_compressed_npz_and_refuses_junk(tmp_path):
    np.savez_compressed(tmp_path / "c.npz", a=np.arange(4))
    assert load_maps(tmp_path / "c.npz")["a"].tolist() == [0, 1, 2, 3]
    (tmp_path / "j.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match=r"j\.npz: cannot read maps"):
        load_maps(tmp_path / "j.npz")


def test_parts_of_a_killed_run_are_recovered(tmp_path, target):
    rng = np.random.default_rng(6)
    exp = MapExport(tmp_path, target, flush_every_s=0)
    for k in range(3):
        exp.add(FrameRow(k, float(k), "mapped"), _frame(rng, k, target, 6))
    exp._csv.flush()  # a hard kill here: no close()
    assemble_chunks(tmp_path)
    with np.load(tmp_path / "maps.npz") as z:
        assert z["frame_index"].tolist() == [0, 1, 2]
    assert len(pd.read_csv(tmp_path / "frames.csv")) == 3
    with pytest.raises(InputError, match="no export parts"):
        assemble_chunks(tmp_path)


def test_a_new_export_clears_leftover_parts(tmp_path, target):
    (tmp_path / PARTS_DIR).mkdir()
    (tmp_path / PARTS_DIR / "chunk_000000.npz").write_bytes(b"stale")
    exp = MapExport(tmp_path, target)
    exp.add(FrameRow(0, 0.0, "skipped", "no valid depth"))
    exp.close()
    with np.load(exp.maps_path) as z:
        assert z["stamp"].shape == (0,)


def test_empty_export_loads(tmp_path, target):
    exp = MapExport(tmp_path, target)
    exp.add(FrameRow(0, 0.0, "skipped", "no valid depth"))
    exp.close()
    with np.load(exp.maps_path) as z:
        assert z["tracked_points"].shape == (0, 0, 3)
        assert z["target_vertices"].shape == (target.n_vertices, 3)
    assert pd.read_csv(exp.csv_path)["status"].tolist() == ["skipped"]


def test_changing_point_count_is_refused(tmp_path, target):
    rng = np.random.default_rng(2)
    exp = MapExport(tmp_path, target)
    exp.add(FrameRow(0, 0.0, "mapped"), _frame(rng, 0, target, 6))
    bad = MappedFrame(
        1, 1.0, np.zeros((3, 3)), np.zeros(3, np.int64), np.zeros((3, 3)), 3, np.eye(6)
    )
    with pytest.raises(ValueError, match="tracked points changed shape"):
        exp.add(FrameRow(1, 1.0, "mapped"), bad)


def test_export_refuses_a_file_as_folder(tmp_path, target):
    (tmp_path / "f").write_text("x")
    with pytest.raises(Exception, match="not a folder"):
        MapExport(tmp_path / "f", target)


def test_write_json_nan_to_null(tmp_path):
    p = write_json(tmp_path / "s.json", {"a": math.nan, "b": np.float64(2.5), "c": np.arange(2)})
    assert json.loads(p.read_text()) == {"a": None, "b": 2.5, "c": [0, 1]}


def test_results_mcap_round_trip(tmp_path):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    rng = np.random.default_rng(3)
    y = rng.normal(size=(20, 3))
    path = tmp_path / "res.mcap"
    w = ResultsMcap(path, "cam_optical")
    for k in range(3):
        x = rng.normal(size=(M, 3))
        w.write_frame(k, 10.0 + k, x, y[:M], y, 100 + k)
    assert not path.exists()  # renamed into place on close
    w.close()
    seen: dict[str, list] = {}
    with path.open("rb") as fh:
        reader = make_reader(fh)
        decode = DecoderFactory()
        for schema, ch, msg in reader.iter_messages():
            dec = decode.decoder_for(ch.message_encoding, schema)
            seen.setdefault(ch.topic, []).append((msg.log_time, dec(msg.data) if dec else msg.data))
    assert {t: len(v) for t, v in seen.items()} == {
        TARGET_TOPIC: 1, TRACKED_TOPIC: 3, MATCHED_TOPIC: 3, ERROR_TOPIC: 3,
    }  # fmt: skip
    cloud = seen[TRACKED_TOPIC][1][1]
    assert cloud.frame_id == "cam_optical"
    assert [f.name for f in cloud.fields] == ["x", "y", "z", "error"]
    pts = np.frombuffer(cloud.data, "<f4").reshape(-1, 4)
    assert pts.shape == (M, 4)
    assert seen[TRACKED_TOPIC][1][0] == 11 * 10**9
    assert len(np.frombuffer(seen[TARGET_TOPIC][0][1].data, "<f4")) == 20 * 4
    scalar = json.loads(bytes(seen[ERROR_TOPIC][2][1]))
    assert scalar["k"] == 2 and scalar["n_retrieved"] == 102
    np.testing.assert_allclose(pts[:, 3], np.linalg.norm(pts[:, :3] - y[:M], axis=1), atol=1e-5)


def test_results_mcap_abort_leaves_nothing(tmp_path):
    w = ResultsMcap(tmp_path / "r.mcap")
    w.abort()
    assert list(tmp_path.iterdir()) == []
