"""The object choice through the CLI: map without --color, the self-check, info's table and preview."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from tcmap_cli.cli.main import cli
from tests.perception.scenes import (
    MOTION_SCENES,
    SCENE_FRAMES,
    SCENES,
    SIZE_SCENES,
    simulated_scene,
)


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def scene_dirs(tmp_path_factory):
    base = tmp_path_factory.getbasetemp()
    return {name: simulated_scene(name, base) for name in SCENES}


def _map(folder, out, *extra):
    r = run("map", folder / "recording.mcap", "--groundtruth", folder / "groundtruth.npz",
            "-o", out, "-q", *extra)  # fmt: skip
    assert r.exit_code == 0, r.output
    return json.loads((out / "summary.json").read_text())


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SCENES))
def test_map_without_color_is_as_accurate_as_with_it(scene_dirs, tmp_path, name):
    folder = scene_dirs[name]
    auto = _map(folder, tmp_path / "auto")
    given = _map(folder, tmp_path / "given", "--color", SCENES[name]["object"]["color"])
    assert auto["frames"]["mapped"] == given["frames"]["mapped"] == SCENE_FRAMES
    e_auto = auto["groundtruth"]["map_error_mean"]
    e_given = given["groundtruth"]["map_error_mean"]
    # 1.15: with occlusion-aware tracking the shaded steep parts the automatic mask loses are
    # carried as hidden points instead of being snapped onto the mask's edge; measured on the
    # shaded hat 0.068 against 0.060 with the colour given (0.061 against 0.060 when snapped).
    assert e_auto <= 1.15 * e_given
    assert e_auto < 0.2  # the object was mapped, not the table (0.5–1.0 √area)
    choice = auto["inputs"]["source"]["segmentation"]["choice"]
    assert choice["source"] == "auto" and choice["problem"] == ""
    assert choice["chosen"]["color_hex"] == auto["inputs"]["source"]["segmentation"]["color_hex"]
    assert any(c["background"] for c in choice["candidates"])  # the table, listed as such
    assert choice["doubt"] == "" and auto["mask_coverage"]["low_count"] == 0
    assert auto["motion"]["max_median_displacement"] > 0.1  # it moved: no static-object doubt


def _map_scene(name, tmp_path_factory):
    """``map`` of a simulated scene without --color: its summary and the chosen object."""
    folder = simulated_scene(name, tmp_path_factory.getbasetemp())
    out = tmp_path_factory.mktemp(name) / "m"
    r = run("map", folder / "recording.mcap", "--groundtruth", folder / "groundtruth.npz",
            "-o", out)  # fmt: skip
    assert r.exit_code == 0, r.output
    s = json.loads((out / "summary.json").read_text())
    return folder, s, s["inputs"]["source"]["segmentation"]["choice"]


def test_a_static_object_chosen_beside_another_candidate_is_reported(tmp_path_factory, caplog):
    """A box 2.7× the sheet's score is chosen without a doubt; it never moves, and that is said.

    (Six frames at 30 a second: no later frame for the choice to look at.)"""
    assert "wood-small-sheet-big-box" in SIZE_SCENES
    _, s, choice = _map_scene("wood-small-sheet-big-box", tmp_path_factory)
    assert choice["doubt"] == ""  # size alone did not hint at it
    assert s["motion"]["max_median_displacement"] < 0.04
    sheet = [c["color_hex"] for c in choice["candidates"] if c["score"] > 0][1]
    assert (
        f"({choice['chosen']['color_hex']}) neither moved nor deformed over the {SCENE_FRAMES} "
        f"mapped frames" in caplog.text
    )
    assert f"in view ({sheet})" in caplog.text and "pass it as --color" in caplog.text


def test_a_grey_cloth_that_moves_is_mapped_instead_of_the_red_box_beside_it(
    tmp_path_factory, caplog
):
    """Colour and shape chose the box (the cloth has no chroma); the later frames show it stood
    still while the cloth moved, and the run says it went by motion."""
    folder, s, choice = _map_scene("grey-cloth-red-box", tmp_path_factory)
    assert choice["chosen_by_motion"] is True and choice["chosen"]["motion"] >= 0.1
    box = MOTION_SCENES["grey-cloth-red-box"]["distractors"][0]["color"]
    assert choice["chosen"]["color_hex"] != box
    assert s["groundtruth"]["map_error_mean"] < 0.06  # 0.031; the box, given as --color: 0.19
    assert "the object was chosen by its motion: the most object-like colour" in caplog.text
    assert "neither moved nor deformed" not in caplog.text
    info = run("info", folder / "recording.mcap")  # info shows the same choice, and why
    assert info.exit_code == 0, info.output
    assert f"object colour: {choice['chosen']['color_hex']}" in info.output
    assert "auto (by motion in later frames)" in info.output
    assert "WARNING: the object was chosen by its motion" in info.output
    assert "0 % of it changed in later frames" in info.output  # the box


def test_table_colour_is_refused_and_force_goes_on(scene_dirs, tmp_path):
    folder = scene_dirs["green-sheet"]
    table = SCENES["green-sheet"]["table"]["color"]
    r = run("map", folder / "recording.mcap", "-o", tmp_path / "m", "-q", "--color", table)
    assert r.exit_code == 2
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in r.output
    assert "frame 0: the --color mask looks like background: covers 9" in line
    assert "touches 4 image borders" in line and "candidates for --color: #" in line
    r = run("ingest", folder / "recording.mcap", "-o", tmp_path / "i", "--color", table)
    assert r.exit_code == 2 and "looks like background" in r.stderr
    assert not (tmp_path / "i").exists()
    r = run("ingest", folder / "recording.mcap", "-o", tmp_path / "i", "--color", table, "--force")
    assert r.exit_code == 0, r.output
    meta = json.loads((tmp_path / "i" / "ingest.json").read_text())
    assert meta["segmentation"]["forced"] is True
    assert meta["segmentation"]["choice"]["chosen"]["share"] > 0.5


def test_info_lists_the_candidates_and_draws_the_preview(scene_dirs, tmp_path):
    folder = scene_dirs["green-beam-distractor"]
    png = tmp_path / "preview.png"
    r = run("info", folder / "recording.mcap", "--preview", png)
    assert r.exit_code == 0, r.output
    out = r.stdout
    assert "candidates (1 dominant plane(s)):" in out
    assert "hex       L*     a*     b*  share  borders  on-plane  solidity" in out
    rows = [ln for ln in out.splitlines() if ln.startswith(("  -> #", "     #"))]
    assert len(rows) >= 3  # beam, box, table
    assert rows[0].startswith("  -> #") and "object-like" in rows[0]  # the beam, chosen
    assert any("lies on the dominant plane" in ln for ln in rows)  # the table
    assert "WARNING" not in out
    img = cv2.imread(str(png))
    assert img.shape == (480, 640, 3)
    with np.load(folder / "groundtruth.npz") as gt:
        truth = gt["masks"][0]
    # The chosen mask is filled in red: the beam's pixels turned redder, the table's did not.
    src = json.loads(run("info", folder / "recording.mcap", "--json").stdout)
    assert src["segmentation"]["choice"]["chosen"]["pixels"] == pytest.approx(truth.sum(), rel=0.1)
    red = img[..., 2].astype(int) - img[..., 1].astype(int)
    assert np.median(red[truth]) > 100 and np.median(red[~truth]) < 0
    # A given table colour is shown as a warning (ingest/map would stop).
    table = SCENES["green-beam-distractor"]["table"]["color"]
    r = run("info", folder / "recording.mcap", "--color", table)
    assert r.exit_code == 0 and "WARNING: the --color mask looks like background" in r.stdout


def test_map_exits_2_when_no_frame_could_be_mapped(scene_dirs, tmp_path):
    folder = scene_dirs["wood-hat"]
    out = tmp_path / "m"
    r = run("map", folder / "recording.mcap", "-o", out, "-q", "--depth-range", "2,3")
    assert r.exit_code == 2
    assert (
        f"none of the {SCENE_FRAMES} frames could be mapped ({SCENE_FRAMES} × no depth inside "
        "--depth-range 2,3 m" in r.stderr
    )
    assert (out / "frames.csv").name in r.stderr  # per-frame details (the depth span) are there
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"]["mapped"] == 0  # what was written stays
    r = run(
        "compare", folder / "recording.mcap", "-o", tmp_path / "c", "-q", "--depth-range", "2,3"
    )
    assert r.exit_code == 2 and f"none of the {SCENE_FRAMES} frames could be mapped" in r.stderr


def test_info_preview_that_cannot_be_written_exits_2(scene_dirs, tmp_path):
    (tmp_path / "file").write_text("not a folder")
    bad = tmp_path / "file" / "p.png"
    r = run("info", scene_dirs["wood-hat"] / "recording.mcap", "--preview", bad)
    assert r.exit_code == 2 and "file: exists and is not a folder" in r.stderr
    assert "Traceback" not in r.output and not r.stdout
    assert len(r.stderr.strip().splitlines()) == 1


def test_a_small_distractor_mapped_instead_of_the_object_is_reported(tmp_path_factory, tmp_path):
    # The olive sheet's 4 cm box given as the object: its surface is a few % of the target's.
    from tests.perception.scenes import NEAR_SCENES

    assert "olive-on-green" in NEAR_SCENES
    folder = simulated_scene("olive-on-green", tmp_path_factory.getbasetemp())
    r = run("map", folder / "recording.mcap", "--groundtruth", folder / "groundtruth.npz",
            "--color", "#904f47", "-o", tmp_path / "box")  # fmt: skip
    assert r.exit_code == 0, r.output
    summary = json.loads((tmp_path / "box" / "summary.json").read_text())
    assert summary["groundtruth"]["map_error_mean"] > 0.15  # the box, not the sheet
    assert summary["surface_area"]["max"] < 0.22
    lines = [ln for ln in r.stderr.splitlines() if "stays under 22 % of the target's area" in ln]
    assert len(lines) == 1 and "a distractor taken for the object" in lines[0]
    r = run("map", folder / "recording.mcap", "-o", tmp_path / "sheet")  # the sheet: no such line
    assert r.exit_code == 0, r.output
    assert "stays under 22 %" not in r.stderr
