"""`tcmap map`: defaults on the sample, the export reopened, inputs, bad input exit 2, Ctrl-C."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import trimesh
from click.testing import CliRunner

from tcmap_cli.cli.main import cli
from tests.cli.conftest import one_line_error, short_recording
from tests.conftest import default_sigint
from tests.perception.scenes import simulated_scene

SHORT = 8


def run(*args, **kw):
    return CliRunner().invoke(cli, [str(a) for a in args], **kw)


@pytest.fixture(scope="module")
def short(sample, tmp_path_factory):
    return short_recording(sample, tmp_path_factory.mktemp("short"), SHORT)


def check_contract(out, k, n_target):
    with np.load(out / "maps.npz") as z:
        m = z["tracked_points"].shape[1]
        assert m > 100
        shapes = {
            "stamp": (k,), "tracked_points": (k, m, 3), "target_index": (k, m),
            "error": (k, m, 3), "error_norm": (k,), "n_retrieved": (k,),
            "target_vertices": (n_target, 3), "fmap_cols": (k,),
        }  # fmt: skip
        for name, shape in shapes.items():
            assert z[name].shape == shape, name
        assert z["fmap"].shape[:2] == (k, 30) and z["fmap"].shape[2] == z["fmap_cols"].max()
        assert z["target_index"].dtype == np.int64 and z["n_retrieved"].dtype == np.int64
        assert z["target_faces"].dtype == np.int64 and z["target_faces"].shape[1] == 3
        assert z["stamp"][0] == pytest.approx(1700000000.0)
        np.testing.assert_allclose(
            z["error"], z["tracked_points"] - z["target_vertices"][z["target_index"]]
        )
    df = pd.read_csv(out / "frames.csv")
    assert len(df) == k and (df.status == "mapped").all()
    assert (df.total_ms > 0).all()
    return json.loads((out / "summary.json").read_text())


def test_map_as_typed_on_the_sample(sample, tmp_path, monkeypatch, caplog):
    monkeypatch.chdir(tmp_path)
    r = run("map", "--groundtruth", sample / "groundtruth.npz", "--ply", "--mcap-out", "res.mcap")
    assert r.exit_code == 0, r.output
    out = tmp_path / "sheet-bend-map"
    assert r.stdout.startswith(f"{out}: 40 of 40 frames mapped (0 skipped)")
    # stderr notes go through logging (captured by pytest here)
    assert "bundled sample" in caplog.text and "found beside the recording" in caplog.text
    s = check_contract(out, 40, 532)
    assert s["status"] == "complete" and s["method"] == "tc"
    assert s["inputs"]["target"]["how"] == "default file"
    assert s["streams"]["color"] == "/camera/camera/color/image_raw"
    assert s["options"]["mapper"]["i_max"] == 30
    assert s["timing"]["end_to_end"]["hz_median"] > 0
    assert s["timing"]["stages"]["basis"]["p95_ms"] >= s["timing"]["stages"]["basis"]["median_ms"]
    assert s["groundtruth"]["map_error_mean"] < 0.05
    assert s["surface_area"]["flagged_count"] == 0 and s["surface_area"]["max"] < 0.95
    assert s["surface_area"]["applies"] is True
    assert len(s["hidden_share"]["per_frame"]) == 40 and s["hidden_share"]["max"] < 0.05
    assert [r.message for r in caplog.records if r.levelname == "WARNING"] == []  # none in doubt
    assert "map error mean" in r.stdout
    tm = trimesh.load(out / "ply" / "frame_000039.ply", process=False)
    assert tm.visual.vertex_colors.shape == (len(tm.vertices), 4)
    from mcap.reader import make_reader

    with (tmp_path / "res.mcap").open("rb") as fh:
        summ = make_reader(fh).get_summary()
    assert sorted(c.topic for c in summ.channels.values()) == [
        "/tcmap/error", "/tcmap/matched_target", "/tcmap/target", "/tcmap/tracked_points",
    ]  # fmt: skip
    assert summ.statistics.message_count == 1 + 3 * 40
    # a second run as typed goes to a new folder
    r2 = run("map", sample / "recording.mcap", "--i-max", "12", "--nodes", "200", "-q")
    assert r2.exit_code == 0, r2.output
    assert (tmp_path / "sheet-bend-map-2" / "maps.npz").is_file()
    assert r2.stderr == ""


def test_map_ntc_from_an_ingest_folder(short, sample, tmp_path):
    ing = tmp_path / "ing"
    assert run("ingest", short, "-o", ing).exit_code == 0
    out = tmp_path / "out"
    r = run("map", ing, "--target", sample / "target.ply", "--method", "ntc", "-o", out)
    assert r.exit_code == 0, r.output
    s = check_contract(out, SHORT, 532)
    assert s["method"] == "ntc" and s["inputs"]["source"]["kind"] == "ingest folder"
    with np.load(out / "maps.npz") as z:
        assert z["fmap_cols"].tolist() == [30] * SHORT  # J = I


def test_target_defaults_to_the_last_frame(short, tmp_path, caplog):
    out = tmp_path / "out"
    r = run("map", short, "-o", out, "--literal", "--no-slant")
    assert r.exit_code == 0, r.output
    assert "using its last meshed frame 7" in caplog.text
    s = json.loads((out / "summary.json").read_text())
    assert s["inputs"]["target"]["how"] == "recording frame 7"
    assert s["options"]["mapper"]["align"] == "sign" and s["options"]["mapper"]["slant"] is False
    # A frame is a visible side like the others: more of the object than it is no warning
    # (the sample's first frames measure 1.06–1.07× its last).
    assert s["surface_area"]["applies"] is False and s["surface_area"]["per_frame"] == []
    assert "larger than the whole target" not in caplog.text
    with np.load(out / "maps.npz") as z:  # the last frame maps onto itself
        assert np.linalg.norm(z["error"][-1], axis=1).mean() < 0.02
    # --overwrite replaces the previous run's outputs (no stale PLYs)
    (out / "ply").mkdir()
    (out / "ply" / "frame_000099.ply").write_text("stale")
    r = run("map", short, "-o", out, "--overwrite", "-q", "--target", short)
    assert r.exit_code == 0, r.output
    assert not (out / "ply").exists()
    out2 = tmp_path / "out2"
    r = run("map", short, "-o", out2, "--target", short, "--target-frame", "2", "-q")
    assert r.exit_code == 0, r.output
    s = json.loads((out2 / "summary.json").read_text())
    assert s["inputs"]["target"]["how"] == "recording frame 2"


def test_bad_inputs_exit_2(short, sample, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    garbage = tmp_path / "bad.ply"
    garbage.write_text("ply\nthis is not a mesh\n")
    full = tmp_path / "full"
    full.mkdir()
    (full / "x").write_text("x")
    wrong_gt = tmp_path / "wrong_gt.npz"
    with np.load(sample / "groundtruth.npz") as z:
        np.savez(wrong_gt, **{k: z[k] for k in z.files if k != "stamps"}, stamps=z["stamps"] + 9)
    cases = [
        (["map", tmp_path / "missing.mcap"], "missing.mcap: no such recording"),
        (["map", short, "--groundtruth", wrong_gt, "--target", sample / "target.ply"],
         "no ground-truth frame within 0.001 s"),
        (["map", short, "--groundtruth", sample / "groundtruth.npz"],  # target: frame 7, not 39
         "is it the ground truth of this recording?"),
        (["map", short, "--groundtruth", tmp_path / "gt.npz"], "no such ground-truth file"),
        (["map", short, "--target", garbage], "bad.ply"),
        (["map", short, "--target", tmp_path / "nope.ply"], "nope.ply: no such file"),
        (["map", short, "--target", tmp_path / "nope.bag"], "no such target"),
        (["map", short, "--target", sample / "target.ply", "--target-frame", "3"],
         "--target-frame needs a recording"),
        (["map", short, "--i-max", "4"], "i_initial ≤ i_update < i_max"),
        (["map", short, "--groundtruth", garbage], "bad.ply: not a ground-truth .npz"),
        (["map", short, "-o", full], "not empty (use --overwrite)"),
        (["map", short, "--color", "nocolour"], "--color 'nocolour'"),
        (["compare", short, "--target", garbage], "bad.ply"),
        (["map", short, "--target", sample / "target.ply", "--mcap-out", full / "x" / "r.mcap"],
         "full/x: exists and is not a folder"),
    ]  # fmt: skip
    for args, match in cases:
        r = run(*args)
        assert r.exit_code == 2, (args, r.output)
        assert match in r.stderr, (args, r.stderr)
        # notes ("tcmap: output: …") may come first; the error is one line, the last
        errors = [ln for ln in r.stderr.splitlines() if ln.startswith("tcmap: error:")]
        assert len(errors) == 1 and r.stderr.splitlines()[-1] == errors[0], r.stderr
        assert "Traceback" not in r.stderr, r.stderr
    r = run("map", short, "--method", "zoomin")
    assert r.exit_code == 2 and "zoomin" in r.stderr
    r = run("map", short, "--preset", "turbo")
    assert r.exit_code == 2 and "turbo" in r.stderr


def test_presets_reach_the_mapper(short, tmp_path):
    """--preset / --literal / --step pick the mapper options recorded in the summary."""
    import json

    for args, expect in (
        (["--preset", "fast"], {"step": 4, "tracking": "smooth"}),
        (["--literal"], {"align": "sign", "tracking": "vertex"}),
        (["--step", "2"], {"step": 2, "align": "procrustes"}),
    ):
        out = tmp_path / "-".join(a.strip("-") for a in args)
        r = run("map", short, "-o", out, "-q", *args)
        assert r.exit_code == 0, r.output
        mapper = json.loads((out / "summary.json").read_text())["options"]["mapper"]
        assert {k: mapper[k] for k in expect} == expect, mapper


@pytest.fixture(scope="module")
def long_rec(sample, tmp_path_factory):
    """The sample three times over (120 frames): long enough that Ctrl-C lands mid-run."""
    from dataclasses import replace

    from tcmap_cli.io import open_recording
    from tcmap_cli.io.ros2_mcap_writer import write_rgbd_mcap

    d = tmp_path_factory.mktemp("long")
    with open_recording(sample / "recording.mcap") as rec:
        frames = list(rec.frames())
    dt = frames[1].stamp - frames[0].stamp
    looped = (
        replace(f, index=i * len(frames) + f.index, stamp=f.stamp + i * len(frames) * dt)
        for i in range(3)
        for f in frames
    )
    write_rgbd_mcap(d / "long.mcap", looped, compression="none")
    (d / "target.ply").write_bytes((sample / "target.ply").read_bytes())
    return d / "long.mcap"


def _session_members(sid: int) -> list[int]:
    """Live processes of session ``sid`` (field 6 of /proc/PID/stat), zombies excluded."""
    out = []
    for stat in os.listdir("/proc"):
        if not stat.isdigit():
            continue
        try:
            with open(f"/proc/{stat}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] != "Z" and int(fields[3]) == sid:
            out.append(int(stat))
    return out


def test_an_error_in_the_producer_is_one_line_and_keeps_the_frames_done(sample, tmp_path):
    """A damaged chunk half-way through: read in the producer process, reported as usual."""
    data = bytearray((sample / "recording.mcap").read_bytes())
    mid = len(data) // 2
    data[mid : mid + 2000] = bytes(2000)
    rec = tmp_path / "damaged.mcap"
    rec.write_bytes(bytes(data))
    out = tmp_path / "out"
    r = run("map", rec, "--target", sample / "target.ply", "-o", out, "-q")
    assert r.exit_code == 2, r.output
    assert r.stderr.splitlines()[-1].startswith(f"tcmap: error: {rec}: corrupt MCAP after ")
    assert "Traceback" not in r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"].startswith("failed: ") and s["timing"]["throughput"]["producer"] == "process"
    with np.load(out / "maps.npz") as z:
        assert 0 < len(z["stamp"]) == s["frames"]["mapped"] < 40
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def test_ctrl_c_keeps_the_frames_done(long_rec, tmp_path, repo_root):
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(repo_root), "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "tcmap_cli", "-vv", "map", long_rec, "-o", out],
        stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path, start_new_session=True,
        preexec_fn=default_sigint,
    )  # fmt: skip
    assert proc.stderr is not None
    for line in proc.stderr:
        if "frame 3 mapped" in line:
            os.killpg(proc.pid, signal.SIGINT)  # as a terminal does: the producer process too
            break
    rest = proc.stderr.read()
    assert proc.wait(timeout=60) == 130, rest
    assert not _session_members(proc.pid), "a process of the run outlived it"
    assert "tcmap: interrupted" in rest
    with np.load(out / "maps.npz") as z:
        k = len(z["stamp"])
        assert 4 <= k < 120
        assert z["tracked_points"].shape[0] == k
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and s["frames"]["mapped"] == k
    assert len(pd.read_csv(out / "frames.csv")) == k
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
    shutil.rmtree(out)


@pytest.mark.parametrize("name", ["tum_fr1_slambook2_ch7.bag", "slambook2_ch5_compressed.mcap"])
def test_map_real_recordings(realdata_dir, tmp_path, name):
    """Real sensor frames (a static scene, a moving camera): the containers map end to end.

    The scenes show furniture and floors but no manipulated object, so the run stops and says
    so (listing the candidates) unless --force.
    """
    out = tmp_path / "out"
    r = run("map", realdata_dir / name, "-o", out, "-q")
    assert r.exit_code == 2
    assert "frame 0: nothing object-like is visible; candidates for --color: #" in r.stderr
    r = run("map", realdata_dir / name, "-o", out, "-q", "--force", "--overwrite")
    assert r.exit_code == 0, r.output
    s = json.loads((out / "summary.json").read_text())
    k = s["frames"]["mapped"]
    assert k == s["frames"]["total"] >= 2
    assert s["inputs"]["target"]["how"] == f"recording frame {k - 1}"
    with np.load(out / "maps.npz") as z:
        assert z["tracked_points"].shape[0] == k
        assert np.isfinite(z["error"]).all()
        assert z["target_index"].min() >= 0 and z["target_index"].max() < len(z["target_vertices"])


def test_a_mesh_covering_little_of_the_object_is_reported(tmp_path_factory, tmp_path, caplog):
    """A sheet seen at 15° elevation: as it bends the sensor loses depth on most of it."""
    folder = simulated_scene("grazing-sheet", tmp_path_factory.getbasetemp())
    r = run("map", folder / "recording.mcap", "--groundtruth", folder / "groundtruth.npz",
            "-o", tmp_path / "m")  # fmt: skip
    assert r.exit_code == 0, r.output
    s = json.loads((tmp_path / "m" / "summary.json").read_text())
    cover = s["mask_coverage"]
    assert cover["low_frames"][:2] == [3, 4] and cover["min"] < 0.1
    # The frames said to rest on a part of the object are the worse ones: the map error there,
    # against the frames before (0.043–0.049 / 0.064, 0.059; above 0.2 in frame 4 before the
    # tracking's 3-D term doubled where the frame is not noisy and the map's hysteresis).
    errors = s["groundtruth"]["per_frame"]["map_error"]
    assert max(errors[:3]) < 0.06 and errors[4] > max(errors[:3])
    # The warning names exactly the low frames the summary lists: 3, 4 and, with some versions
    # of the installed packages, also 5, whose mesh is a 1 % sliver (map error ≈ 0.46 there).
    low = ", ".join(map(str, cover["low_frames"]))
    assert f"({low}) the mesh covers less than 50 % of the object's mask" in caplog.text


def test_a_surface_larger_than_the_target_is_reported(tmp_path_factory, tmp_path):
    """A box of the sheet's colour touching it is merged into the mask: more than the target."""
    folder = simulated_scene("touching-same-colour-box", tmp_path_factory.getbasetemp())
    r = run("map", folder / "recording.mcap", "--groundtruth", folder / "groundtruth.npz",
            "-o", tmp_path / "m", "-q")  # fmt: skip
    assert r.exit_code == 0, r.output
    s = json.loads((tmp_path / "m" / "summary.json").read_text())
    area = s["surface_area"]
    assert len(area["per_frame"]) == 6 and area["max"] > 1.03
    assert area["flagged_frames"][:2] == [0, 1]
    assert area["flagged_count"] == len(area["flagged_frames"])
    assert s["groundtruth"]["map_error_mean"] > 0.06  # the maps said wrong are (≈ 0.03 without)
    frames = ", ".join(str(k) for k in area["flagged_frames"])
    k = int(np.argmax(area["per_frame"]))
    assert (
        f"tcmap: warning: in {area['flagged_count']} mapped frame(s) ({frames}) the retrieved "
        f"surface is larger than the whole target ({area['max']:.2f}× its area in frame {k}), "
        "while it holds only the object's visible side"
    ) in r.stderr  # -q keeps it
    # Its ingest folder, mapped, runs the same checks (the meshes read back from the PLYs).
    assert run("ingest", folder / "recording.mcap", "-o", tmp_path / "ing").exit_code == 0
    r = run("map", tmp_path / "ing", "--target", folder / "target.ply", "-o", tmp_path / "i", "-q")
    assert r.exit_code == 0, r.output
    again = json.loads((tmp_path / "i" / "summary.json").read_text())
    assert again["inputs"]["source"]["kind"] == "ingest folder"
    for block in ("surface_area", "hidden_share", "hidden_facing", "slide_speed"):
        assert again[block] == s[block], block
    assert f"tcmap: warning: in {area['flagged_count']} mapped frame(s) ({frames}) " in r.stderr


