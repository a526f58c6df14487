"""Tiny simulated recordings (6 frames, 240×180) for the batch tests, made once per session."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

N_FRAMES = 6
#: map options of every batch test (small meshes keep the recordings fast)
MAP_ARGS = ("--nodes", "200")


@pytest.fixture(scope="session")
def recordings(tmp_path_factory) -> list[Path]:
    """a/rec.mcap, b/rec.mcap, c/rec.mcap: same file name, each with target.ply and ground truth."""
    from tcmap_cli.sim import RenderOptions, d415_camera, load_scenario, write_simulation

    base = tmp_path_factory.mktemp("recs")
    out = []
    for seed, (scenario, folder) in enumerate([("sheet-bend", "a"), ("hat-lift", "b"),
                                               ("sheet-bend", "c")]):  # fmt: skip
        d = base / folder
        write_simulation(d, load_scenario(scenario), d415_camera(240, 180), RenderOptions(),
                         frames=N_FRAMES, seed=seed)  # fmt: skip
        (d / "recording.mcap").rename(d / "rec.mcap")
        out.append(d / "rec.mcap")
    return out


def copy_recordings(recordings: list[Path], dest: Path, n: int) -> list[Path]:
    """``n`` recordings under ``dest`` (copies of the fixtures, with their folders' files)."""
    out = []
    for i in range(n):
        src = recordings[i % len(recordings)].parent
        d = dest / f"r{i}"
        shutil.copytree(src, d)
        out.append(d / "rec.mcap")
    return out
