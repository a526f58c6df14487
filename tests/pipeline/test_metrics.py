"""Comparison metrics: jumps, total variation, rates."""

import numpy as np
import pytest

from tcmap_cli.pipeline.metrics import jump_mask, method_metrics, rate_stats, total_variation


def test_jump_mask_threshold():
    y = np.array([[0.0, 0, 0], [0.05, 0, 0], [0.5, 0, 0]])
    pi = np.array([[0, 0], [1, 2], [1, 0]])
    jm = jump_mask(y, pi, scale=1.0)  # threshold 0.1 m
    assert jm.tolist() == [[False, True], [False, True]]
    assert jump_mask(y, pi[:1], 1.0).shape == (0, 2)


def test_total_variation_and_rates():
    assert total_variation(np.array([1.0, 3.0, 2.0])) == pytest.approx(3.0)
    assert total_variation(np.array([1.0])) == 0.0
    r = rate_stats(np.array([10.0, 20.0, 40.0, np.nan]))
    assert r["hz_median"] == pytest.approx(50.0)
    assert r["ms_median"] == pytest.approx(20.0)
    assert rate_stats(np.array([]))["hz_median"] is None


def test_method_metrics_block():
    y = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    pi = np.array([[0, 0], [0, 1], [0, 1]])
    m = method_metrics(y, pi, np.array([1.0, 2.0, 2.0]), np.array([10.0, 10.0, 10.0]), 1.0)
    assert m["map_jumps"] == 1
    assert m["map_jump_fraction"] == pytest.approx(0.25)
    assert m["frames_with_jumps"] == 1
    assert m["error_norm_total_variation_m"] == pytest.approx(1.0)
    assert m["hz_median"] == pytest.approx(100.0)


def test_jump_mask_in_blocks_equals_the_direct_formula():
    rng = np.random.default_rng(0)
    y = rng.normal(size=(50, 3))
    pi = rng.integers(0, 50, (1300, 40))  # K crosses two block boundaries
    direct = np.linalg.norm(y[pi[1:]] - y[pi[:-1]], axis=2) > 0.1 * 1.5
    np.testing.assert_array_equal(jump_mask(y, pi, 1.5), direct)
