"""Faster frames of one moving scene: the table and the props are rendered once.

In the closed loop every frame shows the same table and static distractors; only the object
and the occluders attached to the grippers move. :class:`StaticSceneRenderer` renders the
static layer once (with its sensor noise), and per frame casts, shades and adds sensor noise
only to the pixels inside the image box of the moving meshes (their vertices projected, plus a
margin), taking the nearer hit of the two layers; only the pixels where the moving layer is
in front are shaded and get sensor noise. Shading and the sensor model are
:class:`~tcmap_cli.sim.render.Renderer`'s own: without sensor noise a frame equals
``Renderer.render`` of the whole scene (``tests/sim/test_render_loop.py``); with it, the pixels
where the moving layer is not in front keep the static layer's noise from frame to frame (the
object's and the occluders' pixels get fresh noise every frame). Measured (thread CPU time per
424×240 frame of the built-in scenarios' objects): 6.4–7.8 ms, 2.4–2.7× faster than
``Renderer.render``; the box is 15–25 % of the frame in the built-in scenarios.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.mesh import Mesh
from tcmap_cli.sim.render import Renderer, Rendering, add_to_scene

__all__ = ["StaticSceneRenderer"]

#: pixels added around the projected box of the moving meshes.
_MARGIN_PX = 2


class StaticSceneRenderer:
    """Frames of a moving object and occluders over a renderer's table and fixed ``props``.

    Parameters
    ----------
    renderer : the camera, its pose and the look (``Renderer``).
    props : (mesh, 8-bit RGB) pairs that never move (world frame, metres).
    """

    def __init__(
        self, renderer: Renderer, props: Sequence[tuple[Mesh, tuple[int, int, int]]] = ()
    ) -> None:
        import open3d as o3d

        self.renderer = renderer
        self.props = list(props)
        scene = o3d.t.geometry.RaycastingScene()
        table = renderer.table
        table_id = add_to_scene(scene, table) if table is not None else -1
        prop_ids = [add_to_scene(scene, mesh) for mesh, _ in self.props]
        hit = scene.cast_rays(o3d.core.Tensor(np.ascontiguousarray(renderer.rays)))  # type: ignore[call-overload]  # open3d stub: no default dtype
        t = hit["t_hit"].numpy()
        gid = hit["geometry_ids"].numpy()
        valid = np.isfinite(t)
        label = np.zeros(t.shape, dtype=np.intp)
        label[valid & (gid == table_id)] = 2
        for k, pid in enumerate(prop_ids):
            label[valid & (gid == pid)] = 4 + k
        self._t = t  # (H, W) float32, inf = no hit
        self._label = label  # (H, W) intp, as in Renderer.render
        self._n_geo = hit["primitive_normals"].numpy()  # (H, W, 3) float32
        none = np.zeros(0, dtype=np.float32)
        self._color: NDArray[np.float32] = renderer.shade(
            t, label, self._n_geo, None, none.astype(np.uint32), none.reshape(0, 2), self.props,
            renderer.view_dirs,
        )  # fmt: skip
        mask = np.zeros(t.shape, dtype=bool)
        self._frame = renderer.sensor(self._color, t, self._n_geo, mask, np.random.default_rng(0))

    def _box(self, meshes: Sequence[Mesh]) -> tuple[slice, slice]:
        """Rows and columns of the image box the meshes project into.

        The whole frame if any vertex is not in front of the camera.
        """
        cam = self.renderer.camera
        pose = self.renderer.camera_pose
        pts = np.concatenate([m.vertices for m in meshes])
        local = (pts - pose[:3, 3]) @ pose[:3, :3]  # world → camera optical frame
        z = local[:, 2]
        if not (z > 1e-6).all():
            return slice(0, cam.height), slice(0, cam.width)
        u = cam.fx * local[:, 0] / z + cam.cx
        v = cam.fy * local[:, 1] / z + cam.cy
        c0 = int(np.clip(np.floor(u.min()) - _MARGIN_PX, 0, cam.width))
        c1 = int(np.clip(np.ceil(u.max()) + _MARGIN_PX + 1, 0, cam.width))
        r0 = int(np.clip(np.floor(v.min()) - _MARGIN_PX, 0, cam.height))
        r1 = int(np.clip(np.ceil(v.max()) + _MARGIN_PX + 1, 0, cam.height))
        return slice(r0, r1), slice(c0, c1)

    def render(
        self, obj: Mesh, occluders: Sequence[Mesh] = (), rng: np.random.Generator | None = None
    ) -> Rendering:
        """Render ``obj`` and ``occluders`` (world frame, metres) over the static layer."""
        import open3d as o3d

        r = self.renderer
        rng = rng if rng is not None else np.random.default_rng(0)
        rows, cols = self._box([obj, *occluders])
        static = self._frame
        color, depth = static.color.copy(), static.depth.copy()
        depth_true, mask = static.depth_true.copy(), static.mask.copy()
        rays = np.ascontiguousarray(r.rays[rows, cols])
        if rays.size:
            scene = o3d.t.geometry.RaycastingScene()
            obj_id = add_to_scene(scene, obj)
            for occ in occluders:
                add_to_scene(scene, occ)
            hit = scene.cast_rays(o3d.core.Tensor(rays))  # type: ignore[call-overload]  # open3d stub: no default dtype
            t_d = hit["t_hit"].numpy()
            near = t_d < self._t[rows, cols]  # the moving layer is in front (inf < inf is False)
            # only the pixels of the moving layer are shaded and get sensor noise; the others
            # keep the static layer's (the same shading, per pixel). Gathers and scatters by
            # flat pixel index: the same values as boolean indexing of the (h, w, c) arrays,
            # several times faster.
            idx = np.flatnonzero(near)  # into the box, row-major
            width = cols.stop - cols.start
            pix = (rows.start + idx // width) * r.camera.width + cols.start + idx % width
            t_n = t_d.reshape(-1)[idx]
            lab_n = np.where(hit["geometry_ids"].numpy().reshape(-1)[idx] == obj_id, 3, 1)
            n_n = hit["primitive_normals"].numpy().reshape(-1, 3).take(idx, axis=0)
            m = lab_n == 3
            idx_obj = idx[m]
            dirs = r.view_dirs.reshape(-1, 3).take(pix, axis=0)
            rgb = r.shade(
                t_n, lab_n, n_n, obj, hit["primitive_ids"].numpy().reshape(-1)[idx_obj],
                hit["primitive_uvs"].numpy().reshape(-1, 2).take(idx_obj, axis=0), self.props,
                dirs,
            )  # fmt: skip
            box = r.sensor(rgb, t_n, n_n, m, rng, dirs)
            color.reshape(-1, 3)[pix] = box.color
            depth.reshape(-1)[pix] = box.depth
            depth_true.reshape(-1)[pix] = box.depth_true
            mask.reshape(-1)[pix] = box.mask
        return Rendering(color=color, depth=depth, depth_true=depth_true, mask=mask)

    def box_fraction(self, obj: Mesh, occluders: Sequence[Mesh] = ()) -> float:
        """Share of the frame's pixels cast per frame (for benches)."""
        rows, cols = self._box([obj, *occluders])
        cam = self.renderer.camera
        return (rows.stop - rows.start) * (cols.stop - cols.start) / (cam.width * cam.height)
