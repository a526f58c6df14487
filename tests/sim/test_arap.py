import numpy as np
import pytest

from tcmap_cli.errors import SimulationError
from tcmap_cli.sim import ArapModel, beam, grip_by_point, load_scenario, rigid_transform, sheet


@pytest.fixture(scope="module")
def sheet_model() -> ArapModel:
    m = sheet(0.30, 0.20, spacing=0.011)
    hl = grip_by_point(m, [-0.15, 0, 0], 0.035)
    hr = grip_by_point(m, [0.15, 0, 0], 0.035)
    return ArapModel(m, [hl, hr])


def test_handles_at_rest_keep_the_rest_shape(sheet_model):
    rest = sheet_model.rest.vertices
    out = sheet_model.solve(np.stack([np.eye(4)] * 2))
    assert np.abs(out - rest).max() < 1e-6
    # Warm-started from a perturbed state, ARAP pulls it back towards rest (slowly out of plane:
    # bending is the softest mode, which is why the model needs its predictor).
    rng = np.random.default_rng(0)
    noisy = rest + rng.normal(0, 1e-3, rest.shape)
    start = np.abs(noisy - rest).max()
    for _ in range(5):
        noisy = sheet_model.solve(np.stack([np.eye(4)] * 2), noisy, np.stack([np.eye(4)] * 2))
    assert np.abs(noisy - rest).max() < 0.2 * start
    assert np.abs(noisy - rest)[:, :2].max() < 1e-5  # in-plane noise is gone


@pytest.mark.parametrize("shape", ["sheet", "beam"])
def test_rigid_motion_of_all_handles_gives_a_rigid_motion(shape, sheet_model):
    if shape == "sheet":
        model = sheet_model
    else:
        m = beam()
        model = ArapModel(
            m, [grip_by_point(m, [-0.18, 0, 0.025], 0.04), grip_by_point(m, [0.18, 0, 0.025], 0.04)]
        )
    t = rigid_transform([0.5, -0.6, 0.4], [0.10, -0.05, 0.20], center=[0.02, 0.01, 0.0])
    out = model.solve(np.stack([t, t]))  # one large step from rest (1 rad)
    expected = model.rest.vertices @ t[:3, :3].T + t[:3, 3]
    assert np.abs(out - expected).max() < 1e-6


def _run(model, scenario, frames):
    cur, prev = model.rest.vertices, None
    for k in range(frames):
        t = scenario.transforms(k / (frames - 1))
        if k:
            cur = model.solve(t, cur, prev)
        prev = t
    return cur


def test_bend_keeps_edge_lengths_and_warm_start_converges():
    sc = load_scenario("sheet-bend")
    handles = [g.vertex_ids for g in sc.grippers]
    fast = _run(ArapModel(sc.rest, handles, max_iter=10), sc, 40)
    converged = _run(ArapModel(sc.rest, handles, max_iter=200), sc, 40)
    e = sc.rest.edges
    l0 = np.linalg.norm(sc.rest.vertices[e[:, 0]] - sc.rest.vertices[e[:, 1]], axis=1)
    strain = np.abs(np.linalg.norm(fast[e[:, 0]] - fast[e[:, 1]], axis=1) / l0 - 1)
    # Measured: mean 0.33 %, max 1.5 % at the end of sheet-bend (the apex rises ≈ 11 cm).
    assert strain.mean() < 0.006
    assert strain.max() < 0.03
    assert fast[:, 2].max() - sc.rest.vertices[:, 2].max() > 0.08  # it really bent
    # 10 warm-started iterations per frame end within 0.5 mm of the 200-iteration solution.
    assert np.abs(fast - converged).max() < 5e-4
    # The held vertices follow their grippers exactly.
    t = sc.transforms(1.0)
    for g, h in enumerate(handles):
        np.testing.assert_allclose(
            fast[h], sc.rest.vertices[h] @ t[g, :3, :3].T + t[g, :3, 3], atol=1e-9
        )


def test_predictor_weights_are_a_partition_of_unity(sheet_model):
    w = sheet_model.weights
    assert w.shape == (sheet_model.rest.n_vertices, 2)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-9)
    assert (w >= 0).all()
    np.testing.assert_allclose(w[sheet_model.handles[0], 0], 1.0, atol=1e-6)


def test_bad_handles_and_transforms_are_rejected(sheet_model):
    m = sheet_model.rest
    with pytest.raises(SimulationError, match="overlap"):
        ArapModel(m, [[0, 1, 2], [2, 3, 4]])
    with pytest.raises(SimulationError, match="handle 1: needs"):
        ArapModel(m, [[0, 1, 2], [m.n_vertices, 3, 4]])
    with pytest.raises(SimulationError, match="at least one gripper"):
        ArapModel(m, [])
    with pytest.raises(SimulationError, match="max_iter"):
        ArapModel(m, [[0, 1, 2]], max_iter=0)
    with pytest.raises(SimulationError, match=r"expected 2 gripper transforms"):
        sheet_model.solve(np.eye(4)[None])
    scaled = np.stack([np.diag([2.0, 1, 1, 1])] * 2)
    with pytest.raises(SimulationError, match="rigid motions"):
        sheet_model.solve(scaled)
    with pytest.raises(SimulationError, match="previous state"):
        sheet_model.solve(np.stack([np.eye(4)] * 2), np.zeros((3, 3)))
