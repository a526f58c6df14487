"""The robot cell: one link per robot, and the only way motion is sent.

:meth:`RobotCell.plan` turns an action into an absolute target and runs every safety check
(per-step limit with clamp/reject, workspace box with reject/clamp, hard step limit, tool-point
separation); :meth:`RobotCell.execute` sends it, reads the pose back and checks it. A fault on
any robot halts the whole cell: no further motion is sent to any robot.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tcmap_cli.errors import ControlError, RobotLinkError
from tcmap_cli.robot.config import CellConfig, OnExceed, RobotConfig
from tcmap_cli.robot.link import LinkState, RobotLink, TraceSink
from tcmap_cli.robot.pose import (
    IncrementFrame,
    Pose,
    compose_increment,
    increment_between,
    pose_difference,
)
from tcmap_cli.robot.protocol import format_pose_params
from tcmap_cli.robot.safety import (
    check_robot_type,
    check_separation,
    check_speed,
    check_target,
    limit_action,
)

__all__ = ["MovePlan", "RobotCell"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class MovePlan:
    """A checked move of one robot.

    Attributes
    ----------
    robot : robot name.
    u : (6,) float64, the action that will be applied (after the per-step limit), m and rad.
    clamped : whether ``u`` was scaled down from the requested action.
    current : TCP pose before the move (mm, work-object frame).
    target : MoveL target (mm, work-object frame).
    """

    robot: str
    u: NDArray[np.float64]
    clamped: bool
    current: Pose
    target: Pose


class RobotCell:
    """The robots of a :class:`CellConfig`, with their nominal poses.

    The nominal pose of a robot is the last target it reached (checked against the pose read
    back); increments are composed on it, so the 2-decimal pose replies do not accumulate.
    ``increment_frame`` says in which frame an action's increment is given (work object or
    tool).
    """

    def __init__(
        self,
        config: CellConfig,
        trace: TraceSink | None = None,
        *,
        increment_frame: IncrementFrame = IncrementFrame.WOBJ,
    ) -> None:
        self.config = config
        self.increment_frame = increment_frame
        self.links: dict[str, RobotLink] = {
            r.name: RobotLink(r.name, r.host, r.port, r.timeouts, trace) for r in config.robots
        }
        self.nominal: dict[str, Pose] = {}
        self.halted: str | None = None

    def __enter__(self) -> RobotCell:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def n_moves_sent(self) -> int:
        """MoveL requests sent so far, all robots."""
        return sum(link.n_moves_sent for link in self.links.values())

    def halt(self, why: str) -> None:
        """Stop all motion for good (idempotent; the first reason is kept)."""
        if self.halted is None:
            self.halted = why
            log.info("robot cell halted: %s", why)

    def connect(self) -> None:
        """Connect every robot, check its type, set tool, work object, speed and zone, read pose.

        Raises
        ------
        RobotLinkError, ControlError
            On a link fault, a robot of another type, a speed over the cap, or a robot whose
            current TCP is outside its workspace box (nothing is moved).
        """
        safety = self.config.safety
        for r in self.config.robots:
            check_speed(r.speed, safety, r.name)
            link = self.links[r.name]
            link.connect()
            info = link.robot_info()
            check_robot_type(r.robot_type, info.robot_type, f"{r.name} at {r.host}:{r.port}")
            link.set_tool(r.tool)
            link.set_work_object(r.work_object)
            link.set_speed(r.speed.tcp_mm_s, r.speed.ori_deg_s)
            z = r.zone
            link.set_zone(z.fine, z.pzone_tcp_mm, z.pzone_ori_mm, z.zone_ori_deg)
            pose = link.read_pose()
            if not r.workspace.contains(pose.position_mm):
                msg = (
                    f"robot {r.name}: current TCP {np.round(pose.position_mm, 1).tolist()} mm is "
                    "outside its workspace box; move it inside by hand first"
                )
                raise ControlError(msg)
            self.nominal[r.name] = pose

    def plan(self, robot: str, u: ArrayLike) -> MovePlan:
        """Limit an action and turn it into a checked absolute target (nothing is sent).

        Raises
        ------
        ControlError
            If the cell is halted, or the action/target breaks a limit (see
            :mod:`tcmap_cli.robot.safety`).
        """
        if self.halted is not None:
            msg = f"robot cell is halted ({self.halted}): no motion is sent"
            raise ControlError(msg)
        cfg: RobotConfig = self.config.robot(robot)
        if robot not in self.nominal:
            msg = f"robot {robot}: pose unknown (connect first)"
            raise ControlError(msg)
        u_lim, clamped = limit_action(u, cfg.step_limits, robot)
        current = self.nominal[robot]
        target = compose_increment(current, u_lim, self.increment_frame)
        ws = cfg.workspace
        if ws.on_exceed is OnExceed.CLAMP and not ws.contains(target.position_mm):
            u_lim, clamped = self._into_workspace(cfg, current, target, u_lim), True
            target = compose_increment(current, u_lim, self.increment_frame)
        # check exactly what goes on the wire: the request's 3 / 6 decimals
        params, decimals = format_pose_params(target)
        target = Pose.from_values([round(v, d) for v, d in zip(params, decimals, strict=True)])
        check_target(cfg, current, target)
        others = [(self.config.robot(n), p) for n, p in self.nominal.items() if n != robot]
        check_separation(cfg, current, target, others, self.config.safety.min_tool_distance_mm)
        return MovePlan(robot, u_lim, clamped, current, target)

    def _into_workspace(
        self, cfg: RobotConfig, current: Pose, target: Pose, u: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """``u`` with its translation shortened so the target lies in the workspace box.

        The target's position goes to the box's nearest point (``workspace_mm.on_exceed:
        clamp``); the rotation is kept. With the current pose outside the box (moved there by
        hand) the target is checked and refused as with ``reject``.
        """
        if not cfg.workspace.contains(current.position_mm):
            return u
        inside = Pose(cfg.workspace.nearest(target.position_mm), target.quat_wxyz)
        out = np.array(u, dtype=np.float64)
        out[:3] = increment_between(current, inside, self.increment_frame)[:3]
        return out

    def execute(self, plan: MovePlan) -> Pose:
        """Send a planned move, read the pose back and check it; returns the measured pose.

        Any fault halts the cell (and leaves the robot's link UNKNOWN): nothing is re-sent.
        """
        if self.halted is not None:
            msg = f"robot cell is halted ({self.halted}): no motion is sent"
            raise ControlError(msg)
        if self.nominal.get(plan.robot) is not plan.current:
            msg = f"robot {plan.robot}: stale plan (the robot moved since it was planned)"
            raise ControlError(msg)
        link = self.links[plan.robot]
        try:
            link.move_linear(plan.target)
            measured = link.read_pose()
        except RobotLinkError as err:
            self.halt(str(err))
            raise
        except BaseException:
            self.halt("interrupted")
            raise
        dt, dr = pose_difference(plan.target, measured)
        s = self.config.safety
        if dt > s.pose_tolerance_mm or np.degrees(dr) > s.pose_tolerance_deg:
            msg = (
                f"robot {plan.robot}: reached pose is {dt:.2f} mm / {np.degrees(dr):.2f} deg "
                "from the target; stopping"
            )
            self.halt(msg)
            raise ControlError(msg)
        self.nominal[plan.robot] = plan.target
        return measured

    def poses(self) -> Mapping[str, Pose]:
        """Nominal TCP poses by robot (mm, work-object frames)."""
        return dict(self.nominal)

    def close(self) -> None:
        """Close every link (99 where idle and healthy; just the socket otherwise)."""
        for link in self.links.values():
            if link.state is not LinkState.CLOSED:
                link.close()
