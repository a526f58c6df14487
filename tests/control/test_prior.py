"""The rigid-motion prior of L̂ (control.prior), on exact synthetic data."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tcmap_cli.control.law import GripperBuffer, estimate_interaction, exploratory_actions
from tcmap_cli.control.prior import (
    KERNEL_LENGTHS,
    Grasp,
    fit_point_weights,
    kernel_weights,
    object_size,
    rigid_interaction,
    rigid_prior,
)
from tcmap_cli.errors import ControlError

UNIT = np.array([3e-3, 3e-3, 3e-3, 0.0175, 0.0175, 0.0175])  # the sample's exploration step


def an_object(seed=0, m=50):
    """Points (m, 3) of a 20 cm object, a grasp at one end with turned axes (camera frame)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform([-0.1, -0.05, 0.5], [0.1, 0.05, 0.52], (m, 3))
    axes = Rotation.from_rotvec(rng.standard_normal(3)).as_matrix()
    return x, Grasp(np.array([-0.1, 0.0, 0.51]), axes)


def filled(lmat, actions):
    buf = GripperBuffer.empty(len(actions), lmat.shape[0] // 3)
    for a in actions:
        buf = buf.push(a, lmat @ a)
    return buf


def test_rigid_interaction_is_the_first_order_rigid_motion():
    x, grasp = an_object()
    u = np.r_[1e-4, -2e-4, 3e-4, 1e-4, 2e-4, -1e-4]  # small: first order holds to ~1e-8 m
    t, r = grasp.axes @ u[:3], grasp.axes @ u[3:]  # the action in camera axes
    moved = Rotation.from_rotvec(r).apply(x - grasp.point) + grasp.point + t
    np.testing.assert_allclose(rigid_interaction(x, grasp) @ u, (moved - x).ravel(), atol=1e-7)


def test_kernel_and_size():
    x, grasp = an_object()
    w = kernel_weights(x, grasp, 0.05)
    d = np.linalg.norm(x - grasp.point, axis=1)
    np.testing.assert_allclose(w, np.exp(-((d / 0.05) ** 2)))
    assert object_size(np.array([[1.0, 0, 0], [-1.0, 0, 0]])) == pytest.approx(1.0)
    with pytest.raises(ControlError, match="kernel length"):
        kernel_weights(x, grasp, 0.0)


def test_no_prior_weight_is_eq_24():
    x, grasp = an_object()
    rng = np.random.default_rng(1)
    buf = filled(rng.standard_normal((150, 6)), rng.standard_normal((10, 6)) * UNIT)
    prior = rigid_interaction(x, grasp)
    plain = estimate_interaction(buf, 1e-9)
    np.testing.assert_array_equal(
        estimate_interaction(buf, 1e-9, prior=prior, prior_weight=0.0, unit=UNIT), plain
    )
    tiny = estimate_interaction(buf, 1e-9, prior=prior, prior_weight=1e-9, unit=UNIT)
    np.testing.assert_allclose(tiny, plain, rtol=1e-6, atol=1e-9)


def test_a_strong_prior_is_the_prior_alone():
    x, grasp = an_object()
    rng = np.random.default_rng(2)
    buf = filled(rng.standard_normal((150, 6)), rng.standard_normal((10, 6)) * UNIT)
    prior = rigid_interaction(x, grasp)
    strong = estimate_interaction(buf, 1e-9, prior=prior, prior_weight=1e9, unit=UNIT)
    np.testing.assert_allclose(strong, prior, atol=1e-6)


def test_an_exact_prior_recovers_l_where_the_buffer_did_not_excite():
    # a rigidly held object whose buffer only ever moved along three action directions: eq. 24
    # knows L̂ there only (zero along the others), the exact prior everywhere, at any weight
    x, grasp = an_object()
    lmat = rigid_interaction(x, grasp) * np.repeat(kernel_weights(x, grasp, 0.08), 3)[:, None]
    rng = np.random.default_rng(3)
    actions = (rng.standard_normal((10, 3)) @ rng.standard_normal((3, 6))) * UNIT  # rank 3
    buf = filled(lmat, actions)
    prior = rigid_prior("kernel", x, grasp, kernel=0.08 / 0.5, size=0.5, buffer=buf)
    np.testing.assert_allclose(prior, lmat, atol=1e-12)
    plain = estimate_interaction(buf, 1e-9)
    assert np.linalg.norm(plain - lmat) > 0.3 * np.linalg.norm(lmat)
    for weight in (0.01, 1.0, 100.0):
        lhat = estimate_interaction(buf, 1e-12, prior=prior, prior_weight=weight, unit=UNIT)
        # (γ still pulls towards zero, by γ / (κ unit²) ≤ 1e-5 of L here)
        np.testing.assert_allclose(lhat, lmat, atol=1e-4 * np.abs(lmat).max())


def test_the_buffer_corrects_a_wrong_prior_along_what_it_excited():
    x, grasp = an_object()
    rng = np.random.default_rng(4)
    lmat = rng.standard_normal((150, 6))
    buf = filled(lmat, exploratory_actions(10, 3e-3, 0.0175, seed=4))  # full rank
    prior = rigid_interaction(x, grasp)
    lhat = estimate_interaction(buf, 1e-12, prior=prior, prior_weight=1e-3, unit=UNIT)
    np.testing.assert_allclose(lhat, lmat, rtol=0, atol=2e-3 * np.abs(lmat).max())


def test_point_weights_fitted_to_the_buffer():
    x, grasp = an_object()
    truth = np.random.default_rng(5).uniform(0, 1, len(x))
    rigid = rigid_interaction(x, grasp)
    buf = filled(rigid * np.repeat(truth, 3)[:, None], exploratory_actions(8, 3e-3, 0.0175))
    np.testing.assert_allclose(fit_point_weights(buf, rigid, np.ones(8)), truth, atol=1e-10)
    prior = rigid_prior("points", x, grasp, kernel=0.5, size=0.1, buffer=buf)
    np.testing.assert_allclose(prior, rigid * np.repeat(truth, 3)[:, None], atol=1e-10)
    # negative or overshooting weights are clipped to [0, 1]
    buf = filled(-2 * rigid, exploratory_actions(8, 3e-3, 0.0175))
    assert (fit_point_weights(buf, rigid, np.ones(8)) == 0).all()


def test_fitted_kernel_length_is_the_one_that_explains_the_buffer():
    x, grasp = an_object()
    size = object_size(x)
    rigid = rigid_interaction(x, grasp)
    for length in KERNEL_LENGTHS[1:4]:
        lmat = rigid * np.repeat(kernel_weights(x, grasp, length * size), 3)[:, None]
        buf = filled(lmat, exploratory_actions(8, 3e-3, 0.0175, seed=1))
        got = rigid_prior("fit_kernel", x, grasp, kernel=0.5, size=size, buffer=buf)
        np.testing.assert_allclose(got, lmat, atol=1e-12)


def test_bad_prior_inputs():
    x, grasp = an_object()
    buf = GripperBuffer.empty(6, len(x))
    with pytest.raises(ControlError, match="unknown prior"):
        rigid_prior("none", x, grasp, kernel=0.5, size=0.1, buffer=buf)
    with pytest.raises(ControlError, match="a prior needs"):
        estimate_interaction(buf, 1e-9, prior=np.zeros((3, 6)), prior_weight=1.0, unit=UNIT)
    with pytest.raises(ControlError, match="weight must be"):
        estimate_interaction(buf, 1e-9, prior=None, prior_weight=-1.0)
    with pytest.raises(ControlError, match="a grasp needs"):
        Grasp(np.zeros(2), np.eye(3))
