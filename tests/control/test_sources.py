from dataclasses import dataclass, field

import numpy as np
import pytest

from tcmap_cli.control.loop import SourceEnded
from tcmap_cli.control.sources import PipelineShapeSource
from tcmap_cli.errors import FrameSkipped


@dataclass
class Frame:
    index: int
    stamp: float


@dataclass
class Result:
    tracked_points: np.ndarray
    error: np.ndarray
    timings_ms: dict = field(default_factory=lambda: {"map": 1.0})


class FakeMapper:
    def __init__(self):
        self.steps = 0

    def step(self, mesh):
        self.steps += 1
        pts = np.full((4, 3), float(mesh))
        return Result(pts, pts - 1.0)


@dataclass
class Seen:  # what Perceiver.perceive returns, as far as the source reads it
    mesh: int
    coverage: float


def perceive(frame):
    if frame.index % 3 == 1:
        raise FrameSkipped("empty mask")
    return Seen(frame.index, 0.1 * frame.index)


def test_pipeline_source_skips_frames_and_ends():
    frames = iter([Frame(i, 0.1 * i) for i in range(5)])
    src = PipelineShapeSource(frames, perceive, FakeMapper())
    obs = [src.observe() for _ in range(3)]  # frames 0, 2, 3 (1 and 4 are skipped)
    assert [o.points[0, 0] for o in obs] == [0.0, 2.0, 3.0]
    assert obs[1].stamp == pytest.approx(0.2) and obs[1].error.shape == (12,)
    assert "perceive" in obs[0].timings_ms and obs[0].timings_ms["map"] == 1.0
    assert [o.coverage for o in obs] == pytest.approx([0.0, 0.2, 0.3])
    with pytest.raises(SourceEnded):
        src.observe()


def test_pipeline_source_gives_up_after_too_many_skips():
    frames = iter([Frame(1, 0.0)] * 5)
    src = PipelineShapeSource(frames, perceive, FakeMapper(), max_skipped=2)
    with pytest.raises(FrameSkipped, match="3 frames in a row skipped \\(last: empty mask\\)"):
        src.observe()
