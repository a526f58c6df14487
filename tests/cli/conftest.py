"""Fixtures shared by the CLI tests of map and compare."""

from __future__ import annotations

from itertools import islice
from pathlib import Path

import pytest


@pytest.fixture(scope="module")
def sample(repo_root: Path) -> Path:
    return repo_root / "sample_data" / "sheet-bend"


def short_recording(sample: Path, folder: Path, n_frames: int) -> Path:
    """The sample's first ``n_frames`` frames as a new recording, in a folder without a target."""
    from tcmap_cli.io import open_recording
    from tcmap_cli.io.ros2_mcap_writer import write_rgbd_mcap

    with open_recording(sample / "recording.mcap") as rec:
        write_rgbd_mcap(folder / "rec.mcap", islice(rec.frames(), n_frames))
    return folder / "rec.mcap"


def one_line_error(r, match: str) -> None:
    """A CLI result that failed as bad input: exit 2, one ``tcmap: error:`` line (the last
    line of stderr) containing ``match``, and no traceback."""
    assert r.exit_code == 2, r.output
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("tcmap: error:")]
    assert len(errors) == 1 and r.stderr.splitlines()[-1] == errors[0], r.stderr
    assert match in errors[0], r.stderr
    assert "Traceback" not in r.stderr
