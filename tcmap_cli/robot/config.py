"""The robot side of ``irb120.yaml``: the robots and the cell's safety limits, validated.

Every value is checked when the file is loaded, with an error that names the file and the key
(``irb120.yaml: robots[1].step_limits.translation_mm: must be > 0, got -1``). Unknown keys are
errors too: a typo in a safety limit must not silently fall back to a default. The control
options of the same file are read by :mod:`tcmap_cli.control.config` on top of this module.
"""

from __future__ import annotations

import enum
import ipaddress
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import ConfigError, ControlError
from tcmap_cli.io.config import ConfigNode
from tcmap_cli.robot.link import LinkTimeouts
from tcmap_cli.robot.pose import Pose

__all__ = [
    "HARD_SPEED_CAP_MM_S",
    "CellConfig",
    "ConfigNode",
    "OnExceed",
    "RobotConfig",
    "SafetyConfig",
    "SpeedConfig",
    "StepLimits",
    "Workspace",
    "ZoneConfig",
    "is_loopback",
    "parse_cell",
]

#: no yaml may raise the TCP speed cap above this (mm/s): shape control is slow by nature.
HARD_SPEED_CAP_MM_S = 250.0
#: same for the orientation speed (deg/s).
HARD_ORI_SPEED_CAP_DEG_S = 90.0


class OnExceed(enum.Enum):
    """What to do with an action beyond the per-step limit: scale it down, or refuse it."""

    CLAMP = "clamp"
    REJECT = "reject"


@dataclass(frozen=True)
class SpeedConfig:
    """MoveL speed: TCP (mm/s) and orientation (deg/s)."""

    tcp_mm_s: float
    ori_deg_s: float


@dataclass(frozen=True)
class ZoneConfig:
    """MoveL zone: a fine point, or the three zone radii (mm, mm, deg)."""

    fine: bool = True
    pzone_tcp_mm: float = 0.0
    pzone_ori_mm: float = 0.0
    zone_ori_deg: float = 0.0


@dataclass(frozen=True, eq=False)
class Workspace:
    """Axis-aligned box for the TCP, mm, in the robot's work-object frame.

    Attributes
    ----------
    min_mm, max_mm : (3,) float64, mm, work-object frame; min < max on every axis.
    on_exceed : a target outside the box is refused (``reject``, the default: the run stops)
        or its position is moved to the nearest point of the box (``clamp``: the action loses
        the part that would leave it, e.g. a floor at the table's height stops every push
        into the table while the loop goes on).
    """

    min_mm: NDArray[np.float64]
    max_mm: NDArray[np.float64]
    on_exceed: OnExceed = OnExceed.REJECT

    def contains(self, point_mm: NDArray[np.float64]) -> bool:
        """Whether a (3,) point (mm, work-object frame) lies inside the box (borders included)."""
        p = np.asarray(point_mm, dtype=np.float64)
        return bool(np.all(p >= self.min_mm) and np.all(p <= self.max_mm))

    def nearest(self, point_mm: NDArray[np.float64]) -> NDArray[np.float64]:
        """(3,) float64 mm: the point of the box nearest a (3,) point (itself if inside)."""
        return np.clip(np.asarray(point_mm, dtype=np.float64), self.min_mm, self.max_mm)


@dataclass(frozen=True)
class StepLimits:
    """Per-step limits of one action.

    ``translation_mm`` / ``rotation_deg``: the soft limit; beyond it the action is scaled down
    (``on_exceed = clamp``) or refused (``reject``). ``hard_translation_mm`` /
    ``hard_rotation_deg``: beyond these, any target is refused whatever ``on_exceed`` says.
    """

    translation_mm: float
    rotation_deg: float
    on_exceed: OnExceed
    hard_translation_mm: float
    hard_rotation_deg: float


