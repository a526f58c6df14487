"""The run loop on synthetic meshes: skipped frames, both methods, interrupts, PLYs."""

import json

import numpy as np
import pandas as pd
import pytest
import trimesh

from tcmap_cli.bench.synthetic import make_sequence
from tcmap_cli.errors import MappingError
from tcmap_cli.mapping import MapperOptions, TimeConsistentMapper, refine
from tcmap_cli.mesh import Mesh
from tcmap_cli.pipeline.run import MethodOutput, RunOptions, ntc_result, run_map
from tcmap_cli.pipeline.source import FrameSource, SourceFrame
from tcmap_cli.pipeline.target import TargetChoice

N_FRAMES = 8


class ListSource(FrameSource):
    def __init__(self, frames):
        self.path = "synthetic"
        self._frames = frames

    def frames(self):
        yield from self._frames

    def describe(self):
        return {"kind": "synthetic", "streams": None}


@pytest.fixture(scope="module")
def seq():
    return make_sequence(n_frames=N_FRAMES, n_nodes=300, seed=4)


def _frames(seq):
    tiny = Mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]]), np.array([[0, 1, 2]]))
    out = []
    for k, mesh in enumerate(seq.frames):
        out.append(SourceFrame(k, 10 + k / 30, mesh, "", {"read": 0.1}))
    out.insert(2, SourceFrame(100, 10.05, None, "empty mask: no pixel matched"))
    out.insert(4, SourceFrame(101, 10.09, tiny))  # too small for I_max: mapping skip
    return out


