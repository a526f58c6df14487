from dataclasses import replace

import cv2
import numpy as np
import pytest

from tcmap_cli.errors import InputError, SimulationError
from tcmap_cli.io.frames import CameraIntrinsics, RgbdFrame
from tcmap_cli.mesh import Mesh
from tcmap_cli.sim import (
    PinholeCamera,
    Renderer,
    RenderOptions,
    corner_normals,
    d415_camera,
    load_scenario,
    look_at,
    sheet,
    to_camera,
)

CAM = d415_camera(160, 120)  # scaled D415 intrinsics, small for speed


def _plane(z: float = 0.0, half: float = 2.0) -> Mesh:
    v = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]])
    return Mesh(v, np.array([[0, 1, 2], [0, 2, 3]]))


def _down(height: float) -> np.ndarray:
    return look_at([0, 0, height], [0, 0, 0], up=[0, 1, 0])


def test_depth_of_a_plane_at_known_distance_is_exact_without_noise():
    r = Renderer(CAM, _down(0.8), RenderOptions(noise=0.0, table_z=None))
    out = r.render(_plane())
    assert out.mask.all()
    np.testing.assert_allclose(out.depth, 0.8, atol=1e-6)
    np.testing.assert_array_equal(out.depth, out.depth_true)


def test_tilted_plane_depth_matches_the_analytic_plane():
    # Camera 0.7 m from the origin looking down at 40° elevation onto the plane z = 0.
    pose = look_at([0, -0.7 * np.cos(0.7), 0.7 * np.sin(0.7)], [0, 0, 0])
    r = Renderer(CAM, pose, RenderOptions(noise=0.0, table_z=None))
    out = r.render(_plane())
    u, v = np.meshgrid(np.arange(CAM.width), np.arange(CAM.height))
    d = np.stack([(u - CAM.cx) / CAM.fx, (v - CAM.cy) / CAM.fy, np.ones(u.shape)], -1)
    d_w = d @ pose[:3, :3].T
    z = -pose[2, 3] / d_w[..., 2]  # ray parameter where it meets z = 0 (= z-depth, d_cam.z = 1)
    np.testing.assert_allclose(out.depth, z, rtol=1e-5)


def test_depth_noise_grows_with_z_squared():
    opts = RenderOptions(noise=1.0, table_z=None, speckle_dropout=0.0)
    stds = []
    for h in (0.5, 1.0):
        out = Renderer(CAM, _down(h), opts).render(_plane(), rng=np.random.default_rng(3))
        err = out.depth[np.isfinite(out.depth)] - h
        assert abs(err.mean()) < 3 * opts.depth_sigma_1m * h**2 / np.sqrt(err.size) + 1e-6
        stds.append(err.std())
        assert err.std() == pytest.approx(opts.depth_sigma_1m * h**2, rel=0.05)
    assert stds[1] / stds[0] == pytest.approx(4.0, rel=0.1)


def test_grazing_angles_drop_out():
    # A plane seen from 5 cm above it: the incidence angle spans grazing to ~30° off-grazing.
    pose = look_at([0, -1.0, 0.05], [0, 0, 0.0])
    opts = RenderOptions(noise=1.0, table_z=None)
    out = Renderer(CAM, pose, opts).render(_plane())
    ideal = Renderer(CAM, pose, RenderOptions(noise=0.0, table_z=None)).render(_plane())
    u, v = np.meshgrid(np.arange(CAM.width), np.arange(CAM.height))
    d = np.stack([(u - CAM.cx) / CAM.fx, (v - CAM.cy) / CAM.fy, np.ones(u.shape)], -1)
    d_w = d @ pose[:3, :3].T
    cos_inc = np.abs(d_w[..., 2]) / np.linalg.norm(d_w, axis=-1)
    lost = np.isnan(out.depth)
    lo, hi = opts.dropout_cos
    grazing, steep = ideal.mask & (cos_inc < lo), ideal.mask & (cos_inc > hi)
    assert grazing.sum() > 500 and steep.sum() > 500
    assert lost[grazing].all()
    assert lost[steep].mean() < 3 * opts.speckle_dropout
    assert not np.isnan(ideal.depth[ideal.mask]).any()  # no dropouts at noise 0


def _silhouette(vertices_cam, faces, cam):
    px = cam.project(vertices_cam)
    img = np.zeros((cam.height, cam.width), np.uint8)
    tris = np.rint(px[faces] * 16).astype(np.int32)  # 4 fractional bits
    cv2.fillPoly(img, list(tris), 1, lineType=cv2.LINE_8, shift=4)
    return img.astype(bool)


