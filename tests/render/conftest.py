"""Tiny output folders written by the real export code: 4 tracked points on a 4 × 3 target."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tcmap_cli.io.export import FrameRow, MapExport, MappedFrame, write_json
from tcmap_cli.mesh import Mesh
from tests.conftest import make_grid

#: Target vertex each tracked point maps to (the grid's corners), and NTC's swapped version.
PI_TC = np.array([0, 3, 8, 11])
PI_NTC = np.array([11, 8, 3, 0])
K_MAPPED = 5  # frames 0..5, frame 2 skipped


def tiny_target() -> Mesh:
    """A 4 × 3 grid, 0.2 × 0.12 m, centred in front of the camera at z = 0.5 m."""
    v, f = make_grid(4, 3, width=0.2, height=0.12)
    v = v - [0.1, 0.06, 0.0] + [0.0, 0.0, 0.5]
    return Mesh(v, f)


def points_at(k: int) -> np.ndarray:
    """(4, 3): the tracked points of frame k, near the corners, drifting right by 4 mm a frame."""
    base = np.array(
        [[-0.07, -0.04, 0.5], [0.07, -0.04, 0.5], [-0.07, 0.04, 0.5], [0.07, 0.04, 0.5]]
    )
    return base + [0.004 * k, 0.0, 0.0]


def write_map_folder(
    folder: Path, pi: np.ndarray = PI_TC, method: str = "tc", visible: np.ndarray | None = None
) -> Path:
    """A `tcmap map` output (maps.npz, frames.csv, summary.json); with ``visible`` (K, 4) too."""
    target = tiny_target()
    exp = MapExport(folder, target, flush_every_s=1e9)
    for k in range(K_MAPPED + 1):
        if k == 2:
            exp.add(FrameRow(k, 10.0 + k / 30, "skipped", "empty mask: no pixel matched"))
            continue
        x = points_at(k)
        fr = MappedFrame(k, 10.0 + k / 30, x, pi, x - target.vertices[pi], 12, np.eye(4))
        exp.add(FrameRow(k, fr.stamp, "mapped", "", 12, fr.error_norm, 0.0), fr)
    exp.close()
    write_json(folder / "summary.json", {"method": method, "status": "complete"})
    if visible is not None:
        with np.load(folder / "maps.npz") as z:
            arrays = {name: z[name] for name in z.files if name != "visible"}
        np.savez(folder / "maps.npz", **arrays, visible=visible)
    return folder


@pytest.fixture
def map_folder(tmp_path: Path) -> Path:
    return write_map_folder(tmp_path / "map")


@pytest.fixture
def compare_folder(tmp_path: Path) -> Path:
    out = tmp_path / "cmp"
    write_map_folder(out / "tc", PI_TC, "tc")
    write_map_folder(out / "ntc", PI_NTC, "ntc")
    return out


def write_control_folder(folder: Path, n: int = 4) -> Path:
    """A control run's shapes.npz: 4 points approaching their matched target positions."""
    folder.mkdir(parents=True)
    y_pi = tiny_target().vertices[PI_TC]
    x = np.array([y_pi + (1 - i / n) * np.array([0.0, 0.0, 0.05]) for i in range(n + 1)])
    matched = np.repeat(y_pi[None], n + 1, axis=0)
    err = np.linalg.norm((x - matched).reshape(n + 1, -1), axis=1)
    phase = np.array(["start", *(["control"] * n)])
    np.savez(folder / "shapes.npz", iteration=np.arange(n + 1), phase=phase,
             tracked_points=x, matched_target=matched, error_norm=err)  # fmt: skip
    return folder
