"""RGB-D rendering of the simulated object over a table with open3d's CPU ray caster.

One ray per pixel through the pixel centre (integer pixel coordinates, the ROS/OpenCV
convention: ``x = (u - cx) / fx``), cast with ``open3d.t.geometry.RaycastingScene`` (headless, no
GPU). Ray directions have z = 1 in the camera frame, so the hit distance is the z-depth.

Sensor model (scaled by ``RenderOptions.noise``; 0 gives ideal images):

- depth noise: Gaussian with standard deviation ``depth_sigma_1m · z²`` (stereo depth error grows
  with the square of the distance; a D415 has ≈ 1–2 mm at 1 m),
- dropouts: pixels seen at grazing angles are lost (always below ``dropout_cos[0]`` of the
  incidence cosine, with a linear ramp up to ``dropout_cos[1]``) plus random speckle dropouts,
- colour: Lambertian shading of a uniform colour per surface (object, table, occluders, static
  distractors each with their own colour) plus Gaussian pixel noise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import SimulationError
from tcmap_cli.io.frames import CameraIntrinsics
from tcmap_cli.mesh import Mesh

__all__ = ["RenderOptions", "Renderer", "Rendering", "add_to_scene", "corner_normals"]


@dataclass(frozen=True)
class RenderOptions:
    """Appearance and sensor-noise settings.

    Attributes
    ----------
    noise : float
        Multiplies every noise source and the dropout rates (0 = ideal sensor).
    depth_sigma_1m : float, metres
        Depth noise standard deviation at 1 m (grows with z²).
    dropout_cos : (float, float)
        Incidence-cosine range of the grazing-angle dropout ramp.
    speckle_dropout : float
        Fraction of valid pixels lost at random (at noise = 1).
    color_noise : float, 8-bit levels
        Standard deviation of the colour noise (at noise = 1).
    object_rgb, table_rgb, occluder_rgb, background_rgb : (3,) uint8 RGB
        Base colours; the object's is a saturated orange, distinct in hue from the grey-blue table.
    ambient : float
        Ambient share of the shading, in [0, 1].
    light_dir : (3,) float
        Direction towards the light, world frame (normalised on use).
    light_intensity : float
        Scales the diffuse term: shade = ambient + (1 - ambient) · intensity · max(0, n·l),
        colours clipped to 255.
    table_z : float | None, metres
        Height of the table plane (world z); None renders no table.
    table_half_size : float, metres
        Half the side of the square table, centred below the world origin.
    """

    noise: float = 1.0
    depth_sigma_1m: float = 0.0015
    dropout_cos: tuple[float, float] = (0.10, 0.25)
    speckle_dropout: float = 0.002
    color_noise: float = 2.0
    object_rgb: tuple[int, int, int] = (235, 80, 20)
    table_rgb: tuple[int, int, int] = (125, 135, 150)
    occluder_rgb: tuple[int, int, int] = (60, 60, 60)
    background_rgb: tuple[int, int, int] = (20, 20, 20)
    ambient: float = 0.35
    light_dir: tuple[float, float, float] = (0.3, -0.5, 1.0)
    light_intensity: float = 1.0
    table_z: float | None = 0.0
    table_half_size: float = 2.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.noise) and self.noise >= 0):
            msg = f"noise must be a number ≥ 0, got {self.noise}"
            raise SimulationError(msg)
        if not (np.isfinite(self.light_intensity) and self.light_intensity >= 0):
            msg = f"light_intensity must be a number ≥ 0, got {self.light_intensity}"
            raise SimulationError(msg)
        if not 0 <= self.ambient <= 1:
            msg = f"ambient must be in [0, 1], got {self.ambient}"
            raise SimulationError(msg)
        if not np.linalg.norm(self.light_dir) > 1e-9:
            msg = f"light_dir must not be zero, got {self.light_dir}"
            raise SimulationError(msg)
        lo, hi = self.dropout_cos
        if not 0 <= lo <= hi <= 1:
            msg = f"dropout_cos must satisfy 0 ≤ low ≤ high ≤ 1, got {self.dropout_cos}"
            raise SimulationError(msg)


@dataclass(frozen=True)
class Rendering:
    """One rendered RGB-D frame.

    Attributes
    ----------
    color : (H, W, 3) uint8 RGB
    depth : (H, W) float32, metres (z-depth, camera optical frame), NaN = no return
    depth_true : (H, W) float32, metres, the noiseless depth before dropouts (NaN = no hit)
    mask : (H, W) bool, pixels where the object is the first surface hit (before dropouts)
    """

    color: NDArray[np.uint8]
    depth: NDArray[np.float32]
    depth_true: NDArray[np.float32]
    mask: NDArray[np.bool_]


def corner_pairs(
    faces: NDArray[np.int64], n_vertices: int
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Every (corner, face around the corner's vertex) pair of a triangulation.

    Returns
    -------
    pair_c, pair_g : (P,) int64, the corner (index into ``faces.ravel()``) and the face. They
        depend on the faces only, so a renderer keeps them while the object deforms.
    """
    n_f = len(faces)
    corner_v = faces.ravel()  # (3F,) vertex of each corner
    corner_f = np.repeat(np.arange(n_f), 3)
    order = np.argsort(corner_v, kind="stable")
    counts = np.bincount(corner_v, minlength=n_vertices)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    # built without Python loops
    reps = counts[corner_v]
    pair_c = np.repeat(np.arange(3 * n_f), reps)
    offs = np.arange(len(pair_c)) - np.repeat(np.cumsum(reps) - reps, reps)
    pair_g = corner_f[order[starts[corner_v[pair_c]] + offs]]
    return pair_c, pair_g


