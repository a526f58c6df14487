"""`tcmap batch` on real Dask clusters: a 2-worker LocalCluster, and `dask scheduler` + `dask
worker` subprocesses on 127.0.0.1; same maps as `tcmap map`, resume, failure alone, Ctrl-C."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from tcmap_cli.batch.tasks import BATCH_FIELDS
from tcmap_cli.cli.main import cli
from tests.batch.conftest import MAP_ARGS, N_FRAMES, copy_recordings
from tests.conftest import default_sigint

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[2]


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def corrupt(tmp_path_factory):
    p = tmp_path_factory.mktemp("bad") / "broken.mcap"
    p.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)
    return p


def test_batch_maps_as_tcmap_map_resumes_and_fails_alone(recordings, corrupt, tmp_path):
    out = tmp_path / "out"
    args = ["batch", *recordings, corrupt, "-o", out, "--workers", 2, *MAP_ARGS]
    res = run(*args)
    assert res.exit_code == 1, res.output  # one recording failed
    table = pd.read_csv(out / "batch.csv")
    assert tuple(table.columns) == BATCH_FIELDS
    assert table["name"].tolist() == ["a-rec", "b-rec", "c-rec", "broken"]
    assert table["status"].tolist() == ["ok", "ok", "ok", "failed"]
    assert "broken.mcap" in table.loc[3, "reason"]
    assert (table["mapped"][:3] == N_FRAMES).all()
    assert (table["gt_map_error_mean"][:3].astype(float) < 0.15).all()
    rows = json.loads((out / "batch.json").read_text())["rows"]
    assert [r["status"] for r in rows] == table["status"].tolist()
    # OUT/<name>/ holds exactly what `tcmap map -o` writes, with the same arrays
    for rec, name in zip(recordings, ["a-rec", "b-rec", "c-rec"], strict=True):
        single = tmp_path / f"single-{name}"
        r = run("map", rec, "-o", single, "--groundtruth", rec.parent / "groundtruth.npz",
                *MAP_ARGS)  # fmt: skip
        assert r.exit_code == 0, r.output
        assert sorted(p.name for p in (out / name).iterdir()) == sorted(
            p.name for p in single.iterdir()
        )
        with np.load(out / name / "maps.npz") as zb, np.load(single / "maps.npz") as zs:
            assert zb.files == zs.files
            for k in zs.files:
                np.testing.assert_array_equal(zb[k], zs[k], err_msg=f"{name} {k}")
    # the same command again: the finished ones are skipped, untouched
    mtimes = {n: (out / n / "maps.npz").stat().st_mtime_ns for n in ("a-rec", "b-rec", "c-rec")}
    summary = out / "b-rec" / "summary.json"
    s = json.loads(summary.read_text())
    summary.write_text(json.dumps({**s, "status": "interrupted"}))  # b's output is partial
    res = run(*args)
    assert res.exit_code == 1
    table = pd.read_csv(out / "batch.csv")
    assert table["status"].tolist() == ["skipped", "ok", "skipped", "failed"]
    for n in ("a-rec", "c-rec"):
        assert (out / n / "maps.npz").stat().st_mtime_ns == mtimes[n]
    assert json.loads(summary.read_text())["status"] == "complete"


def test_ctrl_c_keeps_the_finished_and_marks_the_rest(recordings, tmp_path):
    """A terminal's Ctrl-C: SIGINT to the whole process group (client and local workers).

    Each tiny recording maps in a fraction of a second: with 6 of them all had finished before
    the interrupt landed on a fast moment of the machine, so there are 24."""
    recs = copy_recordings(recordings, tmp_path / "recs", 24)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "tcmap_cli", "batch", *map(str, recs), "-o", str(out),
           "--workers", "2", *MAP_ARGS]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True,
                            preexec_fn=default_sigint)  # fmt: skip
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
            with contextlib.suppress(OSError, ValueError):
                if '"ok"' in (out / "batch.json").read_text():
                    break
        os.killpg(proc.pid, signal.SIGINT)
        log = proc.communicate(timeout=120)[0]
    finally:
        _stop([proc])
    assert proc.returncode == 130, log
    batch = json.loads((out / "batch.json").read_text())
    assert batch["status"] == "interrupted"
    status = [r["status"] for r in batch["rows"]]
    assert "pending" not in status and status.count("ok") >= 1 and "cancelled" in status, status
    for r in batch["rows"]:
        summary = Path(r["output"]) / "summary.json"
        if r["status"] == "ok":  # finished ones are kept, complete
            assert json.loads(summary.read_text())["status"] == "complete"
        elif summary.exists():  # stopped while running: its frames done, marked
            assert json.loads(summary.read_text())["status"] == "interrupted"
            assert r["reason"].startswith("cancelled while running")
    # (the rerun that resumes, partial outputs included, is tested above)


def _start(cmd, log):
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)  # fmt: skip


def _stop(procs):
    for p in procs:  # each in its own session: the worker's nanny takes its child along
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10)


def test_batch_on_dask_scheduler_and_worker_processes(recordings, tmp_path):
    sched_file = tmp_path / "scheduler.json"
    dask = [sys.executable, "-m", "dask"]  # the `dask` command of this interpreter
    procs = []
    with (tmp_path / "dask.log").open("w") as log:
        try:
            procs.append(_start([*dask, "scheduler", "--host",
                                 "127.0.0.1", "--port", "0", "--no-dashboard",
                                 "--scheduler-file", sched_file], log))  # fmt: skip
            deadline = time.monotonic() + 60
            while not sched_file.exists() and time.monotonic() < deadline:
                time.sleep(0.2)
            assert sched_file.exists(), (tmp_path / "dask.log").read_text()
            address = json.loads(sched_file.read_text())["address"]
            assert address.startswith("tcp://127.0.0.1:")
            procs.append(_start([*dask, "worker", address,
                                 "--nthreads", "1", "--nworkers", "1", "--host", "127.0.0.1",
                                 "--no-dashboard"], log))  # fmt: skip
            out = tmp_path / "out"
            res = subprocess.run(
                [sys.executable, "-m", "tcmap_cli", "batch", *map(str, recordings[:2]), "-o",
                 str(out), "--scheduler", address, *MAP_ARGS],
                env={**os.environ, "PYTHONPATH": str(REPO)}, capture_output=True, text=True,
                timeout=300,
            )  # fmt: skip
            assert res.returncode == 0, res.stderr + (tmp_path / "dask.log").read_text()
            table = pd.read_csv(out / "batch.csv")
            assert table["status"].tolist() == ["ok", "ok"]
            assert (table["mapped"] == N_FRAMES).all()
            assert (table["gt_map_error_mean"].astype(float) < 0.15).all()
            # the scheduler file works too, and a finished batch is skipped
            res = subprocess.run(
                [sys.executable, "-m", "tcmap_cli", "batch", *map(str, recordings[:2]), "-o",
                 str(out), "--scheduler", str(sched_file), *MAP_ARGS],
                env={**os.environ, "PYTHONPATH": str(REPO)}, capture_output=True, text=True,
                timeout=300,
            )  # fmt: skip
            assert res.returncode == 0, res.stderr
            assert pd.read_csv(out / "batch.csv")["status"].tolist() == ["skipped", "skipped"]
        finally:
            _stop(procs)
    assert all(p.poll() is not None for p in procs)


def test_unreachable_scheduler_is_one_line_exit_2(recordings, tmp_path):
    res = run("batch", recordings[0], "-o", tmp_path / "o", "--scheduler", "tcp://127.0.0.1:9",
              *MAP_ARGS)  # fmt: skip
    assert res.exit_code == 2
    assert "tcp://127.0.0.1:9: cannot reach the Dask scheduler" in res.output
