import itertools

import numpy as np
import pytest

from tcmap_cli.control.law import (
    GripperBuffer,
    StopReason,
    adapt_gain,
    broyden_update,
    control_action,
    dither_action,
    estimate_interaction,
    excited_directions,
    exploratory_actions,
    held_best_index,
    limit_step,
    stop_reason,
)
from tcmap_cli.errors import ControlError

M = 40


def linear_system(seed=0, m=M):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((3 * m, 6)) * np.array([1.0, 1.0, 1.0, 0.05, 0.05, 0.05])


def test_exploration_is_full_rank_and_small():
    u = exploratory_actions(8, 0.002, np.radians(0.5), seed=3)
    assert u.shape == (8, 6)
    assert np.linalg.matrix_rank(u.T) == 6
    t = np.linalg.norm(u[:, :3], axis=1)
    assert np.sqrt(np.mean(t**2)) == pytest.approx(0.002)
    assert np.sqrt(np.mean(np.linalg.norm(u[:, 3:], axis=1) ** 2)) == pytest.approx(np.radians(0.5))
    with pytest.raises(ControlError, match="at least 6"):
        exploratory_actions(5, 0.002, 0.01)


def test_buffer_is_newest_first_and_bounded():
    buf = GripperBuffer.empty(6, 2)
    for i in range(8):
        buf = buf.push(np.full(6, i), np.full(6, 10 + i))
    assert buf.full and buf.filled == 6
    assert buf.actions[0].tolist() == [7, 6, 5, 4, 3, 2]
    assert buf.deltas[0, 0] == 17
    with pytest.raises(ControlError, match="push needs"):
        buf.push(np.zeros(5), np.zeros(6))
    with pytest.raises(ControlError, match=r"B >= 6"):
        GripperBuffer(np.zeros((6, 5)), np.zeros((6, 5)))


def test_interaction_estimate_is_exact_on_a_linear_system():
    L = linear_system()
    u = exploratory_actions(6, 0.002, 0.01, seed=1)
    buf = GripperBuffer.empty(6, M)
    for a in u:
        buf = buf.push(a, L @ a)
    L_hat = estimate_interaction(buf, gamma=1e-12)
    np.testing.assert_allclose(L_hat, L, rtol=1e-5, atol=1e-8)
    # rank-deficient exploration (no rotation): +γ keeps it finite, no rotation commanded
    u2 = exploratory_actions(6, 0.002, 0.0, seed=1)
    buf2 = GripperBuffer.empty(6, M)
    for a in u2:
        buf2 = buf2.push(a, L @ a)
    L2 = estimate_interaction(buf2, gamma=1e-9)
    assert np.isfinite(L2).all()
    a = control_action(L2, L @ np.array([0.001, 0, 0, 0, 0, 0]), alpha=0.5)
    np.testing.assert_allclose(a[3:], 0.0, atol=1e-12)
    with pytest.raises(ControlError, match="must be > 0"):
        estimate_interaction(buf, gamma=0.0)
    with pytest.raises(ControlError, match="error has 3 values"):
        control_action(L_hat, np.zeros(3), 0.3)


@pytest.mark.parametrize("alpha", [0.2, 0.5])
def test_error_decays_geometrically_as_eq26(alpha):
    """x_{k+1} = x_k + L u_k with u_k = −α L̂⁺ e_k: ‖e_{k+1}‖ = (1 − α) ‖e_k‖ (eq. 26)."""
    L = linear_system(seed=2)
    rng = np.random.default_rng(5)
    x = rng.standard_normal(3 * M) * 0.01
    y = x + L @ np.array([0.02, -0.01, 0.015, 0.1, -0.05, 0.08])  # reachable target
    buf = GripperBuffer.empty(6, M)
    for a in exploratory_actions(6, 0.002, 0.01, seed=0):
        dx = L @ a
        x = x + dx
        buf = buf.push(a, dx)
    norms = [np.linalg.norm(x - y)]
    for _ in range(20):
        gamma = 1e-12
        dirs = excited_directions(buf, gamma)
        u = control_action(estimate_interaction(buf, gamma), x - y, alpha, dirs)
        dx = L @ u
        x = x + dx
        buf = buf.push(u, dx)
        norms.append(np.linalg.norm(x - y))
    ratios = np.array(norms[1:]) / np.array(norms[:-1])
    # exact while the actions are large against γ; once |u|² approaches γ the Tikhonov
    # shrinkage of L̂ makes each step up to (1 + 1/kappa) = 1.1× larger
    np.testing.assert_allclose(ratios[:10], 1 - alpha, rtol=1e-6)
    np.testing.assert_allclose(ratios, 1 - alpha, rtol=0.02)
    assert norms[-1] / norms[0] < (1 - alpha) ** 20 * 1.05