def test_a_target_in_millimetres_is_refused(sample, short, tmp_path):
    """Once mapped as if in metres (exit 0, map error 0.52 √area, ‖e‖ 10⁴ m); now exit 2."""
    target = trimesh.load(sample / "target.ply", process=False)
    target.apply_scale(1000.0)
    target.export(tmp_path / "goal_mm.ply")
    r = run("map", short, "--target", tmp_path / "goal_mm.ply", "-o", tmp_path / "m")
    one_line_error(r, f"none of the {SHORT} frames could be mapped ({SHORT} × mapping: the "
                      "target's size is 10")  # fmt: skip
    assert "× the object's (√area 24" in r.stderr and "both must be in metres" in r.stderr


@pytest.fixture(scope="module")
def grazing_ingest(tmp_path_factory):
    """The grazing-sheet scene, its ingest folder and the ingest run's stderr lines."""
    folder = simulated_scene("grazing-sheet", tmp_path_factory.getbasetemp())
    ing = tmp_path_factory.mktemp("grazing") / "ing"
    r = run("ingest", folder / "recording.mcap", "-o", ing)
    assert r.exit_code == 0, r.output
    return folder, ing, r.stderr.splitlines()


def test_ingest_records_the_mask_coverage_and_warns_as_map_does(grazing_ingest):
    _, ing, warnings = grazing_ingest
    rows = list(csv.DictReader((ing / "frames.csv").open()))
    cover = [float(row["mask_coverage"]) for row in rows]
    assert min(cover[:3]) > 0.7 and max(cover[3:]) < 0.15  # the sheet turns to grazing
    meta = json.loads((ing / "ingest.json").read_text())
    assert meta["mask_coverage"]["low_frames"] == [3, 4, 5]
    assert [w for w in warnings if "of the object's mask" in w] == [
        "tcmap: warning: in 3 meshed frame(s) (3, 4, 5) the mesh covers less than 50 % of the "
        f"object's mask (frame 5: {100 * cover[5]:.0f} %): no depth on much of the mask, or the "
        "mask holds separate surfaces of which the mesh kept one, so those meshes hold a part "
        "of the object and maps made from them are likely wrong"
    ]