def test_mask_matches_the_projected_mesh_and_respects_occluders():
    sc = load_scenario("sheet-bend")
    cam = d415_camera(424, 240)
    r = Renderer(cam, sc.camera_pose, RenderOptions(noise=0.0))
    out = r.render(sc.rest)
    ref = _silhouette(to_camera(sc.rest.vertices, sc.camera_pose), sc.rest.faces, cam)
    iou = (out.mask & ref).sum() / (out.mask | ref).sum()
    assert iou > 0.98
    assert out.mask.sum() > 0.1 * cam.width * cam.height  # fills a good part of the image
    # Object pixels are orange, table pixels grey-blue: clearly apart in hue (OpenCV Lab a/b).
    lab = cv2.cvtColor(out.color, cv2.COLOR_RGB2LAB).astype(int)
    assert lab[out.mask, 1].min() > 150 and lab[~out.mask, 1].max() < 135
    # A box between camera and object hides part of it.
    from tcmap_cli.sim import Occluder

    centre = sc.camera_pose[:3, 3] * 0.5  # halfway between camera and the origin
    box = Occluder(centre, np.array([0.05, 0.05, 0.05])).mesh()
    occluded = r.render(sc.rest, [box])
    hidden = out.mask & ~occluded.mask
    assert hidden.sum() > 200
    assert not (occluded.mask & ~out.mask).any()
    assert (np.abs(occluded.color[hidden].astype(int) - 60).max(axis=1) < 40).all()


def test_rendering_is_deterministic_per_seed():
    sc = load_scenario("sheet-bend")
    r = Renderer(CAM, sc.camera_pose)
    a = r.render(sc.rest, rng=np.random.default_rng(7))
    b = r.render(sc.rest, rng=np.random.default_rng(7))
    c = r.render(sc.rest, rng=np.random.default_rng(8))
    np.testing.assert_array_equal(a.color, b.color)
    np.testing.assert_array_equal(a.depth, b.depth)
    assert not np.array_equal(a.color, c.color)


def test_corner_normals_smooth_on_a_sheet_sharp_on_a_box():
    from tcmap_cli.sim import beam

    m = sheet(resolution=(5, 4))
    np.testing.assert_allclose(
        corner_normals(m.vertices, m.faces),
        np.broadcast_to([0, 0, 1.0], (m.n_faces, 3, 3)),
        atol=1e-12,
    )
    b = beam()
    cn = corner_normals(b.vertices, b.faces)
    fn = b.face_normals_scaled / np.linalg.norm(b.face_normals_scaled, axis=1, keepdims=True)
    np.testing.assert_allclose(cn, np.repeat(fn[:, None], 3, axis=1), atol=1e-9)


def test_bad_camera_and_options():
    with pytest.raises(InputError, match="invalid intrinsics fx=0"):
        PinholeCamera(0, 1, 0, 0, 10, 10)
    with pytest.raises(SimulationError, match="too small"):
        d415_camera(4, 4)
    assert PinholeCamera is CameraIntrinsics  # one intrinsics type for the whole package
    with pytest.raises(SimulationError, match="noise must be"):
        RenderOptions(noise=-1)
    with pytest.raises(SimulationError, match="camera_pose"):
        Renderer(CAM, np.eye(3))
    with pytest.raises(SimulationError, match="coincide"):
        look_at([0, 0, 1], [0, 0, 1])


def test_props_have_their_own_colour_and_light_intensity_scales_the_diffuse_term():
    pose = _down(0.8)
    table = (69, 109, 80)
    import trimesh

    solid = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
    box = Mesh(np.asarray(solid.vertices) + [0.15, 0.0, 0.05], np.asarray(solid.faces))
    obj = _plane(0.01, 0.05)
    base = RenderOptions(noise=0.0, table_rgb=table, ambient=0.2, light_dir=(0, 0, 1))
    out = Renderer(CAM, pose, base).render(obj, props=[(box, (32, 80, 192))])
    u_box = round(CAM.fx * 0.15 / 0.7 + CAM.cx)  # box top at z = 0.1, 0.7 m from the camera
    v0 = round(CAM.cy)
    # Lit head-on (n·l = 1): every surface shows its base colour exactly.
    np.testing.assert_array_equal(out.color[v0, u_box], [32, 80, 192])
    np.testing.assert_array_equal(out.color[v0, int(CAM.cx)], RenderOptions().object_rgb)
    np.testing.assert_array_equal(out.color[2, 2], table)
    assert out.mask[v0, int(CAM.cx)] and not out.mask[v0, u_box]
    # Half the intensity: shade = 0.2 + 0.8 · 0.5 = 0.6 of the base colour.
    dim = Renderer(CAM, pose, replace(base, light_intensity=0.5)).render(obj)
    np.testing.assert_allclose(dim.color[2, 2], np.rint(0.6 * np.array(table)), atol=1)
    with pytest.raises(SimulationError, match="light_intensity"):
        RenderOptions(light_intensity=-1)
    with pytest.raises(SimulationError, match="ambient"):
        RenderOptions(ambient=1.5)
    with pytest.raises(SimulationError, match="light_dir"):
        RenderOptions(light_dir=(0, 0, 0))


def test_simulated_frames_are_rgbd_frames():
    from tcmap_cli.sim import simulate

    f = next(simulate(load_scenario("hat-lift"), CAM, RenderOptions(noise=0.0), frames=2))
    assert isinstance(f, RgbdFrame) and isinstance(f.intrinsics, CameraIntrinsics)
    assert f.mask.shape == (CAM.height, CAM.width) and f.width == CAM.width


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_dot3_is_bit_for_bit_the_summed_product(dtype):
    from tcmap_cli.sim.render import dot3

    rng = np.random.default_rng(3)
    a = rng.standard_normal((50, 40, 3)).astype(dtype)
    b = rng.standard_normal((50, 40, 3)).astype(dtype)
    got = dot3(a, b)
    assert got.dtype == dtype
    assert np.array_equal(got, (a * b).sum(axis=-1))
