"""Shape sources for the closed loop (see :class:`~tcmap_cli.control.loop.ShapeSource`).

- :class:`LinearSheetSource`: a synthetic sheet whose points follow the grippers linearly; the
  built-in ``--sim linear`` scenario and the closed-loop tests use it with the stub robots.
- :class:`PipelineShapeSource`: RGB-D frames → perception → time-consistent mapper, for a
  recording replay or a live camera.
- :func:`realsense_frames`: live RGB-D frames from an Intel RealSense (optional pyrealsense2).

The simulator's sources are :mod:`.oracle_source` and :mod:`.sim_source`; which source a run
uses is chosen in :mod:`.session`.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.control.loop import Observation, PoseProvider, SourceEnded
from tcmap_cli.control.prior import Grasp
from tcmap_cli.errors import ConfigError, FrameSkipped
from tcmap_cli.robot.config import RobotConfig
from tcmap_cli.robot.pose import IncrementFrame

if TYPE_CHECKING:
    from tcmap_cli.mapping.checks import RunChecks
    from tcmap_cli.perception import Perceived

__all__ = [
    "LinearSheetSource",
    "PipelineShapeSource",
    "realsense_frames",
]


class LinearSheetSource:
    """A synthetic sheet held by the grippers, linear in their motion.

    ``M`` points on a grid around the grippers' home tool points (world frame, metres). A
    gripper g at home tool point c_g moves point p by w_g(p)·(Δt_g + Δr_g × (p − c_g)), with
    w_g(p) = exp(−|p − c_g|² / 2σ²), Δt_g and Δr_g its displacement and rotation (world) from
    home. The target is the shape after a hidden displacement of every gripper (reachable), so
    ‖e‖ can go to zero. Points and error are metres in the world frame (the "camera" frame).

    Parameters
    ----------
    robots : the robots (homes, work-object-to-world transforms).
    poses : the robots' true TCP poses now (e.g. from the stubs).
    n_side : the grid has n_side × n_side points.
    sigma_mm : reach of a gripper's influence.
    target_translation_mm, target_rotation_deg : size of the hidden displacement per gripper.
    noise_m : std of Gaussian noise added to the points (tracking noise).
    seed : random seed of the target displacement and the noise.
    """

    def __init__(
        self,
        robots: Sequence[RobotConfig],
        poses: PoseProvider,
        *,
        n_side: int = 8,
        sigma_mm: float = 120.0,
        target_translation_mm: float = 12.0,
        target_rotation_deg: float = 3.0,
        noise_m: float = 0.0,
        seed: int = 0,
    ) -> None:
        self.robots = list(robots)
        self._poses = poses
        self._rng = np.random.default_rng(seed)
        self.noise_m = noise_m
        homes = np.array([r.tool_point_world(r.home) for r in self.robots]) / 1000.0
        self._homes_rot = [r.wobj_in_world.rotation * r.home.rotation for r in self.robots]
        self.centres = homes  # (G, 3) m, world
        lo = homes.min(axis=0) - 0.06
        hi = homes.max(axis=0) + 0.06
        gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], n_side), np.linspace(lo[1], hi[1], n_side))
        z = np.full(gx.size, homes[:, 2].mean())
        self.rest = np.column_stack([gx.ravel(), gy.ravel(), z])  # (M, 3) m, world
        d2 = ((self.rest[:, None, :] - homes[None, :, :]) ** 2).sum(-1)
        self.weights = np.exp(-d2 / (2 * (sigma_mm / 1000.0) ** 2))  # (M, G)
        hidden = []
        for _ in self.robots:
            t = self._rng.standard_normal(3)
            r = self._rng.standard_normal(3)
            t *= target_translation_mm / 1000.0 / np.linalg.norm(t)
            r *= np.radians(target_rotation_deg) / np.linalg.norm(r)
            hidden.append(np.r_[t, r])
        self.target = self._shape(hidden)  # (M, 3) m
        self.n_observations = 0

    def _shape(self, displacements: Sequence[NDArray[np.float64]]) -> NDArray[np.float64]:
        x = self.rest.copy()
        for g, d in enumerate(displacements):
            arm = self.rest - self.centres[g]
            x += self.weights[:, g : g + 1] * (d[:3] + np.cross(d[3:], arm))
        return x

    def displacements(self) -> list[NDArray[np.float64]]:
        """(6,) world displacement (m, rad) of each gripper from its home, now."""
        poses = self._poses()
        out = []
        for g, r in enumerate(self.robots):
            p = poses[r.name]
            t = r.tool_point_world(p) / 1000.0 - self.centres[g]
            rot = (r.wobj_in_world.rotation * p.rotation) * self._homes_rot[g].inv()
            out.append(np.r_[t, rot.as_rotvec()])
        return out

    def observe(self) -> Observation:
        """Tracked points and error now."""
        t0 = time.perf_counter()
        x = self._shape(self.displacements())
        if self.noise_m > 0:
            x = x + self._rng.normal(0.0, self.noise_m, x.shape)
        self.n_observations += 1
        ms = 1000 * (time.perf_counter() - t0)
        return Observation(x, (x - self.target).reshape(-1), time.time(), {"sim": ms})

    def grasps(self, frame: IncrementFrame) -> tuple[Grasp, ...]:
        """Each gripper's centre c_g (the points turn about it) and its action axes (world).

        :class:`~tcmap_cli.control.prior.GraspSource`: with these the ``kernel`` prior of
        length √2 σ is this sheet's interaction matrix at home.
        """
        poses = self._poses()
        out = []
        for g, r in enumerate(self.robots):
            axes = r.wobj_in_world.matrix()[:3, :3]
            if frame is IncrementFrame.TOOL:
                axes = axes @ poses[r.name].matrix()[:3, :3]
            out.append(Grasp(self.centres[g], axes))
        return tuple(out)

    def close(self) -> None:
        """Nothing to release."""


class PipelineShapeSource:
    """RGB-D frames → perception → time-consistent mapper → observation.

    Each :meth:`observe` takes the next frame; frames the perception skips
    (:class:`~tcmap_cli.errors.FrameSkipped`) are passed over, up to ``max_skipped`` in a row.
    When the frames run out it raises :class:`~tcmap_cli.control.loop.SourceEnded` (the loop
    stops, ``source_ended``).

    Parameters
    ----------
    frames : iterator of ``tcmap_cli.io.frames.RgbdFrame``.
    perceive : frame → :class:`~tcmap_cli.perception.Perceived` (its ``mesh`` is mapped, its
        ``coverage`` reported); raises FrameSkipped. E.g. ``Perceiver(s, m).perceive``.
    mapper : object with ``step(mesh) -> FrameResult`` (``tracked_points`` (M, 3), ``error``
        (M, 3), ``timings_ms``), e.g. ``tcmap_cli.mapping.TimeConsistentMapper``.
    refine : (points (M, 3), error (3M,)) → error (3M,), applied to every observation, e.g.
        :class:`~tcmap_cli.control.refine.MatchRefiner`; None = the mapper's error.
    segmentation : () → the perception's ``summary.json`` block (``Perceiver.describe``), for
        the run's checks (the object choice's doubt is said with them); None = not reported.
    """

    def __init__(
        self,
        frames: Iterator[Any],
        perceive: Callable[[Any], Perceived],
        mapper: Any,
        *,
        max_skipped: int = 10,
        on_close: Callable[[], None] | None = None,
        refine: Callable[[Any, Any], Any] | None = None,
        segmentation: Callable[[], Mapping[str, Any]] | None = None,
    ) -> None:
        self._frames = frames
        self._segmentation = segmentation
        self._perceive = perceive
        self._mapper = mapper
        self.max_skipped = max_skipped
        self._on_close = on_close
        self._refine = refine

    def observe(self) -> Observation:
        """Map the next usable frame."""
        skipped: list[str] = []
        while True:
            frame = next(self._frames, None)
            if frame is None:
                raise SourceEnded
            t0 = time.perf_counter()
            try:
                seen = self._perceive(frame)
            except FrameSkipped as err:
                skipped.append(err.reason)
                if len(skipped) > self.max_skipped:
                    msg = f"{len(skipped)} frames in a row skipped (last: {err.reason})"
                    raise FrameSkipped(msg) from err
                continue
            t1 = time.perf_counter()
            result = self._mapper.step(seen.mesh)
            timings = {"perceive": 1000 * (t1 - t0), **dict(result.timings_ms)}
            err_vec = np.asarray(result.error, dtype=np.float64).reshape(-1)
            if self._refine is not None:
                err_vec = self._refine(result.tracked_points, err_vec)
            return Observation(result.tracked_points, err_vec, float(frame.stamp), timings,
                               seen.coverage, result)  # fmt: skip

    def run_checks(self) -> RunChecks:
        """The mapping checks (:class:`~tcmap_cli.mapping.checks.RunChecks`) for the target.

        The target is a mesh file, taken as the whole object (as ``tcmap map`` takes one).
        """
        from tcmap_cli.mapping.checks import CONTROL_WORDING, RunChecks

        return RunChecks(self._mapper.target.mesh.area, True, CONTROL_WORDING, self._segmentation)

    def close(self) -> None:
        """Release the frame source."""
        if self._on_close is not None:
            self._on_close()


def realsense_frames(width: int = 640, height: int = 480, fps: int = 30) -> Iterator[Any]:
    """Live aligned RGB-D frames from an Intel RealSense, as ``RgbdFrame`` (needs pyrealsense2).

    Raises
    ------
    ConfigError
        If pyrealsense2 is not installed (``pip install 'tcmap[realsense]'``).
    """
    try:
        rs = importlib.import_module("pyrealsense2")
    except ImportError as err:
        msg = "camera: realsense needs pyrealsense2: pip install 'tcmap[realsense]'"
        raise ConfigError(msg) from err
    return _realsense_stream(rs, width, height, fps)


def _realsense_stream(rs: Any, width: int, height: int, fps: int) -> Iterator[Any]:
    from tcmap_cli.io.frames import CameraIntrinsics, RgbdFrame  # ingest's value types

    pipe = rs.pipeline()
    cfg = rs.config()
    cfg.enable_stream(rs.stream.color, width, height, rs.format.rgb8, fps)
    cfg.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
    profile = pipe.start(cfg)
    try:
        scale = profile.get_device().first_depth_sensor().get_depth_scale()
        align = rs.align(rs.stream.color)
        k = 0
        while True:
            fs = align.process(pipe.wait_for_frames())
            color, depth = fs.get_color_frame(), fs.get_depth_frame()
            intr = color.profile.as_video_stream_profile().intrinsics
            d = np.asanyarray(depth.get_data()).astype(np.float32) * np.float32(scale)
            d[d == 0] = np.nan
            yield RgbdFrame(
                index=k, stamp=fs.get_timestamp() / 1000.0,
                color=np.asanyarray(color.get_data()).copy(), depth=d,
                intrinsics=CameraIntrinsics(
                    intr.fx, intr.fy, intr.ppx, intr.ppy, intr.width, intr.height
                ),
                frame_id="camera_color_optical_frame",
            )  # fmt: skip
            k += 1
    finally:
        pipe.stop()
