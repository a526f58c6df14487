"""Shared check of a simulator's grasps: the rigid prior's model is exact on the handles."""

from collections.abc import Callable, MutableMapping, Sequence

import numpy as np

from tcmap_cli.control.prior import Grasp, rigid_interaction
from tcmap_cli.robot.config import RobotConfig
from tcmap_cli.robot.pose import IncrementFrame, Pose, compose_increment

#: a small action (m, rad): the first order holds to ~1e-7 m
SMALL_ACTION = np.r_[2e-4, -1e-4, 3e-4, 2e-3, 1e-3, -3e-3]


def assert_grasps_move_handles_to_first_order(
    robots: Sequence[RobotConfig],
    poses: MutableMapping[str, Pose],
    grasps: Callable[[IncrementFrame], Sequence[Grasp]],
    handle: Callable[[int], np.ndarray],
    frame: IncrementFrame,
) -> None:
    """An action u of robot g in ``frame`` moves its handle (camera frame) by L₀ u.

    ``poses`` is what the source reads (changed here and restored); ``handle(g)`` gives robot
    g's handle vertices (k, 3) in the camera frame at the poses now.
    """
    for g, r in enumerate(robots):
        before, grasp = handle(g), grasps(frame)[g]
        home = poses[r.name]
        poses[r.name] = compose_increment(home, SMALL_ACTION, frame)
        moved = handle(g) - before
        poses[r.name] = home
        predicted = rigid_interaction(before, grasp) @ SMALL_ACTION
        np.testing.assert_allclose(predicted, moved.ravel(), atol=5e-7)
        assert np.abs(moved).max() > 1e-4  # the action did move the handle
