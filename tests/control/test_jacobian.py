import dataclasses

import numpy as np

from tcmap_cli.control.config import ControlOptions
from tcmap_cli.control.jacobian import InteractionEstimate
from tcmap_cli.control.law import GripperBuffer, estimate_interaction, exploratory_actions

M = 20
UNIT = np.array([0.003] * 3 + [np.radians(1.0)] * 3)


def explored(L, size=8):
    buf = GripperBuffer.empty(size, M)
    for a in exploratory_actions(size, 0.003, np.radians(1.0), seed=5):
        buf = buf.push(a, L @ a)
    return buf


def test_each_mode_starts_from_eq_24_and_broyden_tracks_a_changed_system():
    rng = np.random.default_rng(0)
    L0, L1 = rng.standard_normal((2, 3 * M, 6))
    buf = explored(L0)
    opts = ControlOptions(gamma=1e-15, buffer_size=8)
    for mode in ("buffer", "broyden", "secant"):
        est = InteractionEstimate(dataclasses.replace(opts, jacobian_update=mode), UNIT)
        lhat, est = est.current(buf)
        np.testing.assert_allclose(lhat, L0, rtol=1e-5, atol=1e-6)
    # broyden: L̂ is kept between actions and follows the new system's secants
    est = InteractionEstimate(dataclasses.replace(opts, jacobian_update="broyden"), UNIT)
    first, est = est.current(buf)
    for _ in range(200):
        u = rng.standard_normal(6) * UNIT
        buf = buf.push(u, L1 @ u)
        est = est.after(buf, u, L1 @ u)
        lhat, est = est.current(buf)
    assert est.n_updates == 200
    np.testing.assert_allclose(lhat, L1, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(first, L0, rtol=1e-5, atol=1e-6)  # the old one unchanged


def test_broyden_refill_re_estimates_from_the_buffer_every_n_actions():
    rng = np.random.default_rng(1)
    L = rng.standard_normal((3 * M, 6))
    buf = explored(L)
    opts = ControlOptions(gamma=1e-9, buffer_size=8, jacobian_update="broyden", broyden_refill=3)
    est = InteractionEstimate(opts, UNIT)
    _, est = est.current(buf)
    noise = [rng.standard_normal(3 * M) for _ in range(3)]
    for i in range(3):
        u = rng.standard_normal(6) * UNIT
        buf = buf.push(u, L @ u + noise[i])
        est = est.after(buf, u, L @ u + noise[i])
        lhat, est = est.current(buf)
        refilled = np.allclose(lhat, estimate_interaction(buf, 1e-9))
        assert refilled == (i == 2)  # the third action: eq. (24) again
    # buffer mode keeps no state
    plain = InteractionEstimate(dataclasses.replace(opts, jacobian_update="buffer"), UNIT)
    assert plain.after(buf, u, L @ u) is plain