def test_two_grippers_in_turn_converge_on_reachable_target():
    L = [linear_system(seed=s, m=30) for s in (7, 8)]
    x = np.zeros(90)
    y = L[0] @ np.array([0.01, 0, 0, 0, 0.02, 0]) + L[1] @ np.array([0, 0.01, 0.005, 0, 0, 0.03])
    bufs = [GripperBuffer.empty(6, 30), GripperBuffer.empty(6, 30)]
    for g in (0, 1):
        for a in exploratory_actions(6, 0.002, 0.01, seed=g):
            dx = L[g] @ a
            x += dx
            bufs[g] = bufs[g].push(a, dx)
    e0 = np.linalg.norm(x - y)
    for k in range(60):
        g = k % 2
        dirs = excited_directions(bufs[g], 1e-12)
        u = control_action(estimate_interaction(bufs[g], 1e-12), x - y, 0.5, dirs)
        dx = L[g] @ u
        x += dx
        bufs[g] = bufs[g].push(u, dx)
    assert np.linalg.norm(x - y) < 0.05 * e0


def test_stop_reasons():
    kw = {"max_iterations": 10, "divergence_iterations": 3}
    assert stop_reason([1.0, 0.9], **kw) is None
    assert stop_reason([1.0, 0.01], stop_error=0.05, **kw) is StopReason.CONVERGED
    assert stop_reason([1.0, 0.04], stop_ratio=0.05, **kw) is StopReason.CONVERGED
    assert stop_reason([1.0] + [0.9] * 10, **kw) is StopReason.MAX_ITERATIONS


def test_diverged_only_well_above_the_best_and_sustained():
    kw = {"max_iterations": 100, "divergence_iterations": 3, "divergence_ratio": 0.2}
    # rising 3 times in a row, but within 20 % of the best: a noisy plateau, not a divergence
    assert stop_reason([1.0, 0.5, 0.55, 0.58, 0.59], **kw) is None
    # 3 in a row above 1.2 × the best held (0.5 for 3 iterations)
    assert stop_reason([1.0, 0.5, 0.5, 0.5, 0.61, 0.7, 0.65], **kw) is StopReason.DIVERGED
    # one lucky low reading (0.4) does not set the best: 0.5 is the level held
    assert stop_reason([1.0, 0.5, 0.5, 0.4, 0.5, 0.58, 0.59, 0.55], **kw) is None
    assert stop_reason([1.0, 0.5, 0.5, 0.4, 0.5, 0.61, 0.7, 0.65], **kw) is StopReason.DIVERGED
    # not sustained: one of the last 3 is back near the best
    assert stop_reason([1.0, 0.5, 0.61, 0.55, 0.65], **kw) is None
    # an initial transient above norms[0] (e.g. after exploration) is measured the same way
    assert stop_reason([1.0, 1.3, 1.4, 1.5], **kw) is StopReason.DIVERGED
    assert stop_reason([1.0, 1.1, 1.15, 1.19], **kw) is None


def test_plateau_is_no_progress_over_a_window():
    kw = {"max_iterations": 100, "plateau_iterations": 4, "plateau_improvement": 0.02}
    # still improving by more than 2 % of the best within the window
    assert stop_reason([1.0, 0.5, 0.5, 0.5, 0.5, 0.48], **kw) is None
    # best of the last 4 (0.495) is not 2 % below the best before (0.5)
    assert stop_reason([1.0, 0.5, 0.52, 0.495, 0.51, 0.5], **kw) is StopReason.PLATEAU
    assert (
        stop_reason([1.0, 0.5, 0.52, 0.495, 0.51, 0.5], **{**kw, "plateau_iterations": 0}) is None
    )
    # convergence wins over a plateau
    assert (
        stop_reason([1.0, 0.5, 0.5, 0.5, 0.5, 0.49], stop_ratio=0.5, **kw) is StopReason.CONVERGED
    )


def test_plain_pseudo_inverse_inflates_actions_on_a_collinear_buffer():
    """Why excited_directions exists: the paper's plain L̂⁺ spikes, the restricted one does not."""
    L = linear_system(seed=2)
    x0 = np.random.default_rng(5).standard_normal(3 * M) * 0.01
    y = x0 + L @ np.array([0.02, -0.01, 0.015, 0.1, -0.05, 0.08])

    def worst_ratio(restricted):
        x = x0.copy()
        buf = GripperBuffer.empty(6, M)
        for a in exploratory_actions(6, 0.002, 0.01, seed=0):
            x = x + L @ a
            buf = buf.push(a, L @ a)
        worst = 0.0
        for _ in range(30):
            L_hat = estimate_interaction(buf, 1e-9)
            dirs = excited_directions(buf, 1e-9) if restricted else None
            u = control_action(L_hat, x - y, 0.3, dirs)
            before = np.linalg.norm(x - y)
            x = x + L @ u
            buf = buf.push(u, L @ u)
            worst = max(worst, np.linalg.norm(x - y) / before)
        return worst

    assert worst_ratio(restricted=False) > 5.0  # ‖e‖ jumps several-fold at some iteration
    assert worst_ratio(restricted=True) <= 1.0 + 1e-9


