"""``--sim oracle:SCENARIO``: the ARAP simulator driven by the robots, with ground-truth maps.

No camera, perception or mapper: the tracked points are the simulated mesh's vertices and the
target points the same vertices in the scenario's target configuration, so Π is the identity.
This isolates the control loop on a nonlinear (ARAP) object; the full ``--sim SCENARIO``
(render → perceive → time-consistent map) is ``tcmap_cli.control.sim_source``.

Frames: the robots' world axes (``wobj_in_world``) are taken to be the simulator's world axes
(table z = 0); positions need not coincide. Gripper g (yaml order, or matched by name when the
scenario's gripper names are the robots' names) holds handle g at its rest centroid: the handle
moves rigidly by the TCP's motion since home, ``x' = ΔR (x − c_g) + c_g + Δp`` (Δp in metres).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.control.handles import RobotHandles
from tcmap_cli.control.loop import Observation, PoseProvider
from tcmap_cli.control.prior import Grasp
from tcmap_cli.robot.config import RobotConfig
from tcmap_cli.robot.pose import IncrementFrame, Pose
from tcmap_cli.sim.run import scenario_target, to_camera

__all__ = ["ArapOracleSource"]


class ArapOracleSource:
    """A scenario's ARAP object moved by the robots' true poses; error against its target.

    Parameters
    ----------
    scenario : the simulator's ``Scenario`` (``tcmap_cli.sim.scenario``).
    robots : the robots; as many as the scenario has grippers.
    poses : the robots' true TCP poses now (mm, work-object frames), e.g. from the stubs.
    """

    def __init__(
        self,
        scenario: Any,
        robots: Sequence[RobotConfig],
        poses: PoseProvider,
    ) -> None:
        from tcmap_cli.sim.arap import ArapModel

        self.robots = list(robots)
        self.handles = RobotHandles.match(scenario, self.robots)
        grippers = [scenario.grippers[i] for i in self.handles.order]
        self._poses = poses
        self.camera_pose = np.asarray(scenario.camera_pose, dtype=np.float64)
        self.centres = self.handles.centres  # (G, 3) m, world
        self.model = ArapModel(
            scenario.rest, [g.vertex_ids for g in grippers], floor=scenario.floor
        )
        self.target_world = scenario_target(scenario)  # (n, 3) m, world
        self._current: NDArray[np.float64] | None = None
        self._prev_t: NDArray[np.float64] | None = None
        self._poses_now: dict[str, Pose] | None = None

    def observe(self) -> Observation:
        """Solve ARAP for the robots' poses now; points and error in the camera frame."""
        t0 = time.perf_counter()
        self._poses_now = dict(self._poses())  # also what grasps() reports until the next move
        t = self.handles.transforms(self._poses_now)
        self._current = self.model.solve(t, self._current, self._prev_t)
        self._prev_t = t
        x = to_camera(self._current, self.camera_pose)
        y = to_camera(self.target_world, self.camera_pose)
        ms = 1000 * (time.perf_counter() - t0)
        return Observation(x, (x - y).reshape(-1), time.time(), {"arap": ms})

    def grasps(self, frame: IncrementFrame) -> tuple[Grasp, ...]:
        """Each robot's grasp at the last observation, camera frame (for ``control.prior``).

        As the full simulation's (:class:`~tcmap_cli.control.prior.GraspSource`): the handle's
        rotation centre and the robot's action axes seen from the camera.
        """
        poses = self._poses_now if self._poses_now is not None else self._poses()
        return self.handles.camera_grasps(poses, frame, self.camera_pose)

    def close(self) -> None:
        """Nothing to release."""

    @classmethod
    def from_scenario(
        cls, scenario: str, *, robots: Sequence[RobotConfig], poses: PoseProvider, **_: Any
    ) -> ArapOracleSource:
        """Load a simulator scenario by name or YAML path."""
        from tcmap_cli.sim.scenario import load_scenario

        return cls(load_scenario(scenario), robots, poses)
