"""shapes.npz: every observation of a control run, for `tcmap render`."""

from __future__ import annotations

import numpy as np

from tcmap_cli.control.loop import Observation
from tcmap_cli.control.shapes import ShapeRecorder
from tcmap_cli.render import load_output


class Approaching:
    """M points moving 1 cm closer to their fixed targets at each observation."""

    def __init__(self, m: int = 5, grow_after: int | None = None) -> None:
        self.y = np.column_stack([np.linspace(0, 0.2, m), np.zeros(m), np.full(m, 0.5)])
        self.n = 0
        self.grow_after = grow_after
        self.closed = False

    def observe(self) -> Observation:
        y = self.y
        if self.grow_after is not None and self.n > self.grow_after:
            y = np.vstack([y, y[:1]])
        x = y + [0.0, 0.0, 0.05 - 0.01 * self.n]
        self.n += 1
        return Observation(x, (x - y).reshape(-1), stamp=float(self.n))

    def close(self) -> None:
        self.closed = True


def test_recorder_writes_every_observation(tmp_path):
    src = Approaching()
    rec = ShapeRecorder(src, tmp_path)
    obs = [rec.observe() for _ in range(4)]
    rec.close()
    assert not src.closed  # its owner closes it
    path = rec.save()
    assert path == tmp_path / "shapes.npz"
    with np.load(path) as z:
        assert z["iteration"].tolist() == [0, 1, 2, 3]
        np.testing.assert_array_equal(z["tracked_points"], [o.points for o in obs])
        np.testing.assert_allclose(z["matched_target"], np.repeat(src.y[None], 4, axis=0))
        np.testing.assert_allclose(z["error_norm"], [np.linalg.norm(o.error) for o in obs])
        assert z["stamp"].tolist() == [1.0, 2.0, 3.0, 4.0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shapes.npz"]  # no temporary left
    data = load_output(tmp_path)
    assert data.kind == "control" and len(data.index) == 4
    # every point keeps one colour: its matched position does not move
    assert (data.sequences[0].colors == data.sequences[0].colors[0]).all()


def test_nothing_written_without_observations_or_when_m_changes(tmp_path):
    assert ShapeRecorder(Approaching(), tmp_path).save() is None
    rec = ShapeRecorder(Approaching(grow_after=1), tmp_path)
    for _ in range(4):
        rec.observe()
    assert rec.save() is None and not (tmp_path / "shapes.npz").exists()


def test_recorder_keeps_the_observations_not_the_mapper_results(tmp_path):
    """The loop gets the mapper's result (for its checks); the record keeps what it saves."""
    import dataclasses

    class Mapped(Approaching):
        def observe(self) -> Observation:
            return dataclasses.replace(super().observe(), mapped=object())

    rec = ShapeRecorder(Mapped(), tmp_path)
    assert rec.observe().mapped is not None
    kept = rec.observations[0]
    assert kept.mapped is None and kept.stamp == 1.0 and kept.points.shape == (5, 3)
