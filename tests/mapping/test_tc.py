"""The time-consistent mapper against exact ground truth on synthetic deforming sheets.

Figures (run with ``-s`` to see them) are in units of √(target area).
"""

import numpy as np
import pytest

from tcmap_cli.bench.synthetic import SheetMotion, make_sequence, score_sequence
from tcmap_cli.errors import InputError, MappingError
from tcmap_cli.mapping import (
    MapperOptions,
    TargetModel,
    TimeConsistentMapper,
)
from tcmap_cli.mesh import Mesh
from tests.conftest import make_grid


def run(seq, opts):
    mapper = TimeConsistentMapper(TargetModel.from_mesh(seq.target, opts), opts)
    results, ntc = [], []
    for mesh in seq.frames:
        res = mapper.step(mesh)
        results.append(res)
        ntc.append(mapper.ntc(res))
    return results, ntc


@pytest.fixture(scope="module")
def bend_seq():
    return make_sequence(SheetMotion(kind="bend"), n_frames=30, n_nodes=500, seed=11)


@pytest.fixture(scope="module")
def bend_run(bend_seq):
    return run(bend_seq, MapperOptions())


def test_tc_meets_accuracy_on_bending_sheet(bend_seq, bend_run):
    results, ntc = bend_run
    s = score_sequence(bend_seq, results)
    s_ntc = score_sequence(bend_seq, results, ntc)
    print(
        f"\nTC  map error max {s['map_error'].max():.4f} mean {s['map_error'].mean():.4f}, "
        f"drift after 30 frames {s['drift'][-1]:.4f}, worst jump fraction "
        f"{s['jump_frac'].max():.4f}\nNTC map error mean {s_ntc['map_error'].mean():.4f}, "
        f"worst jump fraction {s_ntc['jump_frac'].max():.4f}"
    )
    assert len(results) == 30
    assert s["map_error"].max() <= 0.05  # every frame
    assert s["drift"][-1] <= 0.05  # median drift after 30 frames
    assert s["jump_frac"].max() <= 0.01  # no frame with > 1 % of points jumping
    # Measured: 0.015–0.02, 0.008, 0 — well inside; NTC is computed on the same points.
    assert np.isfinite(s_ntc["map_error"]).all()


def test_local_search_maps_like_brute_force(bend_seq, bend_run):
    # The default searches the pointwise steps locally; brute force on the same 30 frames.
    results, _ = bend_run
    brute, _ = run(bend_seq, MapperOptions(local_candidates=0))
    s, s_brute = score_sequence(bend_seq, results), score_sequence(bend_seq, brute)
    same = np.mean(
        [np.mean(a.pi_cur_to_tgt == b.pi_cur_to_tgt) for a, b in zip(results, brute, strict=True)]
    )
    print(
        f"\nmap error {s['map_error'].mean():.4f} / brute {s_brute['map_error'].mean():.4f}, "
        f"drift {s['drift'][-1]:.4f} / {s_brute['drift'][-1]:.4f}, same matches {same:.4f}"
    )
    # Near-ties resolve differently in float32 and later frames carry that on: brute force with
    # the extrinsic weights at 3.0001 instead of 3 kept 0.915 of the matches (measured).
    assert same >= 0.85
    assert abs(s["map_error"].mean() - s_brute["map_error"].mean()) <= 0.001
    assert abs(s["drift"][-1] - s_brute["drift"][-1]) <= 0.002


def test_literal_algorithm_drifts_and_smooth_tracking_does_not(bend_seq, bend_run):
    lit, _ = run(bend_seq, MapperOptions.literal())
    s_lit = score_sequence(bend_seq, lit)
    s_def = score_sequence(bend_seq, bend_run[0])
    print(
        f"\nliteral: map error max {s_lit['map_error'].max():.4f}, drift {s_lit['drift'][-1]:.4f},"
        f" worst jumps {s_lit['jump_frac'].max():.4f}; default drift {s_def['drift'][-1]:.4f}"
    )
    # Snapping tracked points to re-sampled vertices is a random walk (docs/mapper.md):
    assert s_lit["drift"][-1] > 2 * s_def["drift"][-1]
    assert s_lit["map_error"].max() <= 0.05  # the literal map itself is still good here