@dataclass(frozen=True)
class RobotConfig:
    """One robot: address, expected type, frames, motion settings and limits."""

    name: str
    host: str
    port: int
    robot_type: str
    tool: Pose
    work_object: Pose
    wobj_in_world: Pose
    home: Pose
    speed: SpeedConfig
    zone: ZoneConfig
    workspace: Workspace
    step_limits: StepLimits
    timeouts: LinkTimeouts

    def tool_point_world(self, pose: Pose) -> NDArray[np.float64]:
        """(3,) float64 mm: a TCP position given in this robot's work-object frame, in world."""
        return self.wobj_in_world.rotate(pose.position_mm) + self.wobj_in_world.position_mm


@dataclass(frozen=True)
class SafetyConfig:
    """Cell-wide limits: tool-point separation and speed caps; pose check tolerances."""

    min_tool_distance_mm: float
    max_tcp_speed_mm_s: float
    max_ori_speed_deg_s: float
    pose_tolerance_mm: float = 0.5
    pose_tolerance_deg: float = 0.5


@dataclass(frozen=True)
class CellConfig:
    """The robots of a cell and its safety limits (the robot side of an ``irb120.yaml``)."""

    path: Path
    robots: tuple[RobotConfig, ...]
    safety: SafetyConfig

    def robot(self, name: str) -> RobotConfig:
        """Return the robot called ``name``."""
        for r in self.robots:
            if r.name == name:
                return r
        msg = f"{self.path}: no robot named {name!r}"
        raise ConfigError(msg)


# ---------------------------------------------------------------------------------------------


def _pose(node: ConfigNode, name: str, default: Any = ...) -> Pose:
    """A pose ``{position_mm, quaternion_wxyz}`` under ``name``."""
    if not node.has(name) and default is not ...:
        return default
    child = node.child(name)
    p = child.vec("position_mm", 3)
    q = child.vec("quaternion_wxyz", 4)
    child.done()
    try:
        return Pose(p, q)
    except ControlError as err:
        raise node.err(name, str(err)) from err


def _robot(node: ConfigNode, safety: SafetyConfig) -> RobotConfig:
    name = node.string("name")
    host = node.string("host")
    port = node.integer("port", ge=0)
    if port > 65535:
        raise node.err("port", f"must be <= 65535, got {port}")
    sp = node.child("speed")
    speed = SpeedConfig(sp.num("tcp_mm_s", gt=0), sp.num("ori_deg_s", gt=0))
    sp.done()
    if speed.tcp_mm_s > safety.max_tcp_speed_mm_s:
        msg = f"{speed.tcp_mm_s:g} mm/s is over the cap safety.max_tcp_speed_mm_s"
        raise sp.err("tcp_mm_s", f"{msg} = {safety.max_tcp_speed_mm_s:g}")
    if speed.ori_deg_s > safety.max_ori_speed_deg_s:
        msg = f"{speed.ori_deg_s:g} deg/s is over the cap safety.max_ori_speed_deg_s"
        raise sp.err("ori_deg_s", f"{msg} = {safety.max_ori_speed_deg_s:g}")
    z = node.get("zone", "fine")
    if z == "fine":
        zone = ZoneConfig()
    else:
        zn = node.child("zone")
        zone = ZoneConfig(
            False, zn.num("pzone_tcp_mm", ge=0), zn.num("pzone_ori_mm", ge=0),
            zn.num("zone_ori_deg", ge=0),
        )  # fmt: skip
        zn.done()
    ws = node.child("workspace_mm")
    lo, hi = ws.vec("min", 3), ws.vec("max", 3)
    ws_exceed = OnExceed(ws.choice("on_exceed", ["clamp", "reject"], "reject"))
    ws.done()
    if not np.all(lo < hi):
        raise ws.err("min", f"must be below max on every axis, got {lo.tolist()} / {hi.tolist()}")
    sl = node.child("step_limits")
    limits = StepLimits(
        sl.num("translation_mm", gt=0), sl.num("rotation_deg", gt=0),
        OnExceed(sl.choice("on_exceed", ["clamp", "reject"], "clamp")),
        sl.num("hard_translation_mm", gt=0), sl.num("hard_rotation_deg", gt=0),
    )  # fmt: skip
    if limits.hard_translation_mm < limits.translation_mm:
        raise sl.err("hard_translation_mm", "must be >= translation_mm")
    if limits.hard_rotation_deg < limits.rotation_deg:
        raise sl.err("hard_rotation_deg", "must be >= rotation_deg")
    sl.done()
    to = node.child("timeouts_s", {})
    d = LinkTimeouts()  # the defaults are the dataclass's
    timeouts = LinkTimeouts(
        to.num("connect", d.connect_s, gt=0), to.num("reply", d.reply_s, gt=0),
        to.num("motion", d.motion_s, gt=0), to.num("settle", d.settle_s, gt=0),
    )  # fmt: skip
    to.done()
    home = _pose(node, "home")
    workspace = Workspace(lo, hi, ws_exceed)
    if not workspace.contains(home.position_mm):
        raise node.err("home", f"{home.position_mm.tolist()} mm is outside workspace_mm")
    cfg = RobotConfig(
        name=name, host=host, port=port, robot_type=node.string("robot_type"),
        tool=_pose(node, "tool", Pose.identity()),
        work_object=_pose(node, "work_object", Pose.identity()),
        wobj_in_world=_pose(node, "wobj_in_world", Pose.identity()), home=home, speed=speed,
        zone=zone, workspace=workspace, step_limits=limits, timeouts=timeouts,
    )  # fmt: skip
    node.done()
    return cfg


