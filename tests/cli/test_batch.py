"""`tcmap batch` bad input: one line naming the problem, exit 2, before any cluster starts."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from tcmap_cli.cli.main import cli


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture
def rec(tmp_path):
    p = tmp_path / "a" / "rec.mcap"
    p.parent.mkdir()
    p.write_bytes(b"x")
    return p


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["batch", "-o", "{out}"], "no recordings given"),
        (["batch", "{tmp}/none.mcap", "-o", "{out}"], "none.mcap: no such recording"),
        (["batch", "--from", "{tmp}/list.txt", "-o", "{out}"], "list.txt: cannot read the recording list"),
        (["batch", "{rec}", "-o", "{out}", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"],
         "--workers starts a local cluster"),
        (["batch", "{rec}", "-o", "{out}", "--scheduler", "tcp://127.0.0.1:9"],
         "cannot reach the Dask scheduler"),
        (["batch", "{rec}", "-o", "{out}", "--groundtruth", "{tmp}/g.npz"],
         "groundtruth.npz beside each recording"),
        (["batch", "{rec}", "-o", "{rec}"], "would overwrite the input"),
    ],
)  # fmt: skip
def test_bad_input_exit_2(tmp_path, rec, args, match):
    fill = {"tmp": tmp_path, "rec": rec, "out": tmp_path / "out"}
    res = run(*[a.format(**fill) for a in args])
    assert res.exit_code == 2, res.output
    assert match in res.output
    assert "Traceback" not in res.output


def test_refuses_a_folder_that_is_not_a_batch(tmp_path, rec):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    res = run("batch", rec, "-o", out)
    assert res.exit_code == 2
    assert "not empty" in res.output
    assert (out / "notes.txt").read_text() == "mine"