def _dot3_columns(
    col: NDArray[np.float64], i: NDArray[np.int64], j: NDArray[np.int64]
) -> NDArray[np.float64]:
    """(P,) the dot products of rows ``i`` and ``j`` of a (3, N) column-major array of vectors."""
    x, y, z = col
    return x[i] * x[j] + y[i] * y[j] + z[i] * z[j]


def dot3(a: NDArray[np.floating], b: NDArray[np.floating]) -> NDArray[np.floating]:
    """(…,) the dot products of the 3-vectors of ``a`` and ``b`` (…, 3).

    Bit for bit ``(a * b).sum(axis=-1)`` (the same sum order), without the (…, 3) temporary.
    """
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def corner_normals(
    vertices: NDArray[np.float64],
    faces: NDArray[np.int64],
    crease_deg: float = 30.0,
    pairs: tuple[NDArray[np.int64], NDArray[np.int64]] | None = None,
) -> NDArray[np.float64]:
    """(F, 3, 3) float64 unit shading normals at each face corner, with sharp creases.

    The normal at corner (f, k) averages (area-weighted) the normals of the faces around vertex
    ``faces[f, k]`` that lie within ``crease_deg`` of face f, so smooth surfaces shade smoothly
    while a beam's edges stay sharp. ``pairs``: :func:`corner_pairs` of the faces, if known.
    """
    fn = np.cross(
        vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]]
    )
    unit = fn / np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    n_f = len(faces)
    pair_c, pair_g = pairs if pairs is not None else corner_pairs(faces, len(vertices))
    corner_f = pair_c // 3  # the face of each corner
    # per component on contiguous columns: the same sums as (a * b).sum(axis=1), faster
    u_col, fn_col = np.ascontiguousarray(unit.T), np.ascontiguousarray(fn.T)
    keep = _dot3_columns(u_col, pair_g, corner_f) >= np.cos(np.deg2rad(crease_deg))
    c_keep, g_keep = pair_c[keep], pair_g[keep]
    out = np.zeros((3 * n_f, 3))
    for d in range(3):  # three bincounts (x, y, z), not a loop over points
        out[:, d] = np.bincount(c_keep, weights=fn_col[d][g_keep], minlength=3 * n_f)
    out /= np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-300)
    return out.reshape(n_f, 3, 3)


