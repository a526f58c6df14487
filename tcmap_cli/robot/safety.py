"""Safety checks run on the PC before anything is sent to a robot (pure functions).

Every refusal raises :class:`~tcmap_cli.errors.ControlError` naming the robot and the limit.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tcmap_cli.errors import ControlError
from tcmap_cli.robot.config import OnExceed, RobotConfig, SafetyConfig, SpeedConfig, StepLimits
from tcmap_cli.robot.pose import Pose, pose_difference

__all__ = [
    "check_robot_type",
    "check_separation",
    "check_speed",
    "check_target",
    "limit_action",
    "segment_point_distance",
]


def limit_action(
    u: ArrayLike, limits: StepLimits, robot: str = "robot"
) -> tuple[NDArray[np.float64], bool]:
    """Apply the per-step limits to an action.

    Parameters
    ----------
    u : (6,) float, ``(Δt m, Δr rad)``.
    limits : the robot's step limits.
    robot : name used in messages.

    Returns
    -------
    u : (6,) float64, the action, with its translation and rotation parts each scaled down to
        their soft limit if ``on_exceed`` is ``clamp``.
    clamped : whether any part was scaled.

    Raises
    ------
    ControlError
        If the action is not 6 finite numbers, or exceeds a soft limit with ``on_exceed`` =
        ``reject``.
    """
    u = np.array(u, dtype=np.float64).reshape(-1)
    if u.shape != (6,) or not np.isfinite(u).all():
        msg = f"robot {robot}: action must be 6 finite numbers, got {u.tolist()}"
        raise ControlError(msg)
    t_mm = 1000.0 * float(np.linalg.norm(u[:3]))
    r_deg = math.degrees(float(np.linalg.norm(u[3:])))
    over_t = t_mm > limits.translation_mm
    over_r = r_deg > limits.rotation_deg
    if not (over_t or over_r):
        return u, False
    if limits.on_exceed is OnExceed.REJECT:
        msg = (
            f"robot {robot}: action of {t_mm:.2f} mm / {r_deg:.2f} deg exceeds the step limit "
            f"{limits.translation_mm:g} mm / {limits.rotation_deg:g} deg (on_exceed: reject)"
        )
        raise ControlError(msg)
    if over_t:
        u[:3] *= limits.translation_mm / t_mm
    if over_r:
        u[3:] *= limits.rotation_deg / r_deg
    return u, True


def check_target(robot: RobotConfig, current: Pose, target: Pose) -> None:
    """Refuse a target outside the workspace box or a step over the hard limits.

    Parameters
    ----------
    robot : the robot's configuration (workspace box and hard limits, work-object frame).
    current : the TCP pose now (mm, work-object frame).
    target : the MoveL target (mm, work-object frame).
    """
    ws = robot.workspace
    if not ws.contains(target.position_mm):
        p = ", ".join(f"{v:.1f}" for v in target.position_mm)
        msg = (
            f"robot {robot.name}: target [{p}] mm is outside the workspace box "
            f"{ws.min_mm.tolist()}..{ws.max_mm.tolist()} mm"
        )
        raise ControlError(msg)
    dt, dr = pose_difference(current, target)
    lim = robot.step_limits
    if dt > lim.hard_translation_mm or math.degrees(dr) > lim.hard_rotation_deg:
        msg = (
            f"robot {robot.name}: step of {dt:.2f} mm / {math.degrees(dr):.2f} deg exceeds the "
            f"hard limit {lim.hard_translation_mm:g} mm / {lim.hard_rotation_deg:g} deg"
        )
        raise ControlError(msg)


def segment_point_distance(a: ArrayLike, b: ArrayLike, p: ArrayLike) -> float:
    """Smallest distance between the segment a–b and the point p (all (3,), same unit)."""
    a, b, p = (np.asarray(x, dtype=np.float64) for x in (a, b, p))
    ab = b - a
    denom = float(ab @ ab)
    s = 0.0 if denom == 0.0 else float(np.clip((p - a) @ ab / denom, 0.0, 1.0))
    return float(np.linalg.norm(a + s * ab - p))


def check_separation(
    robot: RobotConfig,
    current: Pose,
    target: Pose,
    others: Iterable[tuple[RobotConfig, Pose]],
    min_distance_mm: float,
) -> None:
    """Refuse a move whose TCP path passes too close to another robot's tool point.

    The path of a MoveL is the straight segment current → target; the other robots stand still
    (grippers act in turn), so the check is segment-to-point against ``min_distance_mm``.

    Tool points are compared in the world frame (``wobj_in_world`` of each robot).
    """
    a = robot.tool_point_world(current)
    b = robot.tool_point_world(target)
    for other, pose in others:
        q = other.tool_point_world(pose)
        d = segment_point_distance(a, b, q)
        if d < min_distance_mm:
            msg = (
                f"robot {robot.name}: move would bring its tool point {d:.1f} mm from "
                f"{other.name}'s, below safety.min_tool_distance_mm = {min_distance_mm:g}"
            )
            raise ControlError(msg)


def check_speed(speed: SpeedConfig, safety: SafetyConfig, robot: str = "robot") -> None:
    """Refuse a speed over the caps."""
    if speed.tcp_mm_s > safety.max_tcp_speed_mm_s or speed.ori_deg_s > safety.max_ori_speed_deg_s:
        msg = (
            f"robot {robot}: speed {speed.tcp_mm_s:g} mm/s / {speed.ori_deg_s:g} deg/s is over "
            f"the cap {safety.max_tcp_speed_mm_s:g} mm/s / {safety.max_ori_speed_deg_s:g} deg/s"
        )
        raise ControlError(msg)


#: "IRB 120-3/0.6" → model "120", variant "3/0.6" (code 98's type; the "IRB" is optional).
_ROBOT_TYPE = re.compile(r"^\s*(?:IRB)?\s*([0-9]+[A-Z]*)\s*(?:-\s*(\S+))?\s*$", re.IGNORECASE)


def check_robot_type(expected: str, reported: str, robot: str = "robot") -> None:
    """Refuse a robot whose reported type (code 98) is not the expected model.

    The model must match exactly: ``120`` (or ``IRB 120``) accepts ``IRB 120-3/0.6`` but not
    ``IRB 1200-5/0.9`` nor ``IRB 120T-3/0.6``; an expected type with a variant
    (``120-3/0.6``) must match the variant too. Case and spaces are ignored.

    Raises
    ------
    ControlError
        If either type cannot be read as ``[IRB] MODEL[-VARIANT]`` or they differ.
    """
    want, got = _ROBOT_TYPE.match(expected), _ROBOT_TYPE.match(reported)
    ok = want is not None and got is not None
    if ok and want is not None and got is not None:
        ok = want[1].upper() == got[1].upper()
        if want[2] is not None:
            ok = ok and (got[2] or "").upper() == want[2].upper()
    if not ok:
        msg = f"robot {robot} reports type {reported!r}, expected {expected!r}"
        raise ControlError(msg)