def test_dither_has_the_given_sizes_and_random_axes():
    rng = np.random.default_rng(0)
    d = np.array([dither_action(rng, 0.0015, 0.01) for _ in range(200)])
    assert np.allclose(np.linalg.norm(d[:, :3], axis=1), 0.0015)
    assert np.allclose(np.linalg.norm(d[:, 3:], axis=1), 0.01)
    # isotropic: every axis gets a share, and 6 of them span every action direction
    unit = d / np.r_[[0.0015] * 3, [0.01] * 3]
    assert np.abs(unit.mean(axis=0)).max() < 0.15  # 200 random axes: ≈ 0.04 per component
    assert np.linalg.matrix_rank(d[:6]) == 6


def test_adapt_gain_climbs_while_the_error_falls_and_sinks_on_a_noisy_floor():
    assert adapt_gain(0.5, 1.0, 0.9, 0.1) == pytest.approx(0.6)
    assert adapt_gain(0.95, 1.0, 0.9, 0.1) == 1.0  # never above α as given
    assert adapt_gain(0.5, 1.0, 1.1, 0.1) == pytest.approx(0.3)
    assert adapt_gain(0.12, 1.0, 1.1, 0.1) == 0.1  # never below the floor
    # on a noisy floor (rises as often as falls) the scale sinks to the floor: 1.2 · 0.6 < 1
    rng = np.random.default_rng(0)
    scale, norms = 1.0, 1.0 + 0.01 * rng.standard_normal(200)
    for a, b in itertools.pairwise(norms):
        scale = adapt_gain(scale, a, b, 0.1)
    assert scale < 0.2


def test_damping_limits_the_action_along_a_weak_response_not_the_fixed_point():
    """A response 50× weaker than the strongest: undamped, e's noise along it is amplified."""
    rng = np.random.default_rng(1)
    unit = np.array([0.003] * 3 + [np.radians(1.0)] * 3)
    q, _ = np.linalg.qr(rng.standard_normal((3 * M, 6)))
    v, _ = np.linalg.qr(rng.standard_normal((6, 6)))
    sv = np.array([100, 60, 40, 30, 20, 2]) * 1e-3  # m of response per exploration-size action
    L = q @ np.diag(sv) @ v.T @ np.diag(1 / unit)
    e = q @ np.full(6, 0.01)  # the same error along every response
    along = [v.T @ (control_action(L, e, 1.0, unit=unit, damping=d) / unit) for d in (0, 0.1)]
    np.testing.assert_allclose(np.abs(along[0]), 0.01 / sv)  # 5 exploration steps on the weak one
    assert abs(along[1][-1]) < 0.2 and abs(along[1][0]) == pytest.approx(0.1, rel=0.02)
    # the same fixed point: the damped law still drives e to zero, slowly along the weak
    # response (0.5 · 2² / (2² + 10²) of it per iteration)
    x = e.copy()
    for _ in range(1000):
        x += L @ control_action(L, x, 0.5, unit=unit, damping=0.1)
    assert np.linalg.norm(x) < 1e-6 * np.linalg.norm(e)


def test_forgetting_weighs_the_newest_actions_and_is_exact_on_a_linear_system():
    L_old, L_new = linear_system(0), linear_system(1)
    u = exploratory_actions(10, 0.002, 0.01, seed=2)
    buf = GripperBuffer.empty(10, M)
    for a in u:
        buf = buf.push(a, L_new @ a)
    for lam in (1.0, 0.8, 0.3):  # any weights: exact on a linear system
        np.testing.assert_allclose(
            estimate_interaction(buf, 1e-15, lam), L_new, rtol=1e-4, atol=1e-7
        )
        assert excited_directions(buf, 1e-15, forgetting=lam).shape == (6, 6)
    # the Jacobian changed: the 4 oldest columns saw L_old, the 6 newest L_new
    buf = GripperBuffer.empty(10, M)
    for i, a in enumerate(u):
        buf = buf.push(a, (L_old if i < 4 else L_new) @ a)
    err = [np.linalg.norm(estimate_interaction(buf, 1e-12, lam) - L_new) for lam in (1, 0.8, 0.3)]
    assert err[0] > err[1] > err[2] > 0
    with pytest.raises(ControlError, match=r"forgetting factor must be in \(0, 1\]"):
        estimate_interaction(buf, 1e-9, 1.5)