class Renderer:
    """Renders meshes (world frame) seen by a fixed pinhole camera.

    Parameters
    ----------
    camera : CameraIntrinsics
    camera_pose : (4, 4) float64, camera-to-world (optical frame: x right, y down, z forward)
    options : RenderOptions
    """

    def __init__(
        self,
        camera: CameraIntrinsics,
        camera_pose: NDArray[np.float64],
        options: RenderOptions | None = None,
    ) -> None:
        pose = np.asarray(camera_pose, dtype=np.float64)
        if pose.shape != (4, 4) or not np.isfinite(pose).all():
            msg = f"camera_pose must be a finite (4, 4) matrix, got shape {pose.shape}"
            raise SimulationError(msg)
        self.camera = camera
        self.camera_pose = pose
        self.options = options or RenderOptions()
        u, v = np.meshgrid(np.arange(camera.width), np.arange(camera.height), indexing="xy")
        d_cam = np.stack(
            [(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones(u.shape)], axis=-1
        )
        d_world = d_cam @ pose[:3, :3].T
        origin = np.broadcast_to(pose[:3, 3], d_world.shape)
        self._rays = np.ascontiguousarray(
            np.concatenate([origin, d_world], axis=-1), dtype=np.float32
        )
        self._dir_unit = (d_world / np.linalg.norm(d_world, axis=-1, keepdims=True)).astype(
            np.float32
        )
        light = np.asarray(self.options.light_dir, dtype=np.float64)
        self._light = (light / np.linalg.norm(light)).astype(np.float32)
        self._pair_cache: tuple[tuple[int, bytes], tuple[NDArray, NDArray]] | None = None
        h = self.options.table_half_size
        self._table: Mesh | None = None
        if self.options.table_z is not None:
            z = self.options.table_z
            corners = np.array([[-h, -h, z], [h, -h, z], [h, h, z], [-h, h, z]])
            self._table = Mesh(corners, np.array([[0, 1, 2], [0, 2, 3]]))

    @property
    def rays(self) -> NDArray[np.float32]:
        """(H, W, 6) float32 read-only: each pixel's ray (origin, direction), world frame, m.

        The directions have z = 1 in the camera frame, so the hit distance is the z-depth.
        """
        view = self._rays.view()
        view.setflags(write=False)
        return view

    @property
    def view_dirs(self) -> NDArray[np.float32]:
        """(H, W, 3) float32 read-only: each pixel's unit viewing direction, world frame."""
        view = self._dir_unit.view()
        view.setflags(write=False)
        return view

    @property
    def table(self) -> Mesh | None:
        """The table (two triangles, world frame, metres), None without one."""
        return self._table

    def _pairs(self, obj: Mesh) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """:func:`corner_pairs` of the object's faces, kept while they stay the same."""
        key = (obj.n_vertices, obj.faces.tobytes())
        if self._pair_cache is None or self._pair_cache[0] != key:
            self._pair_cache = (key, corner_pairs(obj.faces, obj.n_vertices))
        return self._pair_cache[1]

    def render(
        self,
        obj: Mesh,
        occluders: Sequence[Mesh] = (),
        rng: np.random.Generator | None = None,
        props: Sequence[tuple[Mesh, tuple[int, int, int]]] = (),
    ) -> Rendering:
        """Render ``obj`` (world frame, metres) with occluders and coloured props (world frame).

        ``occluders`` take ``options.occluder_rgb``; each of ``props`` is a (mesh, 8-bit RGB)
        pair, e.g. a static distractor object with its own colour.
        """
        import open3d as o3d

        rng = rng if rng is not None else np.random.default_rng(0)
        scene = o3d.t.geometry.RaycastingScene()
        obj_id = add_to_scene(scene, obj)
        table_id = add_to_scene(scene, self._table) if self._table is not None else -1
        for occ in occluders:
            add_to_scene(scene, occ)
        prop_ids = [add_to_scene(scene, mesh) for mesh, _ in props]
        hit = scene.cast_rays(o3d.core.Tensor(self._rays))  # type: ignore[call-overload]  # open3d stub: no default dtype
        # float32 throughout the per-pixel work (it dominates the frame time at 640×480).
        t = hit["t_hit"].numpy()
        gid = hit["geometry_ids"].numpy()
        valid = np.isfinite(t)
        label = np.zeros(t.shape, dtype=np.intp)  # 0 background, 1 occluder, 2 table, 3 object
        label[valid] = 1
        label[valid & (gid == table_id)] = 2
        label[valid & (gid == obj_id)] = 3
        for k, pid in enumerate(prop_ids):  # 4 + k: the k-th prop
            label[valid & (gid == pid)] = 4 + k
        n_geo = hit["primitive_normals"].numpy()
        mask = label == 3
        color = self.shade(
            t, label, n_geo, obj, hit["primitive_ids"].numpy()[mask],
            hit["primitive_uvs"].numpy()[mask], props, self._dir_unit,
        )  # fmt: skip
        return self.sensor(color, t, n_geo, mask, rng)

    def shade(
        self,
        t: NDArray[np.float32],
        label: NDArray[np.intp],
        n_geo: NDArray[np.float32],
        obj: Mesh | None,
        prim: NDArray[np.uint32],
        uv: NDArray[np.float32],
        props: Sequence[tuple[Mesh, tuple[int, int, int]]],
        dir_unit: NDArray[np.float32],
    ) -> NDArray[np.float32]:
        """(…, 3) float32 RGB before noise.

        For pixels with hit distance ``t`` (inf = none), ``label`` (0 background, 1 occluder,
        2 table, 3 object, 4 + k prop k), geometric normals ``n_geo`` (…, 3), the object's hit
        triangles and barycentrics (``prim``, ``uv`` for the label-3 pixels, in order) and the
        view directions ``dir_unit`` (…, 3).
        """
        opts = self.options
        valid = np.isfinite(t)
        mask = label == 3
        # Shading normals: smooth with sharp creases on the object, geometric elsewhere.
        normals = n_geo.copy()
        if obj is not None and mask.any():
            cn = corner_normals(obj.vertices, obj.faces, pairs=self._pairs(obj))
            cn = cn.reshape(-1, 9).take(prim, axis=0)  # (m, 9): the hit faces' corners
            # barycentric blend of the three corner normals (einsum was 10× slower here)
            u0, u1 = uv[:, 0:1], uv[:, 1:2]
            smooth = (1.0 - u0 - u1) * cn[:, 0:3]
            smooth += u0 * cn[:, 3:6]
            smooth += u1 * cn[:, 6:9]
            smooth /= np.maximum(np.sqrt(dot3(smooth, smooth)), 1e-12)[:, None]
            normals.reshape(-1, 3)[np.flatnonzero(mask)] = smooth  # as normals[mask], faster
        # Two-sided Lambert: flip normals that face away from the camera.
        view = dot3(normals, dir_unit)
        lit = (normals @ self._light) * np.where(view > 0, -1.0, 1.0)
        diffuse = (1.0 - opts.ambient) * opts.light_intensity
        shade = opts.ambient + diffuse * np.clip(lit, 0.0, 1.0)
        shade[~valid] = 1.0
        palette = np.array(
            [opts.background_rgb, opts.occluder_rgb, opts.table_rgb, opts.object_rgb]
            + [rgb for _, rgb in props],
            dtype=np.float32,
        )
        rgb = palette.take(label, axis=0)  # palette[label], faster
        return np.asarray(rgb * shade[..., None].astype(np.float32), dtype=np.float32)

    def sensor(
        self,
        color: NDArray[np.float32],
        t: NDArray[np.float32],
        n_geo: NDArray[np.float32],
        mask: NDArray[np.bool_],
        rng: np.random.Generator,
        dir_unit: NDArray[np.float32] | None = None,
    ) -> Rendering:
        """The sensor model: colour noise, depth noise and dropouts.

        On the whole frame, or on part of it with that part's view directions ``dir_unit``
        (default the whole frame's).
        """
        opts = self.options
        dir_unit = self._dir_unit if dir_unit is None else dir_unit
        valid = np.isfinite(t)
        if opts.noise > 0 and opts.color_noise > 0:
            noise = rng.standard_normal(color.shape, dtype=np.float32)
            color = color + np.float32(opts.color_noise * opts.noise) * noise
        color_u8 = np.clip(np.rint(color), 0, 255).astype(np.uint8)

        depth_true = t.astype(np.float32)  # +inf where nothing was hit
        depth_true[~valid] = np.nan
        depth = depth_true.copy()
        if opts.noise > 0:
            cos_inc = np.abs(dot3(n_geo, dir_unit))
            lo, hi = opts.dropout_cos
            p_drop = np.clip((hi - cos_inc) / max(hi - lo, 1e-9), 0.0, 1.0)
            p_drop = p_drop * min(opts.noise, 1.0) + opts.speckle_dropout * opts.noise
            drop = rng.random(t.shape, dtype=np.float32) < p_drop
            sigma = np.float32(opts.depth_sigma_1m * opts.noise) * np.square(depth_true)
            depth += rng.standard_normal(t.shape, dtype=np.float32) * sigma
            depth[drop] = np.nan
        return Rendering(color=color_u8, depth=depth, depth_true=depth_true, mask=mask)


def add_to_scene(scene: object, mesh: Mesh) -> int:
    """Add a mesh's triangles to an open3d RaycastingScene; its geometry id."""
    import open3d as o3d

    return int(
        scene.add_triangles(  # type: ignore[attr-defined]
            o3d.core.Tensor(mesh.vertices.astype(np.float32)),  # type: ignore[call-overload]  # open3d stub: no default dtype
            o3d.core.Tensor(mesh.faces.astype(np.uint32)),  # type: ignore[call-overload]  # open3d stub: no default dtype
        )
    )
