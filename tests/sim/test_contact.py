"""The table stops the ARAP object: frictionless contact (tcmap_cli.sim.contact)."""

import numpy as np
import pytest

from tcmap_cli.sim import TABLE_CLEARANCE, ArapModel, deform_along, load_scenario, parse_scenario
from tcmap_cli.sim.contact import TableContact, _rhs_kernel

# A 30 × 20 cm sheet held at its left edge: raised 4 cm, then tilted 30° down and pushed 5 cm
# to the right, so that without the table its right end would end 10 cm below it.
PUSH = {
    "shape": {"type": "sheet", "width": 0.3, "height": 0.2, "spacing": 0.011},
    "frames": 30,
    "grippers": [
        {
            "name": "left",
            "point": [-0.15, 0.0, 0.0],
            "radius": 0.03,
            "waypoints": [
                {"t": 0.3, "translate": [0.0, 0.0, 0.04]},
                {"t": 1.0, "translate": [0.05, 0.0, 0.04], "rotate_deg": [0, 30, 0]},
            ],
        }
    ],
}


def _follow(model, scenario):
    cur, prev = scenario.rest.vertices, None
    for k in range(scenario.frames):
        t = scenario.transforms(k / (scenario.frames - 1))
        if k:
            cur = model.solve(t, cur, prev)
        prev = t
    return cur


def _strain(scenario, v):
    e = scenario.rest.edges
    r = scenario.rest.vertices
    l0 = np.linalg.norm(r[e[:, 0]] - r[e[:, 1]], axis=1)
    return np.abs(np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1) / l0 - 1)


def test_a_sheet_pushed_into_the_table_lies_on_it():
    sc = parse_scenario(PUSH)
    assert sc.floor == pytest.approx(TABLE_CLEARANCE)  # the default lift: it rests on the table
    frames = [v for _, v in deform_along(sc)]
    for v in frames:
        assert v[:, 2].min() >= sc.floor - 1e-9
    last, rest = frames[-1], sc.rest.vertices
    # The far part lies on the table (measured: every vertex with rest x > 5 cm at z = floor
    # to 1 µm, 35 % of the sheet), and the sheet is not stretched (max edge strain 0.1 %).
    far = rest[:, 0] > 0.05
    assert np.abs(last[far, 2] - sc.floor).max() < 1e-5
    assert np.mean(np.abs(last[:, 2] - sc.floor) < 1e-6) > 0.3
    assert _strain(sc, last).max() < 0.01
    # The held edge followed its gripper exactly; the rest slid along the table (no friction).
    h = sc.grippers[0].vertex_ids
    t = sc.transforms(1.0)[0]
    np.testing.assert_allclose(last[h], rest[h] @ t[:3, :3].T + t[:3, 3], atol=1e-12)
    # Without the table the same motion sinks the sheet 10 cm through it.
    free = ArapModel(sc.rest, [g.vertex_ids for g in sc.grippers])
    assert _follow(free, sc)[:, 2].min() < -0.09


def test_a_path_clear_of_the_table_is_unchanged():
    sc = load_scenario("sheet-bend")
    handles = [g.vertex_ids for g in sc.grippers]
    with_table = [v for _, v in deform_along(sc)]
    without = ArapModel(sc.rest, handles)
    cur, prev = sc.rest.vertices, None
    for k, v in enumerate(with_table):
        t = sc.transforms(k / (sc.frames - 1))
        if k:
            cur = without.solve(t, cur, prev)
        prev = t
        assert np.array_equal(v, cur)


def test_the_contact_solver_minimises_the_same_energy_as_libigl():
    # Far above the object (floor 1 m below), the contact iterations leave libigl's converged
    # solution where it is, and find it again from a perturbed start.
    sc = load_scenario("sheet-bend")
    handles = [g.vertex_ids for g in sc.grippers]
    converged = _follow(ArapModel(sc.rest, handles, max_iter=300), sc)
    held = ArapModel(sc.rest, handles).handle_positions(sc.transforms(1.0))
    contact = TableContact(sc.rest, np.concatenate(handles), -1.0, 300)
    assert np.abs(contact.solve(converged, held) - converged).max() < 1e-6
    noisy = converged + np.random.default_rng(0).normal(0, 1e-3, converged.shape)
    assert np.abs(contact.solve(noisy, held) - converged).max() < 1e-5


def test_local_step_rotations_match_the_svd_fit():
    # For a rigidly moved mesh every vertex's fitted rotation is the motion's, so the global
    # step's right-hand side is L x (the mesh is a fixed point), also for a 180° turn.
    sc = load_scenario("hat-lift")
    contact = TableContact(sc.rest, sc.grippers[0].vertex_ids, -1.0, 1)
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90° about z
    for r in (rot, rot @ np.diag([1.0, -1.0, -1.0])):  # and then 180° about x
        x = sc.rest.vertices @ r.T + [0.1, -0.2, 0.3]
        b = _rhs_kernel()(x, contact._faces, contact._weights, contact._rest_edges)
        np.testing.assert_allclose(b, contact._lap @ x, atol=1e-12)


def test_scenario_floor_follows_the_lift():
    spec = {**PUSH, "lift": 0.04}
    assert parse_scenario(spec).floor == pytest.approx(TABLE_CLEARANCE)  # held above: the table
    assert parse_scenario({**PUSH, "lift": 0.001}).floor == pytest.approx(0.001)
    assert parse_scenario({**PUSH, "lift": 0.0}).floor == 0.0


def test_a_gripper_pushed_under_the_table_presses_its_part_onto_it():
    # Measured before the held part was stopped too: a 2 cm push levered the free part 2 cm up
    # around the handle, with edges twice their rest length.
    from tcmap_cli.sim import rigid_transform

    sc = load_scenario("sheet-bend")
    handles = [g.vertex_ids for g in sc.grippers]
    model = ArapModel(sc.rest, handles, floor=sc.floor)
    centre = sc.rest.vertices[handles[0]].mean(axis=0)
    cur, prev = sc.rest.vertices, None
    for s in np.linspace(0.0, 1.0, 8):
        t = np.stack([rigid_transform(translation=[0, 0, -0.02 * s], center=centre), np.eye(4)])
        cur, prev = model.solve(t, cur, prev), t
    assert cur[:, 2].min() >= sc.floor - 1e-9
    assert cur[:, 2].max() < sc.rest.vertices[:, 2].max() + 0.002  # nothing levered up
    assert _strain(sc, cur).max() < 0.01
