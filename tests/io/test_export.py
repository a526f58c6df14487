"""The export contract: maps.npz / frames.csv / summary.json, and the Foxglove results MCAP."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from tcmap_cli.io.export import (
    CSV_FIELDS,
    MAPS_ARRAYS,
    FrameRow,
    MapExport,
    MappedFrame,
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


def test_flush_is_incremental(tmp_path, target):
    rng = np.random.default_rng(1)
    exp = MapExport(tmp_path, target, flush_every_s=0)
    for k in range(3):
        exp.add(FrameRow(k, float(k), "mapped"), _frame(rng, k, target, 6))
        with np.load(exp.maps_path) as z:
            assert z["stamp"].shape == (k + 1,)
        assert len(pd.read_csv(exp.csv_path)) == k + 1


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
