"""Robots holding a simulated object: gripper g's TCP motion moves the scenario's handle g.

Shared by the simulation sources (:mod:`.oracle_source`, :mod:`.sim_source`). Frames: the
robots' world axes (``wobj_in_world``) are taken to be the simulator's world axes (table z = 0);
positions need not coincide. Gripper g (yaml order, or matched by name when the scenario's
gripper names are the robots' names) holds handle g at its rest centroid ``c_g``: the handle
moves rigidly by the TCP's motion since home, ``x' = ΔR (x − c_g) + c_g + Δp`` with
``ΔR = R_now R_home⁻¹`` and ``Δp = p_now − p_home`` (world, metres).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.control.prior import Grasp
from tcmap_cli.errors import ConfigError
from tcmap_cli.robot.config import RobotConfig
from tcmap_cli.robot.pose import IncrementFrame, Pose
from tcmap_cli.sim.run import to_camera

__all__ = ["RobotHandles"]


@dataclass(frozen=True, eq=False)
class RobotHandles:
    """Which scenario gripper each robot plays, and where the handles' rotation centres are.

    Attributes
    ----------
    robots : the robots, yaml order.
    order : (G,) int64: ``order[g]`` is the index in ``scenario.grippers`` of robot g's handle.
    centres : (G, 3) float64, metres, world frame: rest centroid of robot g's handle.
    homes_world : robot g's TCP pose at home, world frame (mm).
    """

    robots: tuple[RobotConfig, ...]
    order: NDArray[np.int64]
    centres: NDArray[np.float64]
    homes_world: tuple[Pose, ...]

    @classmethod
    def match(cls, scenario: Any, robots: Sequence[RobotConfig]) -> RobotHandles:
        """Assign the scenario's grippers to the robots (by name if the names agree, else order).

        Raises
        ------
        ConfigError
            If the scenario has another number of grippers than the yaml has robots.
        """
        grippers = list(scenario.grippers)
        robots = tuple(robots)
        if len(grippers) != len(robots):
            msg = (
                f"scenario {scenario.name!r} has {len(grippers)} grippers, "
                f"the robots yaml {len(robots)} robots"
            )
            raise ConfigError(msg)
        names = [g.name for g in grippers]
        order = list(range(len(grippers)))
        if sorted(names) == sorted(r.name for r in robots):
            order = [names.index(r.name) for r in robots]
        rest = scenario.rest.vertices
        centres = np.array([rest[grippers[i].vertex_ids].mean(axis=0) for i in order])
        homes = tuple(r.wobj_in_world * r.home for r in robots)
        return cls(robots, np.asarray(order, dtype=np.int64), centres, homes)

    def transforms(self, poses: Mapping[str, Pose]) -> NDArray[np.float64]:
        """(G, 4, 4) float64: each handle's rigid motion from rest (world, metres), robot order.

        ``poses``: every robot's TCP pose now, mm, in its work-object frame.
        """
        out = np.broadcast_to(np.eye(4), (len(self.robots), 4, 4)).copy()
        for g, r in enumerate(self.robots):
            now = r.wobj_in_world * poses[r.name]
            home = self.homes_world[g]
            rot = now.matrix()[:3, :3] @ home.matrix()[:3, :3].T  # the turn since home
            d_p = (now.position_mm - home.position_mm) / 1000.0
            c = self.centres[g]
            out[g, :3, :3] = rot  # x' = R (x − c) + c + Δp
            out[g, :3, 3] = c + d_p - rot @ c
        return out

    def grasps(
        self, poses: Mapping[str, Pose], frame: IncrementFrame
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Where the handles are held now and how the robots' actions are turned (world frame).

        Returns
        -------
        points : (G, 3) float64, metres: each handle's rotation centre now, ``c_g + Δp``.
        axes : (G, 3, 3) float64: an action of robot g in ``frame`` (work-object or tool
            axes) times ``axes[g]`` is the same vector in world axes.
        """
        t = self.transforms(poses)
        points = np.einsum("gij,gj->gi", t[:, :3, :3], self.centres) + t[:, :3, 3]
        axes = np.empty((len(self.robots), 3, 3))
        for g, r in enumerate(self.robots):
            axes[g] = r.wobj_in_world.matrix()[:3, :3]
            if frame is IncrementFrame.TOOL:
                axes[g] = axes[g] @ poses[r.name].matrix()[:3, :3]
        return points, axes

    def camera_grasps(
        self, poses: Mapping[str, Pose], frame: IncrementFrame, camera_pose: NDArray[np.float64]
    ) -> tuple[Grasp, ...]:
        """:meth:`grasps` as each robot's :class:`~tcmap_cli.control.prior.Grasp`, camera frame.

        ``camera_pose``: (4, 4) float64, the camera's pose in the world (metres).
        """
        points, axes = self.grasps(poses, frame)
        cam = np.asarray(camera_pose, dtype=np.float64)
        return tuple(
            Grasp(to_camera(p, cam), cam[:3, :3].T @ a) for p, a in zip(points, axes, strict=True)
        )

    def to_scenario_order(self, per_robot: NDArray[np.float64]) -> NDArray[np.float64]:
        """Reorder a (G, ...) array from robot order to the scenario's gripper order."""
        out = np.empty_like(per_robot)
        out[self.order] = per_robot
        return out