def test_map_and_compare_of_an_ingest_folder_report_the_recorded_coverage(
    grazing_ingest, tmp_path, caplog
):
    folder, ing, _ = grazing_ingest
    r = run("map", folder / "recording.mcap", "-o", tmp_path / "rec")
    assert r.exit_code == 0, r.output
    recorded = json.loads((tmp_path / "rec" / "summary.json").read_text())["mask_coverage"]
    # Frame 5 (a 1 % sliver) is mapped or not depending on the installed packages' numerics,
    # and on the mesh's float32 copy in the ingest folder (skipped there when no tracked point
    # is near the sliver).
    assert recorded["low_frames"] in ([3, 4], [3, 4, 5])
    caplog.clear()
    r = run("map", ing, "--target", folder / "target.ply", "-o", tmp_path / "m")
    assert r.exit_code == 0, r.output
    want = json.loads((tmp_path / "m" / "summary.json").read_text())["mask_coverage"]
    if want["low_frames"] == recorded["low_frames"]:
        assert want == recorded
    else:
        assert {want["low_frames"][-1], recorded["low_frames"][-1]} == {4, 5}
        assert want["low_frames"][:2] == recorded["low_frames"][:2] == [3, 4]
    line = (
        f"in {want['low_count']} mapped frame(s) ({', '.join(map(str, want['low_frames']))}) "
        "the mesh covers less than 50 %"
    )
    assert line in caplog.text
    caplog.clear()
    r = run("compare", ing, "--target", folder / "target.ply", "-o", tmp_path / "c")
    assert r.exit_code == 0, r.output
    for m in ("tc", "ntc"):
        s = json.loads((tmp_path / "c" / m / "summary.json").read_text())
        assert s["mask_coverage"] == want
    assert caplog.text.count(line) == 1


