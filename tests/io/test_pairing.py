"""StampPairer: nearest stamp within tolerance, bounded buffers, drop counts."""

from __future__ import annotations

import numpy as np

from tcmap_cli.io.pairing import PairingStats, StampPairer

MS = 1_000_000


def _run(color, depth, tol_ms, max_pending=32):
    """Interleave the two streams by stamp and pair them."""
    stats = PairingStats()
    p = StampPairer(tol_ms * MS, stats, max_pending=max_pending)
    events = sorted([(t, 0, t) for t in color] + [(t, 1, t) for t in depth])
    out = []
    for t, kind, _ in events:
        add = p.add_color if kind == 0 else p.add_depth
        out += [(c, d) for c, _, d, _ in add(t * MS, t)]
    out += [(c, d) for c, _, d, _ in p.finish()]
    return [(c // MS, d // MS) for c, d in out], stats


def test_identical_stamps_pair_one_to_one():
    pairs, stats = _run(range(0, 300, 33), range(0, 300, 33), 5)
    assert pairs == [(t, t) for t in range(0, 300, 33)]
    assert stats.dropped_color == stats.dropped_depth == 0


def test_nearest_within_tolerance_and_drops():
    color = [0, 33, 66, 100, 133]
    depth = [2, 30, 40, 101, 180]  # 30 is nearer to 33 than 40; 180 has no partner
    pairs, stats = _run(color, depth, 8)
    assert pairs == [(0, 2), (33, 30), (100, 101)]
    assert stats.dropped_color == 2  # 66, 133
    assert stats.dropped_depth == 2  # 40, 180
    assert stats.pairs == 3


def test_buffers_stay_bounded_when_one_stream_is_silent():
    stats = PairingStats()
    p = StampPairer(5 * MS, stats, max_pending=8)
    for t in range(1000):
        assert list(p.add_color(t * 33 * MS, None)) == []
    assert len(p._color) <= 8
    assert list(p.finish()) == []
    assert stats.dropped_color == 1000


def test_random_jitter_pairs_every_frame():
    rng = np.random.default_rng(1)
    base = np.arange(0, 3000, 33)
    depth = base + rng.integers(-6, 7, size=len(base))
    pairs, stats = _run(list(base), list(depth), 10)
    assert [c for c, _ in pairs] == list(base)
    assert stats.dropped_color == stats.dropped_depth == 0
