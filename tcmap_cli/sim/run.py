"""Run a scenario: ARAP deformation per frame, rendering, and the recording + ground truth files.

:func:`simulate` yields :class:`SimFrame` s (streaming, deterministic for a seed);
:func:`write_simulation` writes ``OUT/recording.mcap``, ``OUT/groundtruth.npz`` and
``OUT/target.ply`` (see :data:`GROUNDTRUTH_ARRAYS`), each atomically.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import SimulationError
from tcmap_cli.io.frames import CameraIntrinsics, RgbdFrame
from tcmap_cli.mesh import Mesh
from tcmap_cli.sim.arap import ArapModel
from tcmap_cli.sim.camera import d415_camera
from tcmap_cli.sim.render import Renderer, RenderOptions
from tcmap_cli.sim.scenario import Scenario

__all__ = [
    "FRAME_ID",
    "GROUNDTRUTH_ARRAYS",
    "START_STAMP",
    "SimFrame",
    "SimSummary",
    "deform_along",
    "scenario_target",
    "simulate",
    "to_camera",
    "write_simulation",
]

log = logging.getLogger(__name__)

#: Optical frame name of the RealSense ROS 2 wrapper's colour stream (depth is aligned to it).
FRAME_ID = "camera_color_optical_frame"
#: Stamp of frame 0, seconds (an arbitrary fixed epoch so outputs are reproducible).
START_STAMP = 1_700_000_000.0

#: The arrays of ``groundtruth.npz``: name -> description (shape, dtype, unit, frame).
GROUNDTRUTH_ARRAYS: dict[str, str] = {
    "stamps": "(K,) float64 s: header stamp of each frame",
    "vertices": "(K, n, 3) float64 m, camera optical frame: the simulated object per frame",
    "faces": "(F, 3) int64: triangles of the simulated mesh (same for every frame)",
    "target_vertices": "(n, 3) float64 m, camera frame: the target = the last frame's shape",
    "rest_vertices": "(n, 3) float64 m, camera frame: the rest shape (= frame 0)",
    "K": "(3, 3) float64: pinhole intrinsics",
    "width": "() int64 pixels",
    "height": "() int64 pixels",
    "camera_pose": "(4, 4) float64: camera-to-world (world: table plane z = 0, z up)",
    "handles": "(G, h) int64: vertex ids held by each gripper, padded with -1",
    "handle_counts": "(G,) int64: number of valid ids in each row of handles",
    "gripper_names": "(G,) str",
    "gripper_transforms": "(K, G, 4, 4) float64, camera frame: motion of each gripper from rest",
    "masks": "(K, H, W) bool: pixels where the object is the first surface hit",
    "edge_strain": "(K,) float64: mean |relative edge-length change| from rest",
    "max_edge_strain": "(K,) float64: max |relative edge-length change| from rest",
    "fps": "() float64 Hz",
    "seed": "() int64",
    "noise": "() float64: the renderer's noise scale",
    "depth_sigma_1m": "() float64 m: depth noise std at 1 m (scaled by noise, grows with z²)",
    "scenario": "() str: scenario name",
}


@dataclass(frozen=True, eq=False)
class SimFrame(RgbdFrame):
    """One simulated RGB-D frame: an :class:`~tcmap_cli.io.frames.RgbdFrame` plus ground truth.

    Attributes
    ----------
    index, stamp, color, depth, intrinsics, frame_id : as :class:`RgbdFrame` (depth float32
        metres, NaN = invalid, aligned to colour; stamp seconds).
    mask : (H, W) bool, object pixels
    vertices : (n, 3) float64 metres, camera optical frame: the true object shape
    transforms : (G, 4, 4) float64, world frame: gripper motions from rest
    """

    mask: NDArray[np.bool_] = field(default_factory=lambda: np.zeros((0, 0), bool), repr=False)
    vertices: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)), repr=False)
    transforms: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 4, 4)), repr=False)


@dataclass(frozen=True)
class SimSummary:
    """What :func:`write_simulation` wrote: paths, sizes and headline figures."""

    recording: Path
    groundtruth: Path
    target: Path
    frames: int
    n_vertices: int
    n_faces: int
    width: int
    height: int
    mean_object_pixels: float
    max_edge_strain: float
    final_mean_edge_strain: float
    max_step_m: float


def to_camera(points_world: NDArray[np.float64], camera_pose: NDArray[np.float64]) -> NDArray:
    """Points (..., 3) m from the world frame to the camera optical frame (pose camera-to-world)."""
    r, t = camera_pose[:3, :3], camera_pose[:3, 3]
    return (points_world - t) @ r


def _edge_strain(mesh: Mesh, vertices: NDArray[np.float64]) -> NDArray[np.float64]:
    e = mesh.edges
    l0 = np.linalg.norm(mesh.vertices[e[:, 0]] - mesh.vertices[e[:, 1]], axis=1)
    return np.abs(np.linalg.norm(vertices[e[:, 0]] - vertices[e[:, 1]], axis=1) / l0 - 1.0)


def deform_along(
    scenario: Scenario, frames: int | None = None, *, max_iter: int = 10
) -> Iterator[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """Follow the scenario's motion with the ARAP object, frame after frame, warm-started.

    Frame k is at normalised time k / (K - 1) (K = ``frames``, default the scenario's): frame 0
    is the rest shape, the last frame the target configuration.

    Yields
    ------
    transforms : (G, 4, 4) float64, the grippers' rigid motions from rest (world, metres),
        scenario order.
    vertices : (n, 3) float64, metres, world frame: the object at frame k.
    """
    k_total = int(frames if frames is not None else scenario.frames)
    if k_total < 2:
        msg = f"frames must be ≥ 2, got {k_total}"
        raise SimulationError(msg)
    model = ArapModel(
        scenario.rest,
        [g.vertex_ids for g in scenario.grippers],
        max_iter=max_iter,
        floor=scenario.floor,
    )
    current, prev_t = scenario.rest.vertices, None
    for k in range(k_total):
        transforms = scenario.transforms(k / (k_total - 1))
        if k > 0:
            current = model.solve(transforms, current, prev_t)
        prev_t = transforms
        yield transforms, current


def scenario_target(scenario: Scenario, *, max_iter: int = 10) -> NDArray[np.float64]:
    """(n, 3) float64 m, world frame: the scenario's last configuration.

    The same object as the last frame of :func:`simulate` (``target.ply`` of ``tcmap
    simulate``, there in the camera frame).
    """
    current = scenario.rest.vertices
    for _, current in deform_along(scenario, max_iter=max_iter):  # noqa: B007
        pass
    return current


def simulate(
    scenario: Scenario,
    camera: CameraIntrinsics | None = None,
    options: RenderOptions | None = None,
    *,
    seed: int = 0,
    frames: int | None = None,
    max_iter: int = 10,
) -> Iterator[SimFrame]:
    """Yield the scenario's frames: deform by ARAP, then render (deterministic for ``seed``).

    Frame k is at normalised time k / (K - 1): frame 0 shows the rest shape, the last frame the
    target configuration. ``frames`` overrides the scenario's K.
    """
    camera = camera or d415_camera()
    renderer = Renderer(
        camera, scenario.camera_pose, scenario.look.apply(options or RenderOptions())
    )
    props = [(d.mesh(), d.rgb) for d in scenario.distractors]
    names = [g.name for g in scenario.grippers]
    for k, (transforms, current) in enumerate(deform_along(scenario, frames, max_iter=max_iter)):
        mesh = Mesh(current, scenario.rest.faces)
        occ = [
            o.mesh(transforms[names.index(o.attach)] if o.attach else None)
            for o in scenario.occluders
        ]
        img = renderer.render(mesh, occ, np.random.default_rng([seed, k]), props)
        yield SimFrame(
            index=k,
            stamp=START_STAMP + k / scenario.fps,
            color=img.color,
            depth=img.depth,
            intrinsics=camera,
            frame_id=FRAME_ID,
            mask=img.mask,
            vertices=to_camera(current, scenario.camera_pose),
            transforms=transforms,
        )


def write_simulation(
    out_dir: str | os.PathLike[str],
    scenario: Scenario,
    camera: CameraIntrinsics | None = None,
    options: RenderOptions | None = None,
    *,
    seed: int = 0,
    frames: int | None = None,
    compression: str = "zstd",
) -> SimSummary:
    """Simulate and write ``recording.mcap``, ``groundtruth.npz`` and ``target.ply`` in ``out_dir``.

    The recording streams frame by frame; each file is written atomically. The ground truth holds
    :data:`GROUNDTRUTH_ARRAYS`; ``target.ply`` is the last frame's mesh (camera frame, metres).
    """
    from tcmap_cli.io.atomic import atomic_path
    from tcmap_cli.io.mesh_io import save_mesh
    from tcmap_cli.io.ros2_mcap_writer import write_rgbd_mcap

    camera = camera or d415_camera()
    options = options or RenderOptions()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    kept: dict[str, list[Any]] = {"stamps": [], "vertices": [], "masks": [], "transforms": []}

    def frames_kept() -> Iterator[SimFrame]:
        for f in simulate(scenario, camera, options, seed=seed, frames=frames):
            kept["stamps"].append(np.float64(f.stamp))
            kept["vertices"].append(f.vertices)
            kept["masks"].append(f.mask)
            kept["transforms"].append(f.transforms)
            yield f

    rec = out / "recording.mcap"
    n_frames = write_rgbd_mcap(rec, frames_kept(), compression=compression)

    pose = scenario.camera_pose
    inv = np.linalg.inv(pose)
    verts = np.stack(kept["vertices"])
    world = scenario.rest.vertices
    strain = np.stack(
        [_edge_strain(scenario.rest, v @ pose[:3, :3].T + pose[:3, 3]) for v in verts]
    )
    counts = np.array([len(g.vertex_ids) for g in scenario.grippers], dtype=np.int64)
    handles = np.full((len(counts), int(counts.max())), -1, dtype=np.int64)
    for g, spec in enumerate(scenario.grippers):
        handles[g, : counts[g]] = spec.vertex_ids
    masks = np.stack(kept["masks"])
    gt = {
        "stamps": np.asarray(kept["stamps"], dtype=np.float64),
        "vertices": verts,
        "faces": scenario.rest.faces.astype(np.int64),
        "target_vertices": verts[-1],
        "rest_vertices": to_camera(scenario.rest.vertices, pose),
        "K": camera.matrix,
        "width": np.int64(camera.width),
        "height": np.int64(camera.height),
        "camera_pose": pose,
        "handles": handles,
        "handle_counts": counts,
        "gripper_names": np.array([g.name for g in scenario.grippers]),
        "gripper_transforms": inv @ np.stack(kept["transforms"]) @ pose,
        "masks": masks,
        "edge_strain": strain.mean(axis=1),
        "max_edge_strain": strain.max(axis=1),
        "fps": np.float64(scenario.fps),
        "seed": np.int64(seed),
        "noise": np.float64(options.noise),
        "depth_sigma_1m": np.float64(options.depth_sigma_1m),
        "scenario": np.array(scenario.name),
    }
    gt_path = out / "groundtruth.npz"
    with atomic_path(gt_path) as tmp, tmp.open("wb") as fh:
        np.savez_compressed(fh, **gt)
    target_path = save_mesh(out / "target.ply", Mesh(verts[-1], scenario.rest.faces))
    min_z = float(world[..., 2].min())
    if options.table_z is not None and min_z < options.table_z:
        log.warning("the object dips %.1f mm below the table", 1e3 * (options.table_z - min_z))
    steps = np.linalg.norm(np.diff(verts, axis=0), axis=2).max(axis=1) if n_frames > 1 else [0.0]
    return SimSummary(
        recording=rec,
        groundtruth=gt_path,
        target=target_path,
        frames=n_frames,
        n_vertices=scenario.rest.n_vertices,
        n_faces=scenario.rest.n_faces,
        width=camera.width,
        height=camera.height,
        mean_object_pixels=float(masks.sum(axis=(1, 2)).mean()),
        max_edge_strain=float(strain.max()),
        final_mean_edge_strain=float(strain[-1].mean()),
        max_step_m=float(np.max(steps)),
    )