def test_an_ingest_folder_without_coverage_still_maps(grazing_ingest, tmp_path, caplog):
    """A folder written before ingest recorded the coverage: mapped, coverage unknown."""
    folder, ing, _ = grazing_ingest
    old = tmp_path / "old"
    shutil.copytree(ing, old)
    rows = list(csv.DictReader((ing / "frames.csv").open()))
    with (old / "frames.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, [f for f in rows[0] if f != "mask_coverage"], extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    meta = json.loads((old / "ingest.json").read_text())
    meta.pop("mask_coverage", None)  # absent before ingest recorded it
    (old / "ingest.json").write_text(json.dumps(meta))
    caplog.clear()
    r = run("map", old, "--target", folder / "target.ply", "-o", tmp_path / "m")
    assert r.exit_code == 0, r.output
    s = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert s["frames"]["mapped"] in (5, 6)  # frame 5, the sliver: as in the test above
    assert s["mask_coverage"] == {"threshold": 0.5, "min": None, "low_frames": [], "low_count": 0}
    assert "of the object's mask" not in caplog.text


@pytest.mark.parametrize("cell", ["x", "-0.1", "nan"])
def test_a_bad_recorded_coverage_is_refused(grazing_ingest, tmp_path, cell):
    from tcmap_cli.errors import RecordingError
    from tcmap_cli.pipeline.source import IngestFolderSource

    _, ing, _ = grazing_ingest
    bad = tmp_path / "bad"
    shutil.copytree(ing, bad)
    text = (bad / "frames.csv").read_text().splitlines()
    text[2] = text[2].rsplit(",", 1)[0] + f",{cell}"
    (bad / "frames.csv").write_text("\n".join(text) + "\n")
    with pytest.raises(RecordingError, match=rf"frames.csv: frame 1: mask_coverage '{cell}' is "):
        list(IngestFolderSource(bad).frames())