def test_frame_result_contract(bend_seq, bend_run):
    results, ntc = bend_run
    opts = MapperOptions()
    y = bend_seq.target.vertices
    m = results[0].n_tracked
    assert m == bend_seq.frames[0].n_vertices
    for k, res in enumerate(results, start=1):
        assert res.k == k
        assert res.tracked_points.shape == (m, 3)
        assert res.pi_cur_to_tgt.shape == (m,)
        assert res.pi_cur_to_tgt.dtype == np.int64
        assert res.fmap.shape[0] == opts.i_max
        assert 1 <= res.fmap.shape[1] <= opts.target_k
        np.testing.assert_allclose(res.error, res.tracked_points - y[res.pi_cur_to_tgt])
        assert res.error_vector.shape == (3 * m,)
        assert res.error_norm == pytest.approx(np.linalg.norm(res.error_vector))
        assert res.n_retrieved == bend_seq.frames[k - 1].n_vertices
        assert res.point_areas.sum() == pytest.approx(bend_seq.frames[k - 1].area)
        assert set(res.timings_ms) >= {"basis", "track", "map", "total"}
        assert ntc[k - 1].shape == (m,)
    # Tracked points lie on the retrieved surface (sub-vertex tracking).
    np.testing.assert_allclose(results[-1].track_weights.sum(axis=1), 1.0)


@pytest.fixture(scope="module")
def beam_seqs():
    """A thin beam stretched 18 % (paper Fig. 6: the target has the larger area)."""
    motion = SheetMotion(kind="stretch", width=0.4, height=0.08, stretch=0.18)
    return [make_sequence(motion, n_frames=20, seed=seed) for seed in (0, 1, 2)]


def test_slant_rule_is_eq20():
    """J = max{r : λ^N_r ≤ λ^M_I ρ}, clipped to [1, J_max]."""
    from tcmap_cli.mapping import Slant, slant_j

    lam_m = np.array([1.0, 2.0, 4.0, 8.0])
    lam_n = np.array([0.5, 1.0, 1.5, 3.0, 5.0, 9.0])
    sl = Slant(lam_m, lam_n, rho=0.9)
    # I = 1: 0.9 → {0.5} → 1; I = 2: 1.8 → 3; I = 3: 3.6 → 4; I = 4: 7.2 → 5.
    assert [slant_j(sl, i) for i in (1, 2, 3, 4)] == [1, 3, 4, 5]
    assert slant_j(Slant(lam_m, lam_n, rho=0.1), 1) == 1  # clipped below
    assert slant_j(Slant(lam_m, lam_n, rho=10.0), 4) == 6  # clipped above


def test_stretched_beam_with_and_without_slant(beam_seqs):
    """Both stay accurate with the default's extrinsic terms; the slant is never worse here.

    Measured: with the paper's algorithm as printed the
    slant's effect on this beam is inconsistent — the first map flips end to end on some seeds
    with either J rule — so the assertion is on the default mapper.
    """
    for seq in beam_seqs:
        s = {sl: score_sequence(seq, run(seq, MapperOptions(slant=sl))[0]) for sl in (True, False)}
        print(
            f"\nbeam: map error mean slant {s[True]['map_error'].mean():.4f} / J=I "
            f"{s[False]['map_error'].mean():.4f}, max {s[True]['map_error'].max():.4f} / "
            f"{s[False]['map_error'].max():.4f}"
        )
        for sl in (True, False):
            assert s[sl]["map_error"].max() <= 0.05
            assert s[sl]["jump_frac"].max() <= 0.01
        assert s[True]["map_error"].mean() <= s[False]["map_error"].mean() + 0.002


def test_small_or_broken_frames_raise_and_keep_state(bend_seq):
    opts = MapperOptions()
    mapper = TimeConsistentMapper(bend_seq.target, opts)
    first = mapper.step(bend_seq.frames[0])
    tiny = Mesh(*make_grid(4, 4, 0.1, 0.1))
    with pytest.raises(MappingError, match="too few for I_max = 30"):
        mapper.step(tiny)
    assert mapper.last is first
    v, f = make_grid(20, 20, 0.1, 0.1)
    two = Mesh(np.concatenate([v, v + [1.0, 0, 0]]), np.concatenate([f, f + len(v)]))
    with pytest.raises(MappingError, match="2 connected components"):
        mapper.step(two)
    assert mapper.last is first
    assert mapper.step(bend_seq.frames[1]).k == 2