def test_limit_step_keeps_the_direction_and_caps_the_larger_part():
    unit = np.array([0.003] * 3 + [np.radians(1.0)] * 3)
    u = np.r_[0.006, 0.0, 0.0, 0.0, np.radians(0.5), 0.0]  # 2 steps of translation, 0.5 turn
    np.testing.assert_allclose(limit_step(u, unit, 4.0), u)  # below the cap: unchanged
    np.testing.assert_allclose(limit_step(u, unit, 1.0), u / 2)  # translation 1 step
    u2 = np.r_[0.0, 0.0, 0.0, 0.0, 0.0, np.radians(3.0)]
    np.testing.assert_allclose(limit_step(u2, unit, 0.5), u2 / 6)
    np.testing.assert_array_equal(limit_step(np.zeros(6), unit, 1.0), np.zeros(6))
    with pytest.raises(ControlError, match="step cap must be > 0"):
        limit_step(u, unit, 0.0)


UNIT = np.array([0.003] * 3 + [np.radians(1.0)] * 3)


def test_broyden_update_holds_the_secant_and_converges_on_a_linear_system():
    L = linear_system()
    rng = np.random.default_rng(4)
    lhat = np.zeros_like(L)
    a = rng.standard_normal(6) * UNIT
    one = broyden_update(lhat, a, L @ a, UNIT)
    np.testing.assert_allclose(one @ a, L @ a, atol=1e-12)  # β = 1: the secant exactly
    b = np.r_[rng.standard_normal(3) * UNIT[:3], 0, 0, 0]
    b -= a * (a / UNIT**2 @ b) / (a / UNIT**2 @ a)  # W-orthogonal to a: L̂ b unchanged
    np.testing.assert_allclose(one @ b, lhat @ b, atol=1e-12)
    half = broyden_update(lhat, a, L @ a, UNIT, gain=0.5)
    np.testing.assert_allclose(half @ a, 0.5 * (L @ a), atol=1e-12)
    errors = []
    for gain in (1.0, 0.5):
        lhat = np.zeros_like(L)
        for _ in range(300):  # noise-free Δx = L u, random actions of one exploration step
            u = rng.standard_normal(6) * UNIT
            lhat = broyden_update(lhat, u, L @ u, UNIT, gain)
        errors.append(np.linalg.norm((lhat - L) * UNIT) / np.linalg.norm(L * UNIT))
    assert max(errors) < 1e-6
    # a zero action changes nothing, nor does one below min_size (in exploration steps)
    np.testing.assert_allclose(broyden_update(L, np.zeros(6), np.ones(3 * M), UNIT), L)
    small = 0.5 * UNIT * np.r_[1, 0, 0, 0, 0, 0]  # half a step
    np.testing.assert_allclose(broyden_update(L, small, np.ones(3 * M), UNIT, min_size=0.6), L)
    assert not np.allclose(broyden_update(L, small, np.ones(3 * M), UNIT, min_size=0.4), L)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((np.zeros((3 * M, 5)), np.zeros(6), np.zeros(3 * M), UNIT), r"needs L̂ \(3M, 6\)"),
        ((np.zeros((3 * M, 6)), np.zeros(5), np.zeros(3 * M), UNIT), r"u \(6,\)"),
        ((np.zeros((3 * M, 6)), np.zeros(6), np.zeros(3 * M + 1), UNIT), r"Δx \(3M,\)"),
        ((np.zeros((3 * M, 6)), np.zeros(6), np.zeros(3 * M), np.zeros(6)), "units > 0"),
        ((np.zeros((3 * M, 6)), np.full(6, np.nan), np.zeros(3 * M), UNIT), "NaN or infinite"),
    ],
)
def test_broyden_update_refuses_bad_input(args, match):
    with pytest.raises(ControlError, match=match):
        broyden_update(*args)


def test_broyden_update_refuses_a_gain_outside_0_1():
    with pytest.raises(ControlError, match=r"Broyden gain must be in \(0, 1\]"):
        broyden_update(np.zeros((3 * M, 6)), np.ones(6), np.zeros(3 * M), UNIT, gain=1.5)


@pytest.mark.parametrize(
    ("norms", "best"),
    [
        ([3.0, 2.0, 2.5, 2.2, 2.4, 5.0], 1),  # the window 2.0 2.5 2.2 holds 2.5, the lowest
        ([3.0, 1.0, 4.0, 2.0, 2.1, 2.2], 3),  # the lone 1.0 is not held
        ([1.0, 2.0, 3.0, 4.0], 0),  # rising from the start: the first
        ([2.0, 1.0], 1),  # fewer than three: the minimum
    ],
)
def test_held_best_index(norms, best):
    assert held_best_index(norms) == best


def test_held_best_index_needs_values():
    with pytest.raises(ControlError, match=r"no \|\|e\|\| values to pick the best from"):
        held_best_index([])
