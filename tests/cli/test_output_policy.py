"""The output policy as a user meets it: concurrent runs, clobbering, inputs, permissions."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from click.testing import CliRunner

from tcmap_cli.cli.main import cli
from tests.cli.conftest import one_line_error, short_recording
from tests.io import recwriters as rw
from tests.io.scene import make_frame

REPO = Path(__file__).resolve().parents[2]


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def short(sample, tmp_path_factory):
    return short_recording(sample, tmp_path_factory.mktemp("short"), 6)


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    return rw.write_rosbag2(
        tmp_path_factory.mktemp("bag") / "r2", [make_frame(k) for k in range(2)]
    )


@pytest.fixture
def umask022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def test_two_concurrent_map_runs_on_one_folder_do_not_mix(short, sample, tmp_path):
    """Two real processes, same -o: one maps, the other exits 2; the folder is one run's."""
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    base = [sys.executable, "-m", "tcmap_cli", "map", str(short), "-q", "-o", str(out),
            "--target", str(sample / "target.ply")]  # fmt: skip
    procs = [
        subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for cmd in (base + ["--ply"], base)
    ]
    results = [(p.pid, *p.communicate(timeout=300), p.returncode) for p in procs]
    codes = sorted(rc for *_, rc in results)
    assert codes == [0, 2], results
    (win_pid, _, _, _), (_, _, err, _) = sorted(results, key=lambda r: r[3])
    assert err.count("\n") == 1 and "Traceback" not in err, err
    # refused while the winner runs (its pid named), or after it, as a non-empty folder
    assert f"is in use by another tcmap run (pid {win_pid})" in err or "not empty" in err, err
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["outputs"]["ply"] is not None) == (out / "ply").is_dir()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no claim left


def test_a_held_output_is_refused_with_the_owner_pid(short, tmp_path):
    out = tmp_path / "out"
    code = textwrap.dedent(f"""
        import sys
        from tcmap_cli.io.output import claim_folder
        with claim_folder({str(out)!r}):
            print("held", flush=True)
            sys.stdin.readline()
    """)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    holder = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True, env=env)  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        for args in (["map", short], ["ingest", short], ["simulate", "sheet-bend"]):
            r = run(*args, "-o", out, "--overwrite")
            one_line_error(r, f"{out}: is in use by another tcmap run (pid {holder.pid})")
    finally:
        holder.communicate("\n", timeout=30)


def test_map_outputs_are_readable_and_never_clobbered(short, sample, tmp_path, umask022):
    out, mcap = tmp_path / "out", tmp_path / "res.mcap"
    target = sample / "target.ply"
    r = run("map", short, "-q", "-o", out, "--target", target, "--ply", "--mcap-out", mcap)
    assert r.exit_code == 0, r.output
    files = [p for p in out.rglob("*") if p.is_file()] + [mcap]
    folders = [out, *(p for p in out.rglob("*") if p.is_dir())]
    assert len(files) > 6
    assert {oct(stat.S_IMODE(p.stat().st_mode)) for p in files} == {"0o644"}
    assert {oct(stat.S_IMODE(p.stat().st_mode)) for p in folders} == {"0o755"}
    before = mcap.read_bytes()
    # --mcap-out is never replaced without --overwrite, and never when it is an input
    r = run("map", short, "-q", "-o", tmp_path / "o2", "--target", target, "--mcap-out", mcap)
    one_line_error(r, f"{mcap}: --mcap-out file exists (use --overwrite to replace it)")
    rec_bytes = short.read_bytes()
    for args in (["--mcap-out", short], ["--mcap-out", target], ["-o", short.parent]):
        r = run("map", short, "-q", "--target", target, "--overwrite", *args)
        one_line_error(r, "would overwrite the input")
    assert short.read_bytes() == rec_bytes and mcap.read_bytes() == before
    assert not (tmp_path / "o2").exists()


def test_ingest_output_policy(bag, tmp_path, umask022):
    out = tmp_path / "ing"
    r = run("ingest", bag, "-o", out, "-q", "--nodes", "100")
    assert r.exit_code == 0, r.output
    assert r.stderr == ""  # -q: no bar, no notes
    assert oct(stat.S_IMODE(out.stat().st_mode)) == "0o755"
    assert {oct(stat.S_IMODE(p.stat().st_mode)) for p in out.iterdir()} == {"0o644"}
    one_line_error(run("ingest", bag, "-o", bag, "--overwrite"), "would overwrite the input")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    one_line_error(run("ingest", bag, "-o", blocker / "a" / "b"), "exists and is not a folder")
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_simulate_beside_its_scenario_but_never_onto_it(tmp_path):
    spec = tmp_path / "s.yaml"
    spec.write_text(
        "name: s\nshape: {type: sheet}\n"
        "grippers:\n  - name: a\n    point: [-0.1, 0, 0]\n    radius: 0.03\n"
        "    waypoints: [{t: 1, translate: [0, 0, 0.05]}]\n",
        encoding="utf-8",
    )
    args = ["--frames", "2", "--resolution", "64x48"]
    r = run("simulate", spec, "-o", tmp_path / "s.yaml" / "out", *args)
    one_line_error(r, "would overwrite the input")
    # simulate writes only its three names, so the scenario's own folder is fine
    r = run("simulate", spec, "-o", tmp_path, *args)
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "groundtruth.npz", "recording.mcap", "s.yaml", "target.ply"
    ]  # fmt: skip
