"""Recordings of the synthetic scene in every container and encoding (written once per session)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.io import recwriters as rw
from tests.io.scene import make_frame

N_FRAMES = 3


@pytest.fixture(scope="session")
def scene_frames():
    return [make_frame(k) for k in range(N_FRAMES)]


def _build(root: Path, frames) -> dict[str, Path]:
    out: dict[str, Path] = {}
    for v in rw.VARIANTS:
        out[f"mcap-ros2-{v}"] = rw.write_mcap_ros(root / f"ros2_{v}.mcap", frames, v)
        out[f"bag-{v}"] = rw.write_bag(root / f"{v}.bag", frames, v)
    out["mcap-ros1-raw"] = rw.write_mcap_ros(root / "ros1.mcap", frames, "raw", ros1=True)
    out["mcap-ros1-jpeg"] = rw.write_mcap_ros(root / "ros1_j.mcap", frames, "jpeg", ros1=True)
    out["mcap-ros2-lz4"] = rw.write_mcap_ros(root / "lz4.mcap", frames, "raw", compression="lz4")
    out["mcap-ros2-nochunkcomp"] = rw.write_mcap_ros(
        root / "nc.mcap", frames, "raw", compression="none"
    )
    out["mcap-ros2-native"] = rw.write_mcap_ros2_native(root / "native.mcap", frames)
    out["mcap-protobuf-raw"] = rw.write_mcap_protobuf(root / "pb.mcap", frames)
    out["mcap-protobuf-jpeg"] = rw.write_mcap_protobuf(root / "pb_j.mcap", frames, "jpeg")
    out["mcap-json-raw"] = rw.write_mcap_json(root / "js.mcap", frames)
    out["rosbag2-sqlite3-raw"] = rw.write_rosbag2(root / "r2_sqlite", frames)
    out["rosbag2-mcap-raw"] = rw.write_rosbag2(root / "r2_mcap", frames, storage="mcap")
    out["rosbag2-sqlite3-jpeg"] = rw.write_rosbag2(root / "r2_sqlite_j", frames, "jpeg")
    out["db3-raw"] = next((root / "r2_sqlite").glob("*.db3"))
    return out


@pytest.fixture(scope="session")
def recordings(tmp_path_factory, scene_frames) -> dict[str, Path]:
    return _build(tmp_path_factory.mktemp("recordings"), scene_frames)
