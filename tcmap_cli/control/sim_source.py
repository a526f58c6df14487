"""``--sim SCENARIO``: the whole pipeline closed-loop on the simulator, driven by the robots.

Each :meth:`SimShapeSource.observe`:

1. reads the robots' true TCP poses (the stubs', mm, work-object frames) and moves the
   scenario's gripper handles rigidly by each TCP's motion since home (:mod:`.handles`);
2. solves ARAP, warm-started from the previous state, the table stopping the object
   (``tcmap_cli.sim.arap``, frictionless contact);
3. renders an RGB-D frame with the simulator's camera and sensor noise (``tcmap_cli.sim.render``);
4. segments and meshes it with one ``tcmap_cli.perception.Perceiver`` (the object colour is
   chosen, or checked, on the first frame, then fixed);
5. maps the mesh to the target with the time-consistent mapper (``tcmap_cli.mapping``) and
   returns its tracked points X(k) and shape error e(k) (camera optical frame, metres).

The default target is the scenario's final configuration, computed as ``tcmap simulate`` does
(the ARAP object followed along the scenario's K frames), so the target is reachable from the
rest shape the robots start at. A frame the perception skips or the mapper cannot map is
rendered again with fresh sensor noise (the object does not move), up to ``retries`` times;
then the observation fails with that error and the loop stops without further motion.

Ground truth: the true shape error of the simulated mesh, ``‖V(k) − V_target‖`` over all its
vertices (the oracle's measure; only when the target is the simulated mesh), is kept in
:attr:`SimShapeSource.true_error_norms` and, with ``log_dir``, appended to ``sim.jsonl``.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.control.handles import RobotHandles
from tcmap_cli.control.loop import Observation, PoseProvider
from tcmap_cli.control.mapper import loop_mapper_options
from tcmap_cli.control.prior import Grasp
from tcmap_cli.control.refine import MatchRefiner
from tcmap_cli.errors import ConfigError, FrameSkipped, MappingError, SpectralError, TcmapError
from tcmap_cli.mesh import Mesh
from tcmap_cli.robot.config import RobotConfig
from tcmap_cli.robot.pose import IncrementFrame, Pose
from tcmap_cli.sim.run import scenario_target, to_camera

if TYPE_CHECKING:
    from tcmap_cli.mapping.checks import RunChecks

__all__ = ["DEFAULT_RESOLUTION", "SimShapeSource"]

log = logging.getLogger(__name__)

#: (width, height) of the simulated camera: a D415 mode, small enough for ~10 Hz loops.
DEFAULT_RESOLUTION = (424, 240)


class SimShapeSource:
    """The simulated object moved by the robots, seen by the simulated camera, mapped.

    Parameters
    ----------
    scenario : the simulator's ``Scenario`` (``tcmap_cli.sim.scenario``).
    robots : the robots (as many as the scenario has grippers; matched by name or order).
    poses : the robots' true TCP poses now (mm, work-object frames), e.g. from the stubs.
    target : the target mesh (metres, camera optical frame); None = the scenario's last
        configuration (:func:`tcmap_cli.sim.scenario_target`), as ``target_view`` says.
    target_view : how a default target is made: ``camera`` = rendered and perceived like every
        observation (as a target captured with the camera: the same partial, sampled surface
        the mapper sees at run time); ``mesh`` = the simulator's whole mesh (``target.ply``);
        ``auto`` = ``camera`` for a closed object (no boundary: the camera only ever sees part
        of it, and mapping those partial views to the whole surface is biased), ``mesh`` for an
        open sheet or shell (seen nearly whole; the simulator's mesh is the noise-free target).
        Measured with the object placed exactly at its target, the mapper's ‖e‖ there is 56 %
        (mesh) vs 26 % (camera) of the initial ‖e‖ on beam-stretch; in closed loop (seed 0,
        250 iterations) the true error fell 41 % (mesh) vs 83 % (camera) on beam-stretch, and
        on hat-lift the camera target stalled at −63 %.
    resolution : (width, height) of the simulated D415-like camera.
    render_options : the renderer's sensor model (``tcmap_cli.sim.RenderOptions``).
    mapper_options, segment_options, mesh_options : the pipeline's options (defaults if None;
        the mapper's are :func:`~tcmap_cli.control.mapper.loop_mapper_options`).
    seed : seed of the sensor noise (frame k, attempt a use the stream ``[seed, k, a]``).
    retries : renders tried again (fresh noise) for a frame that cannot be perceived or mapped.
    arap_iterations : ARAP local/global iterations per observation.
    log_dir : if given, ``sim.jsonl`` there gets one line per observation (ground truth).
    refine_radius : the bounded closest-point correction of the matches
        (:class:`~tcmap_cli.control.refine.MatchRefiner`), a fraction of √(target area); 0 =
        off (the mapper's error as it is). ``sim.jsonl``'s ``error_norm`` is the mapper's.
    """

    def __init__(
        self,
        scenario: Any,
        robots: Sequence[RobotConfig],
        poses: PoseProvider,
        *,
        target: Mesh | None = None,
        target_view: str = "auto",
        resolution: tuple[int, int] = DEFAULT_RESOLUTION,
        render_options: Any = None,
        mapper_options: Any = None,
        segment_options: Any = None,
        mesh_options: Any = None,
        seed: int = 0,
        retries: int = 2,
        arap_iterations: int = 10,
        log_dir: str | Path | None = None,
        refine_radius: float = 0.0,
    ) -> None:
        from tcmap_cli.mapping import TargetModel, TimeConsistentMapper
        from tcmap_cli.perception import MeshOptions, Perceiver, SegmentOptions
        from tcmap_cli.sim import ArapModel, Renderer, RenderOptions, d415_camera
        from tcmap_cli.sim.render_loop import StaticSceneRenderer

        if retries < 0:
            msg = f"retries must be ≥ 0, got {retries}"
            raise ConfigError(msg)
        if target_view not in ("auto", "camera", "mesh"):
            msg = f"target_view must be auto, camera or mesh, got {target_view!r}"
            raise ConfigError(msg)
        self.scenario = scenario
        self.handles = RobotHandles.match(scenario, robots)
        self._poses = poses
        self.camera = d415_camera(*resolution)
        self.camera_pose = np.asarray(scenario.camera_pose, dtype=np.float64)
        # the scenario's table/object colours and light, and its static distractors, as in
        # `tcmap simulate`
        look = scenario.look.apply(render_options or RenderOptions())
        # the table and the distractors do not move: rendered once (tcmap_cli.sim.render_loop)
        self.renderer = StaticSceneRenderer(
            Renderer(self.camera, self.camera_pose, look),
            [(d.mesh(), d.rgb) for d in scenario.distractors],
        )
        # the model keeps the scenario's gripper order (as tcmap simulate), so that the default
        # target is exactly the simulator's target.ply
        self.model = ArapModel(
            scenario.rest,
            [g.vertex_ids for g in scenario.grippers],
            max_iter=arap_iterations,
            floor=scenario.floor,  # the table stops the object (frictionless contact)
        )
        self.faces = scenario.rest.faces
        self.true_target: NDArray[np.float64] | None = None  # (n, 3) m, camera frame
        self.segment_options = segment_options or SegmentOptions()
        self.mesh_options = mesh_options or MeshOptions()
        # one perceiver for the run: the colour is chosen and checked once, then kept
        self.perceiver = Perceiver(self.segment_options, self.mesh_options, where="--sim")
        self.seed = int(seed)
        self.retries = int(retries)
        self.target_view = "given"  # how the mapper's target was made: given, camera or mesh
        if target is None:
            world = scenario_target(scenario)
            self.true_target = to_camera(world, self.camera_pose)
            if target_view == "auto":
                closed = not scenario.rest.boundary_vertices.any()
                target_view = "camera" if closed else "mesh"
            self.target_view = target_view
            if target_view == "camera":
                target = self._capture(world, scenario.transforms(1.0))
            else:
                target = Mesh(self.true_target, self.faces)
        elif target.n_vertices == scenario.rest.n_vertices:
            # a mesh of the same object (e.g. target.ply): ground truth stays comparable
            self.true_target = np.asarray(target.vertices, dtype=np.float64)
        self.mapper_options = mapper_options or loop_mapper_options()
        self.mapper = TimeConsistentMapper(
            TargetModel.from_mesh(target, self.mapper_options), self.mapper_options
        )
        self.refiner = MatchRefiner(target, refine_radius) if refine_radius > 0 else None
        g = len(scenario.grippers)
        self._current = scenario.rest.vertices.copy()  # (n, 3) m, world: the object now
        self._prev_t = np.broadcast_to(np.eye(4), (g, 4, 4)).copy()  # scenario order
        self._k = 0
        self._poses_now: dict[str, Pose] | None = None  # the poses of the last observe()
        self.true_error_norms: list[float] = []
        self.n_retried = 0
        self._sim_log = None
        if log_dir is not None:
            Path(log_dir).mkdir(parents=True, exist_ok=True)
            self._sim_log = (Path(log_dir) / "sim.jsonl").open("w", encoding="utf-8")

    # -- one observation --------------------------------------------------------------------

    def _capture(self, world: NDArray[np.float64], transforms: NDArray[np.float64]) -> Mesh:
        """The target as the camera sees it: render the target configuration and perceive it.

        ``world``: (n, 3) float64 m, the object's vertices; ``transforms``: (G, 4, 4) the
        grippers' motions (scenario order), for the attached occluders. Sensor noise from the
        stream ``[seed, 2³¹, attempt]`` (no observation uses it). The object colour chosen
        here is not kept: the first observation chooses it, on the object at rest, as without
        a captured target.
        """
        from tcmap_cli.perception import perceive

        last: FrameSkipped | None = None
        for attempt in range(self.retries + 1):
            rng = np.random.default_rng([self.seed, 2**31, attempt])
            try:
                seen = perceive(
                    self._render(world, transforms, rng, -1),
                    self.segment_options,
                    self.mesh_options,
                )
            except FrameSkipped as err:
                last = err
                continue
            return seen.mesh
        assert last is not None
        msg = f"the target configuration cannot be perceived: {last.reason}"
        raise FrameSkipped(msg) from last

    def _frame(self, attempt: int) -> Any:
        """Render the object as it is now (world frame) into an ``RgbdFrame``."""
        rng = np.random.default_rng([self.seed, self._k, attempt])
        return self._render(self._current, self._prev_t, rng, self._k)

    def _render(
        self,
        world: NDArray[np.float64],
        transforms: NDArray[np.float64],
        rng: np.random.Generator,
        index: int,
    ) -> Any:
        from tcmap_cli.io.frames import CameraIntrinsics, RgbdFrame
        from tcmap_cli.sim import FRAME_ID

        mesh = Mesh(world, self.faces)
        names = [g.name for g in self.scenario.grippers]
        occ = [
            o.mesh(transforms[names.index(o.attach)] if o.attach else None)
            for o in self.scenario.occluders
        ]
        img = self.renderer.render(mesh, occ, rng)
        c = self.camera
        return RgbdFrame(
            index=index, stamp=time.time(), color=img.color, depth=img.depth,
            intrinsics=CameraIntrinsics(c.fx, c.fy, c.cx, c.cy, c.width, c.height),
            frame_id=FRAME_ID,
        )  # fmt: skip

    def observe(self) -> Observation:
        """Move the object to the robots' poses, render, perceive, map.

        Raises
        ------
        FrameSkipped, MappingError
            When no attempt at this frame gave a mapped mesh (the message says why).
        SimulationError
            When ARAP fails.
        """
        t0 = time.perf_counter()
        self._poses_now = dict(self._poses())  # also what grasps() reports until the next move
        t = self.handles.to_scenario_order(self.handles.transforms(self._poses_now))
        self._current = self.model.solve(t, self._current, self._prev_t)
        self._prev_t = t
        timings = {"arap": 1000 * (time.perf_counter() - t0), "render": 0.0, "perceive": 0.0}
        last: TcmapError | None = None
        for attempt in range(self.retries + 1):
            t1 = time.perf_counter()
            frame = self._frame(attempt)
            t2 = time.perf_counter()
            timings["render"] += 1000 * (t2 - t1)
            try:
                seen = self.perceiver.perceive(frame)
            except FrameSkipped as err:
                timings["perceive"] += 1000 * (time.perf_counter() - t2)
                last = err
                log.info("sim frame %d attempt %d skipped: %s", self._k, attempt, err.reason)
                continue
            t3 = time.perf_counter()
            timings["perceive"] += 1000 * (t3 - t2)
            try:
                result = self.mapper.step(seen.mesh)
            except (MappingError, SpectralError) as err:  # mapper state unchanged
                timings["map"] = timings.get("map", 0.0) + 1000 * (time.perf_counter() - t3)
                last = err
                log.info("sim frame %d attempt %d not mapped: %s", self._k, attempt, err)
                continue
            timings["map"] = timings.get("map", 0.0) + 1000 * (time.perf_counter() - t3)
            self.n_retried += attempt
            return self._observation(result, frame.stamp, timings, attempt, seen.coverage)
        assert last is not None
        msg = f"simulated frame {self._k}: {self.retries + 1} renders failed (last: {last})"
        self._k += 1
        if isinstance(last, FrameSkipped):
            raise FrameSkipped(msg) from last
        raise MappingError(msg) from last

    def _observation(
        self, result: Any, stamp: float, timings: dict[str, float], attempt: int, coverage: float
    ) -> Observation:
        true_norm = float("nan")
        if self.true_target is not None:
            now = to_camera(self._current, self.camera_pose)
            true_norm = float(np.linalg.norm(now - self.true_target))
            self.true_error_norms.append(true_norm)
        if self._sim_log is not None:
            line = {
                "k": self._k, "attempts": attempt + 1, "error_norm": float(result.error_norm),
                "true_error_norm": true_norm, "n_retrieved": int(result.n_retrieved),
                "timings_ms": {k: round(v, 3) for k, v in timings.items()},
            }  # fmt: skip
            self._sim_log.write(json.dumps(line) + "\n")
            self._sim_log.flush()
        self._k += 1
        error = result.error_vector
        if self.refiner is not None:
            error = self.refiner(result.tracked_points, error)
        return Observation(result.tracked_points, error, stamp, timings, coverage, result)

    def run_checks(self) -> RunChecks:
        """The mapping checks (:class:`~tcmap_cli.mapping.checks.RunChecks`) for this target.

        The surface-size check is off against a target captured with the camera (a visible
        side, like every observation); on against the simulator's whole mesh or a given file.
        """
        from tcmap_cli.mapping.checks import CONTROL_WORDING, RunChecks

        whole = self.target_view != "camera"
        return RunChecks(self.mapper.target.mesh.area, whole, CONTROL_WORDING,
                         self.perceiver.describe)  # fmt: skip

    def grasps(self, frame: IncrementFrame) -> tuple[Grasp, ...]:
        """Each robot's grasp now, camera frame (:class:`~tcmap_cli.control.prior.GraspSource`).

        The point is the handle's rotation centre (:mod:`.handles`), the axes the robot's
        work-object (or tool) axes seen from the camera; at the poses of the last observation
        (the loop asks between an observation and the next move).
        """
        poses = self._poses_now if self._poses_now is not None else self._poses()
        return self.handles.camera_grasps(poses, frame, self.camera_pose)

    def close(self) -> None:
        """Close ``sim.jsonl``."""
        if self._sim_log is not None:
            self._sim_log.close()

    @classmethod
    def from_scenario(
        cls,
        scenario: str,
        *,
        robots: Sequence[RobotConfig],
        poses: PoseProvider,
        target: str | Path | None = None,
        **kwargs: Any,
    ) -> SimShapeSource:
        """Load a simulator scenario by name or YAML path (and the target mesh, if given).

        Raises
        ------
        ConfigError
            If the scenario is unknown; MeshError/InputError if the target mesh cannot be
            read.
        """
        from tcmap_cli.io import load_mesh
        from tcmap_cli.sim.scenario import load_scenario

        mesh = load_mesh(target) if target is not None else None
        return cls(load_scenario(scenario), robots, poses, target=mesh, **kwargs)