def parse_cell(top: ConfigNode) -> tuple[tuple[RobotConfig, ...], SafetyConfig]:
    """Read and check the ``safety`` and ``robots`` keys of a config's top level.

    Raises
    ------
    ConfigError
        If a value is missing, malformed or unsafe, robot names or addresses repeat, or two
        homes are closer than ``safety.min_tool_distance_mm``; the message names the file and
        the key.
    """
    sn = top.child("safety")
    safety = SafetyConfig(
        min_tool_distance_mm=sn.num("min_tool_distance_mm", ge=0),
        max_tcp_speed_mm_s=sn.num("max_tcp_speed_mm_s", gt=0),
        max_ori_speed_deg_s=sn.num("max_ori_speed_deg_s", gt=0),
        pose_tolerance_mm=sn.num("pose_tolerance_mm", SafetyConfig.pose_tolerance_mm, gt=0),
        pose_tolerance_deg=sn.num("pose_tolerance_deg", SafetyConfig.pose_tolerance_deg, gt=0),
    )
    if safety.max_tcp_speed_mm_s > HARD_SPEED_CAP_MM_S:
        raise sn.err("max_tcp_speed_mm_s", f"must be <= {HARD_SPEED_CAP_MM_S:g} (tcmap's ceiling)")
    if safety.max_ori_speed_deg_s > HARD_ORI_SPEED_CAP_DEG_S:
        raise sn.err(
            "max_ori_speed_deg_s", f"must be <= {HARD_ORI_SPEED_CAP_DEG_S:g} (tcmap's ceiling)"
        )
    sn.done()
    raw = top.get("robots")
    if not isinstance(raw, list) or not raw:
        raise top.err("robots", "must be a non-empty list of robots")
    robots = tuple(
        _robot(ConfigNode(top.file, f"robots[{i}]", r), safety) for i, r in enumerate(raw)
    )
    names = [r.name for r in robots]
    if len(set(names)) != len(names):
        raise top.err("robots", f"robot names must be unique, got {names}")
    addrs = [(r.host, r.port) for r in robots if r.port != 0]
    if len(set(addrs)) != len(addrs):
        raise top.err("robots", "two robots share a host and port")
    for i, a in enumerate(robots):
        for b in robots[i + 1 :]:
            d = float(np.linalg.norm(a.tool_point_world(a.home) - b.tool_point_world(b.home)))
            if d < safety.min_tool_distance_mm:
                msg = (
                    f"homes of {a.name} and {b.name} are {d:.1f} mm apart, below "
                    f"safety.min_tool_distance_mm = {safety.min_tool_distance_mm:g}"
                )
                raise top.err("robots", msg)
    return robots, safety


def is_loopback(host: str) -> bool:
    """Whether ``host`` is a loopback address (stubs only listen there)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