def test_target_too_small():
    with pytest.raises(MappingError, match="too few for I_max"):
        TargetModel.from_mesh(Mesh(*make_grid(5, 5)), MapperOptions())


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"i_initial": 6, "i_update": 5}, "i_initial ≤ i_update"),
        ({"i_max": 4}, "i_update < i_max"),
        ({"i_update": 30}, "i_update < i_max"),
        ({"j_max": 10}, "j_max"),
        ({"step": 0}, "step"),
        ({"align": "x"}, "align"),
        ({"warm": "x"}, "warm"),
        ({"tracking": "x"}, "tracking"),
        ({"extrinsic_fit": "x"}, "extrinsic_fit"),
        ({"extrinsic_weight": -1.0}, "extrinsic and normal weights"),
        ({"track_start": 40}, "track_start"),
        ({"local_candidates": -1}, "local_candidates"),
        ({"hidden_max_move": -0.1}, "hidden_max_move -0.1: must be >= 0"),
        ({"track_hidden_weight": 1.5}, "track_hidden_weight 1.5: must be in"),
        ({"map_hold": -0.2}, "map_hold -0.2"),
        ({"first_refits_open": -1}, "first_refits 2 / -1: must be >= 0"),
    ],
)
def test_bad_options(kwargs, match):
    with pytest.raises(InputError, match=match):
        MapperOptions(**kwargs)


def test_target_with_two_components_keeps_the_largest(caplog):
    v, f = make_grid(20, 14, 0.3, 0.2)
    v2, f2 = make_grid(4, 4, 0.02, 0.02)
    mesh = Mesh(np.concatenate([v, v2 + [1.0, 0, 0]]), np.concatenate([f, f2 + len(v)]))
    with caplog.at_level("WARNING"):
        tgt = TargetModel.from_mesh(mesh, MapperOptions())
    assert tgt.mesh.n_vertices == len(v)
    assert "2 connected components" in caplog.text


def test_a_first_frame_of_another_size_than_the_target_is_refused(bend_seq):
    from tcmap_cli.mapping.tc import check_scale

    mesh = bend_seq.frames[0]
    for factor in (0.2, 1.0, 5.0):  # a closed beam seen from one side is ≈ 2× in √area
        check_scale(mesh, Mesh(bend_seq.target.vertices * factor, bend_seq.target.faces))
    small = Mesh(bend_seq.target.vertices * 0.01, bend_seq.target.faces)  # 100× in √area
    with pytest.raises(MappingError, match=r"the target's size is 1/\d+ of the object's"):
        check_scale(mesh, small)
    # Every caller of the mapper (map, compare, batch, control) gets it on its first frame,
    # before any work, and the mapper stays at its start.
    mm = Mesh(bend_seq.target.vertices * 1000.0, bend_seq.target.faces)
    opts = MapperOptions()
    mapper = TimeConsistentMapper(TargetModel.from_mesh(mm, opts), opts)
    with pytest.raises(MappingError, match=r"size is \d+× the object's .*in millimetres"):
        mapper.step(mesh)
    assert mapper.last is None


def test_where_the_refinements_start():
    # Tracking from I_max // 2 + 1 (three levels fewer than from I_max // 3, accuracy as it
    # was on the bench and stress scenarios), the map from I_max − 7; the control loop keeps
    # the starts its runs were measured with.
    from tcmap_cli.control.mapper import loop_mapper_options

    opts = MapperOptions()
    assert (opts.track_from, opts.map_start) == (16, 23)
    assert MapperOptions(i_max=12).track_from == 7
    assert MapperOptions(i_max=6, i_initial=4).track_from == 4  # never below I_initial
    loop = loop_mapper_options()
    assert (loop.track_from, loop.map_start) == (10, 20)