@pytest.fixture(scope="module")
def both(seq, tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    res = run_map(
        ListSource(_frames(seq)),
        TargetChoice(seq.target, out / "t.ply", "file"),
        {"tc": MethodOutput(out / "tc", ply=True), "ntc": MethodOutput(out / "ntc")},
    )
    return out, res


def test_both_methods_same_points(both):
    out, res = both
    assert res.status == "complete"
    with np.load(out / "tc" / "maps.npz") as tc, np.load(out / "ntc" / "maps.npz") as ntc:
        assert tc["tracked_points"].shape[0] == N_FRAMES
        np.testing.assert_array_equal(tc["tracked_points"], ntc["tracked_points"])
        assert (tc["target_index"] != ntc["target_index"]).any()
        assert ntc["fmap_cols"].tolist() == [30] * N_FRAMES  # J = I for plain ZoomOut
        assert tc["fmap"].shape[1] == 30
    for m in ("tc", "ntc"):
        df = pd.read_csv(out / m / "frames.csv")
        assert len(df) == N_FRAMES + 2
        sk = df[df.status == "skipped"]
        assert sk["k"].tolist() == [100, 101]
        assert sk["reason"].iloc[0].startswith("empty mask")
        assert sk["reason"].iloc[1].startswith("mapping: frame mesh has 3 vertices")
        s = json.loads((out / m / "summary.json").read_text())
        assert s["status"] == "complete"
        assert s["frames"] == {
            "total": N_FRAMES + 2, "mapped": N_FRAMES, "skipped": 2,
            "skipped_reasons": {"empty mask": 1, "mapping": 1},
            "skipped_examples": {
                "empty mask": f"frame 100: {sk['reason'].iloc[0]}",
                "mapping": f"frame 101: {sk['reason'].iloc[1]}",
            },
            "tracked_points": s["frames"]["tracked_points"],
        }  # fmt: skip
        assert s["timing"]["mapping"]["hz_median"] > 0
        assert set(s["versions"]) >= {"tcmap", "numpy", "python"}
        assert set(s["map_stability"]) >= {"jump_fraction", "unstable_frames"}
    tc = json.loads((out / "tc" / "summary.json").read_text())["map_stability"]
    assert tc["unstable_frames"] == [] and tc["max_frame_jump_fraction"] < 0.05
    df = pd.read_csv(out / "ntc" / "frames.csv")
    assert df.loc[df.status == "mapped", "track_ms"].isna().all()


def test_ntc_result_is_plain_zoomout(seq):
    mapper = TimeConsistentMapper(seq.target, MapperOptions())
    res = mapper.step(seq.frames[0])
    res = mapper.step(seq.frames[1])
    pi, fmap, ms = ntc_result(res, mapper)
    # independently: ZoomOut from the identity at I_initial, J = I (no subsampling below 1000)
    ref = refine(res.basis, res.point_areas, mapper.target.basis.evecs, np.eye(4), 30)
    np.testing.assert_array_equal(pi, ref.pi_src_to_dst)
    assert fmap.shape == (30, 30) and ms > 0
    np.testing.assert_allclose(
        fmap, res.basis.T @ (res.point_areas[:, None] * mapper.target.basis.evecs[pi, :30])
    )


def test_ply_coloured_by_map(both):
    out, _ = both
    ply = sorted((out / "tc" / "ply").glob("frame_*.ply"))
    assert len(ply) == N_FRAMES
    tm = trimesh.load(ply[-1], process=False)
    tgt = trimesh.load(out / "tc" / "ply" / "target.ply", process=False)
    assert tm.visual.vertex_colors.shape[0] == len(tm.vertices)
    assert len(np.unique(tm.visual.vertex_colors[:, :3], axis=0)) > 20
    # every frame colour is one of the target's colours (colour = matched target vertex)
    tcols = {tuple(c) for c in tgt.visual.vertex_colors[:, :3]}
    assert {tuple(c) for c in tm.visual.vertex_colors[:, :3]} <= tcols


def test_interrupt_leaves_loadable_outputs(seq, tmp_path):
    seen = []

    def on_frame(row):
        seen.append(row)
        if len(seen) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_map(
            ListSource([SourceFrame(k, float(k), m) for k, m in enumerate(seq.frames)]),
            TargetChoice(seq.target, tmp_path / "t.ply", "file"),
            {"tc": MethodOutput(tmp_path / "o", mcap=tmp_path / "o" / "r.mcap")},
            on_frame=on_frame,
        )
    with np.load(tmp_path / "o" / "maps.npz") as z:
        assert z["tracked_points"].shape[0] == 3
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["status"] == "interrupted" and s["frames"]["mapped"] == 3
    from mcap.reader import make_reader

    with (tmp_path / "o" / "r.mcap").open("rb") as fh:
        assert make_reader(fh).get_summary().statistics.message_count == 1 + 3 * 3
    assert not [p for p in (tmp_path / "o").iterdir() if p.name.startswith(".")]


def test_failure_is_recorded_and_propagates(seq, tmp_path):
    def broken():
        yield SourceFrame(0, 0.0, seq.frames[0])
        raise RuntimeError("disk on fire")

    class Broken(ListSource):
        def frames(self):
            return broken()

    with pytest.raises(RuntimeError, match="disk on fire"):
        run_map(Broken([]), TargetChoice(seq.target, tmp_path / "t", "file"),
                {"tc": MethodOutput(tmp_path / "o")})  # fmt: skip
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["status"] == "failed: disk on fire"
    with np.load(tmp_path / "o" / "maps.npz") as z:
        assert len(z["stamp"]) == 1


@pytest.mark.parametrize(
    ("prefetch", "producer", "basis_ahead"),
    [(0, "process", True), (2, "thread", True), (2, "process", False)],
)
def test_producers_give_the_same_outputs(both, seq, tmp_path, prefetch, producer, basis_ahead):
    # ``both`` ran with the default producer process (2 frames ahead, bases solved there); now
    # all on one thread, with a producer thread, and with a process that meshes only.
    out, _ = both
    res = run_map(
        ListSource(_frames(seq)),
        TargetChoice(seq.target, tmp_path / "t.ply", "file"),
        {"tc": MethodOutput(tmp_path / "tc")},
        run_options=RunOptions(prefetch=prefetch, producer=producer, basis_ahead=basis_ahead),
    )
    with np.load(out / "tc" / "maps.npz") as a, np.load(tmp_path / "tc" / "maps.npz") as b:
        assert sorted(a.files) == sorted(b.files)
        for name in a.files:
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    one = res.summaries["tc"]["timing"]["throughput"]
    two = json.loads((out / "tc" / "summary.json").read_text())["timing"]["throughput"]
    assert (one["prefetch"], two["prefetch"]) == (prefetch, 2)
    assert one["producer"] == (producer if prefetch else "none") and two["producer"] == "process"
    # Frames finished: every recording frame, mapped or skipped (N_FRAMES + 2).
    assert one["frames"] == two["frames"] == N_FRAMES + 2
    assert one["frames_per_s"] > 0 and two["frames_per_s"] > 0
    stages = res.summaries["tc"]["timing"]["stages"]
    assert all(stages[s]["median_ms"] > 0 for s in ("basis", "track", "map"))


def test_unknown_method(seq, tmp_path):
    with pytest.raises(ValueError, match="methods must be among"):
        run_map(ListSource([]), TargetChoice(seq.target, tmp_path, "file"),
                {"zoomin": MethodOutput(tmp_path)})  # fmt: skip


def test_skip_reasons_are_counted_by_kind():
    from tcmap_cli.io.export import skip_kind

    reasons = [
        "no usable mesh: 12 vertices after dropping depth discontinuities (need 30; 150 masked "
        "pixels with depth)",
        "no usable mesh: 7 vertices after dropping depth discontinuities (need 30; 90 masked "
        "pixels with depth)",
        "no valid depth inside the mask (40 mask pixels, 2 with depth)",
        "mapping: frame mesh has 3 vertices",
        "empty mask: no pixel matched the object colour",
    ]
    assert [skip_kind(r) for r in reasons] == [
        "no usable mesh", "no usable mesh", "no valid depth inside the mask", "mapping",
        "empty mask",
    ]  # fmt: skip


def test_mapper_failure_after_the_basis_breaks_the_chain_safely(seq, tmp_path, monkeypatch):
    """A frame the producer solved a basis for but the mapper skips: later bases are re-solved.

    The producer warm-starts the next basis from the skipped frame; the mapper's previous frame
    is the one before it, so it must not use the producer's bases any more (outputs equal to
    the run without a producer).
    """
    import tcmap_cli.mapping.tc as tc

    real = tc.map_next_frame
    bad = seq.frames[3]

    def flaky(prev, mesh, *args, **kwargs):
        if np.array_equal(mesh.vertices, bad.vertices):  # the process hands over a copy
            raise MappingError("simulated failure after the basis")
        return real(prev, mesh, *args, **kwargs)

    monkeypatch.setattr(tc, "map_next_frame", flaky)
    outs = {}
    for name, opts in {"none": RunOptions(prefetch=0), "process": RunOptions()}.items():
        res = run_map(
            ListSource(_frames(seq)),
            TargetChoice(seq.target, tmp_path / "t.ply", "file"),
            {"tc": MethodOutput(tmp_path / name)},
            run_options=opts,
        )
        assert res.summaries["tc"]["frames"]["skipped_reasons"]
        outs[name] = tmp_path / name / "maps.npz"
    with np.load(outs["none"]) as a, np.load(outs["process"]) as b:
        assert len(a["stamp"]) == N_FRAMES - 1
        for name in a.files:
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_a_rejected_motion_estimate_is_counted_and_reported(seq, tmp_path):
    """The object jumps 4 cm in one frame: the fit is rejected, summary.json and a warning say so."""
    import logging

    from tcmap_cli.pipeline import run as run_module

    frames = []
    for k, mesh in enumerate(seq.frames):
        shift = np.array([0.04, 0.0, 0.0]) if k >= 5 else np.zeros(3)
        frames.append(SourceFrame(k, 10 + k / 30, Mesh(mesh.vertices + shift, mesh.faces)))
    records: list[logging.LogRecord] = []
    handler = logging.Handler(logging.WARNING)
    handler.emit = records.append  # type: ignore[method-assign]
    # An earlier CLI test (-q) may have set the package's level to ERROR.
    run_module.log.addHandler(handler)
    level = run_module.log.level
    run_module.log.setLevel(logging.WARNING)
    try:
        res = run_map(ListSource(frames), TargetChoice(seq.target, tmp_path / "t.ply", "file"),
                      {"tc": MethodOutput(tmp_path / "tc")})  # fmt: skip
    finally:
        run_module.log.removeHandler(handler)
        run_module.log.setLevel(level)
    tracking = res.summaries["tc"]["tracking"]
    assert tracking["fits_rejected"] >= 1 and 5 in tracking["fits_rejected_frames"]
    assert 5 not in tracking["speedup_frames"]  # it stopped again: not a speed-up
    on_disk = json.loads((tmp_path / "tc" / "summary.json").read_text())
    assert on_disk["tracking"] == tracking
    messages = [r.getMessage() for r in records]
    assert any("rejected its motion estimate" in m and "(5" in m for m in messages), messages


def test_a_smooth_sequence_rejects_no_motion_estimate(both):
    _, res = both
    assert res.summaries["tc"]["tracking"] == {
        "fits_rejected": 0,
        "fits_rejected_frames": [],
        "speedup_frames": [],
    }
