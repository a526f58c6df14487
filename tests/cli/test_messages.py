"""Bad input as a new user meets it: one line naming the file and the problem, exit 2."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from tcmap_cli.cli.main import cli
from tcmap_cli.io import load_mesh, save_mesh
from tcmap_cli.mesh import Mesh
from tests.cli.conftest import one_line_error, short_recording


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def short(sample, tmp_path_factory):
    return short_recording(sample, tmp_path_factory.mktemp("short"), 3)


@pytest.fixture(scope="module")
def target(sample):
    return load_mesh(sample / "target.ply")


def test_too_small_and_degenerate_targets_name_the_file(short, target, tmp_path):
    small = tmp_path / "small.ply"
    v = np.array([[0, 0, 1.0], [0.1, 0, 1], [0, 0.1, 1], [0.1, 0.1, 1], [0.2, 0.2, 1]])
    save_mesh(small, Mesh(v, np.array([[0, 1, 2], [1, 3, 2], [3, 4, 2]])))
    r = run("map", short, "-t", small, "-o", tmp_path / "o", "-q")
    one_line_error(r, f"{small}: target mesh has 5 vertices, too few for I_max = 30 (needs 33; "
                      "lower --i-max or give a finer target)")  # fmt: skip
    flat = tmp_path / "flat.ply"
    v = target.vertices.copy()
    v[:, 1:] = (0.5, 1.0)  # every triangle collapses onto a line
    save_mesh(flat, Mesh(v, target.faces))
    r = run("map", short, "-t", flat, "-o", tmp_path / "o", "-q")
    one_line_error(r, f"{flat}: target mesh has no non-degenerate faces")
    assert not (tmp_path / "o").exists()  # nothing left behind


def test_disconnected_target_summary_describes_the_mapped_component(short, target, tmp_path):
    two = tmp_path / "two.ply"
    n = target.n_vertices
    v = np.vstack([target.vertices, target.vertices + [0.5, 0, 0]])
    save_mesh(two, Mesh(v, np.vstack([target.faces, target.faces + n])))
    out = tmp_path / "o"
    r = run("map", short, "-t", two, "-o", out, "-q")
    assert r.exit_code == 0, r.output
    s = json.loads((out / "summary.json").read_text())["inputs"]["target"]
    with np.load(out / "maps.npz") as z:
        assert s["vertices"] == len(z["target_vertices"]) == n
        assert s["faces"] == len(z["target_faces"]) == target.n_faces
    assert s["components"] == 2 and s["vertices_read"] == 2 * n
    assert s["area_m2"] == pytest.approx(target.area)


def test_topic_mixups_say_which_option(short, tmp_path):
    r = run("map", short, "--depth-topic", "/camera/camera/color/image_raw", "-o", tmp_path / "o")
    one_line_error(r, "--depth-topic '/camera/camera/color/image_raw' is the colour stream (rgb8); "
                      "depth candidates: /camera/camera/aligned_depth_to_color/image_raw")  # fmt: skip


@pytest.mark.parametrize(("nodes", "cmd"), [("10", "map"), ("10000000", "map"), ("29", "ingest")])
def test_nodes_out_of_range_is_refused_up_front(short, tmp_path, nodes, cmd):
    r = run(cmd, short, "--nodes", nodes, "-o", tmp_path / "o")
    assert r.exit_code == 2
    assert f"Invalid value for '--nodes': {nodes} is not in the range 30<=x<=20000" in r.output
    assert not (tmp_path / "o").exists()


def test_non_utf8_configs_and_binary_traces_are_one_line(repo_root, tmp_path):
    latin = tmp_path / "irb120.yaml"
    latin.write_bytes("# Gerät\nrobots: []\n".encode("latin-1"))
    for args in (["control", "--robots", latin], ["stub", "robots", "--robots", latin]):
        one_line_error(run(*args), f"{latin}: robots config is not UTF-8 text (byte 0xe4")
    trace = tmp_path / "trace.jsonl"
    trace.write_bytes(bytes(range(256)) * 4)
    r = run("stub", "robots", "--robots", repo_root / "sample_data" / "irb120.yaml",
            "--replay", trace, "--duration", "0")  # fmt: skip
    one_line_error(r, f"{trace}: trace is not UTF-8 text (byte 0x80 at offset 128)")
    trace.write_text('{"robot": "left", "kind": "exchange"}\n[1]\n')
    r = run("stub", "robots", "--robots", repo_root / "sample_data" / "irb120.yaml",
            "--replay", trace, "--duration", "0")  # fmt: skip
    one_line_error(r, f"{trace}:1: an exchange needs a string 'request'")


def test_yaml_syntax_errors_give_line_and_column(tmp_path):
    spec = tmp_path / "s.yaml"
    spec.write_text("shape: {type: sheet}\ngrippers:\n  - name: a\n   point: [0, 0, 0]\n")
    r = run("simulate", spec, "-o", tmp_path / "o")
    one_line_error(r, f"{spec}: scenario is not valid YAML: line 4, column 4:")


@pytest.mark.parametrize(
    "args",
    [["ingest", "rec.mcap"], ["simulate", "sheet-bend"], ["batch", "rec.mcap"]],
)
def test_a_missing_required_output_is_a_usage_error(args, tmp_path, monkeypatch):
    # click ≥ 8.3 stops enforcing ``required`` on an option given ``default=None``: the
    # commands then ran on with no output folder and crashed with a traceback.
    monkeypatch.chdir(tmp_path)
    r = run(*args)
    assert r.exit_code == 2, r.output
    assert "Missing option '-o' / '--output'" in r.output
    assert not isinstance(r.exception, TypeError)
    assert list(tmp_path.iterdir()) == []
