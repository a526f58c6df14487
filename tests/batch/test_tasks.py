"""The worker task, run in this process: ok rows with figures, skip when done, fail alone."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tcmap_cli.batch.jobs import make_jobs
from tcmap_cli.batch.tasks import BATCH_FIELDS, run_job
from tcmap_cli.perception import MeshOptions
from tcmap_cli.pipeline.commands import Inputs
from tests.batch.conftest import N_FRAMES

INPUTS = Inputs(mesh_opts=MeshOptions(nodes=200))


@pytest.fixture
def job(recordings, tmp_path):
    return make_jobs(recordings[:1], tmp_path / "out", "tc", INPUTS)[0]


def test_ok_row_then_skipped_then_redone_when_partial(job):
    (row,) = run_job(job)
    assert set(row) == set(BATCH_FIELDS)
    assert row["status"] == "ok" and row["reason"] == ""
    assert (row["frames"], row["mapped"], row["skipped"]) == (N_FRAMES, N_FRAMES, 0)
    with np.load(job.out_dir / "maps.npz") as z:
        assert row["tracked_points"] == z["tracked_points"].shape[1]
        assert row["first_error_norm"] == pytest.approx(z["error_norm"][0])
        assert row["last_error_norm"] == pytest.approx(z["error_norm"][-1])
    # the ground truth beside the recording was scored: the TC map error is small
    assert 0 < row["gt_map_error_mean"] < 0.15  # 6 tiny frames; plain ZoomOut is ≈ 0.3
    s = json.loads((job.out_dir / "summary.json").read_text())
    assert s["inputs"]["groundtruth"].endswith("groundtruth.npz")
    assert s["inputs"]["batch"]["name"] == job.name
    mtime = (job.out_dir / "maps.npz").stat().st_mtime_ns
    (again,) = run_job(job)
    assert again["status"] == "skipped" and again["mapped"] == N_FRAMES
    assert (job.out_dir / "maps.npz").stat().st_mtime_ns == mtime
    s["status"] = "interrupted"  # a partial output is redone
    (job.out_dir / "summary.json").write_text(json.dumps(s))
    (redone,) = run_job(job)
    assert redone["status"] == "ok"
    assert json.loads((job.out_dir / "summary.json").read_text())["status"] == "complete"


def test_both_methods_give_two_rows(recordings, tmp_path):
    (job,) = make_jobs(recordings[1:2], tmp_path / "out", "both", INPUTS)
    rows = run_job(job)
    assert [(r["method"], r["status"]) for r in rows] == [("tc", "ok"), ("ntc", "ok")]
    # TC beats plain ZoomOut on the ground truth (the point of the method)
    assert rows[0]["gt_map_error_mean"] < rows[1]["gt_map_error_mean"]
    assert (job.out_dir / "ntc" / "maps.npz").is_file()


def test_corrupt_recording_fails_with_its_reason(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"\0" * 64)
    (job,) = make_jobs([bad], tmp_path / "out", "tc", INPUTS)
    (row,) = run_job(job)
    assert row["status"] == "failed"
    assert str(bad) in row["reason"]
    assert not job.out_dir.exists()  # nothing written, no empty folder left


def test_worker_that_cannot_write_says_so(job):
    job.out_dir.parent.mkdir(parents=True)
    job.out_dir.write_text("a file where the folder should be")
    (row,) = run_job(job)
    assert row["status"] == "failed"
    assert row["reason"].startswith(f"worker {row['worker']} cannot write {job.out_dir}")
    assert "shared file system" in row["reason"]
