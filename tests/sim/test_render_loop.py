"""The loop's renderer (static layer rendered once) against the plain renderer."""

import numpy as np
import pytest

from tcmap_cli.sim import Renderer, RenderOptions, d415_camera
from tcmap_cli.sim.arap import ArapModel
from tcmap_cli.sim.render_loop import StaticSceneRenderer
from tcmap_cli.sim.scenario import load_scenario


def _frames(name, noise):
    sc = load_scenario(name)
    look = sc.look.apply(RenderOptions(noise=noise))
    plain = Renderer(d415_camera(424, 240), np.asarray(sc.camera_pose), look)
    props = [(d.mesh(), d.rgb) for d in sc.distractors]
    fast = StaticSceneRenderer(plain, props)
    model = ArapModel(sc.rest, [g.vertex_ids for g in sc.grippers])
    names = [g.name for g in sc.grippers]
    for s in (0.0, 0.6):
        t = sc.transforms(s)
        obj = sc.rest if s == 0 else type(sc.rest)(model.solve(t), sc.rest.faces)
        occ = [o.mesh(t[names.index(o.attach)] if o.attach else None) for o in sc.occluders]
        assert fast.box_fraction(obj, occ) < 0.5
        yield (
            plain.render(obj, occ, np.random.default_rng(7), props),
            fast.render(obj, occ, np.random.default_rng(7)),
            fast.render(obj, occ, np.random.default_rng(8)),
        )


@pytest.mark.parametrize("name", ["sheet-bend", "hat-lift", "beam-stretch"])
def test_noiseless_frames_equal_the_plain_renderer(name):
    for a, b, _ in _frames(name, 0.0):
        assert np.array_equal(a.color, b.color)
        assert np.array_equal(a.mask, b.mask)
        assert np.array_equal(a.depth, b.depth, equal_nan=True)
        assert np.array_equal(a.depth_true, b.depth_true, equal_nan=True)


def test_noisy_frames_match_in_distribution_and_the_object_gets_fresh_noise():
    for a, b, c in _frames("sheet-bend", 1.0):
        assert np.array_equal(a.mask, b.mask)
        assert np.array_equal(a.depth_true, b.depth_true, equal_nan=True)
        m = a.mask
        # colour noise of the same size (σ = 2 levels), depth dropouts at the same rate
        da = a.color[m].astype(float) - b.color[m].astype(float)
        assert 2.0 < da.std() < 3.5
        assert abs(np.isnan(a.depth[m]).mean() - np.isnan(b.depth[m]).mean()) < 0.01
        assert not np.array_equal(b.color[m], c.color[m])  # fresh noise on the object
