"""Robot poses as the ABB controller speaks them, and increments composed on the PC.

A :class:`Pose` is what open_abb's ``MoveL`` takes and ``CRobT`` reports: the tool centre point
(TCP) in the work-object frame, position in **millimetres** and orientation as a unit quaternion
in ABB order ``(q1, q2, q3, q4) = (w, x, y, z)``. The control law works in metres and radians;
:func:`compose_increment` converts.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from tcmap_cli.errors import ControlError

__all__ = [
    "IncrementFrame", "Pose", "compose_increment", "increment_between", "mean_pose",
    "pose_difference",
]  # fmt: skip

#: a quaternion whose norm is further than this from 1 is refused (3-decimal replies are
#: within ~2e-3 of unit; anything worse is a corrupt value, not rounding).
QUAT_NORM_TOL = 5e-3


class IncrementFrame(enum.Enum):
    """Frame in which an action ``(Δt, Δr)`` is expressed.

    ``WOBJ``: p′ = p + Δt, R′ = exp([Δr]×)·R (work-object axes, the paper's convention).
    ``TOOL``: p′ = p + R·Δt, R′ = R·exp([Δr]×) (tool axes).
    """

    WOBJ = "wobj"
    TOOL = "tool"


@dataclass(frozen=True, eq=False)
class Pose:
    """A TCP pose in the work-object frame.

    Attributes
    ----------
    position_mm : (3,) float64, millimetres, work-object frame.
    quat_wxyz : (4,) float64, unit quaternion (w, x, y, z), canonical sign w ≥ 0.

    Raises
    ------
    ControlError
        On wrong shapes, NaN/inf values, or a quaternion norm off 1 by more than 5e-3.
    """

    position_mm: NDArray[np.float64]
    quat_wxyz: NDArray[np.float64]

    def __post_init__(self) -> None:
        p = np.array(self.position_mm, dtype=np.float64).reshape(-1)
        q = np.array(self.quat_wxyz, dtype=np.float64).reshape(-1)
        if p.shape != (3,) or q.shape != (4,):
            msg = f"pose needs 3 position and 4 quaternion values, got {p.size} and {q.size}"
            raise ControlError(msg)
        if not (np.isfinite(p).all() and np.isfinite(q).all()):
            msg = f"pose has NaN or infinite values: {p.tolist()} {q.tolist()}"
            raise ControlError(msg)
        n = float(np.linalg.norm(q))
        if abs(n - 1.0) > QUAT_NORM_TOL:
            msg = f"quaternion {q.tolist()} is not a unit quaternion (norm {n:.4f})"
            raise ControlError(msg)
        q = q / n
        if q[0] < 0:
            q = -q
        p.setflags(write=False)
        q.setflags(write=False)
        object.__setattr__(self, "position_mm", p)
        object.__setattr__(self, "quat_wxyz", q)

    @classmethod
    def from_values(cls, values: ArrayLike) -> Pose:
        """From 7 numbers ``x y z q1 q2 q3 q4`` (mm, ABB quaternion order)."""
        v = np.asarray(values, dtype=np.float64).reshape(-1)
        if v.size != 7:
            msg = f"a pose needs 7 values (x y z q1 q2 q3 q4), got {v.size}"
            raise ControlError(msg)
        return cls(v[:3], v[3:])

    @classmethod
    def from_rotation(cls, position_mm: ArrayLike, rotation: Rotation) -> Pose:
        """From a position (mm) and a scipy rotation."""
        return cls(np.asarray(position_mm, dtype=np.float64), rotation.as_quat(scalar_first=True))

    @classmethod
    def identity(cls) -> Pose:
        """Zero position, identity orientation."""
        return cls(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))

    @property
    def rotation(self) -> Rotation:
        """Orientation as a scipy :class:`~scipy.spatial.transform.Rotation`."""
        return Rotation.from_quat(self.quat_wxyz, scalar_first=True)

    @property
    def values(self) -> NDArray[np.float64]:
        """(7,) float64: x y z (mm) q1 q2 q3 q4."""
        return np.concatenate([self.position_mm, self.quat_wxyz])

    def rotate(self, v: ArrayLike) -> NDArray[np.float64]:
        """(3,) float64: the vector ``v`` turned by this pose's orientation (no translation)."""
        return _quat_rotate(self.quat_wxyz, np.asarray(v, dtype=np.float64).reshape(3))

    def matrix(self) -> NDArray[np.float64]:
        """(4, 4) float64 homogeneous transform, translation in mm."""
        t = np.eye(4)
        t[:3, :3] = _quat_matrix(self.quat_wxyz)
        t[:3, 3] = self.position_mm
        return t

    @classmethod
    def from_matrix(cls, t: ArrayLike) -> Pose:
        """From a (4, 4) homogeneous transform with translation in mm."""
        m = np.asarray(t, dtype=np.float64)
        return cls.from_rotation(m[:3, 3], Rotation.from_matrix(m[:3, :3]))

    def __mul__(self, other: Pose) -> Pose:
        """Composition ``self ∘ other`` (other expressed in self's frame)."""
        q = self.quat_wxyz
        return Pose(
            self.position_mm + _quat_rotate(q, other.position_mm), _quat_mul(q, other.quat_wxyz)
        )

    def inverse(self) -> Pose:
        """Return the inverse transform."""
        conj = self.quat_wxyz * _CONJ
        return Pose(-_quat_rotate(conj, self.position_mm), conj)

    def __repr__(self) -> str:
        p = ", ".join(f"{v:.3f}" for v in self.position_mm)
        q = ", ".join(f"{v:.5f}" for v in self.quat_wxyz)
        return f"Pose(position_mm=[{p}], quat_wxyz=[{q}])"


def compose_increment(
    pose: Pose, u: ArrayLike, frame: IncrementFrame = IncrementFrame.WOBJ
) -> Pose:
    """Absolute target from a pose and a 6-DoF increment (composed on the PC).

    Parameters
    ----------
    pose : the current (nominal) TCP pose, mm, work-object frame.
    u : (6,) float, ``(Δt, Δr)``: translation in **metres**, Rodrigues rotation vector in radians.
    frame : axes in which ``u`` is expressed (see :class:`IncrementFrame`).

    Returns
    -------
    Pose
        p′ = p + Δt, R′ = exp([Δr]×)·R for ``WOBJ``; p′ = p + R·Δt, R′ = R·exp([Δr]×) for ``TOOL``.
    """
    u = np.asarray(u, dtype=np.float64).reshape(-1)
    if u.shape != (6,) or not np.isfinite(u).all():
        msg = f"an action must be 6 finite numbers (Δt m, Δr rad), got {u.tolist()}"
        raise ControlError(msg)
    dt_mm = 1000.0 * u[:3]
    d_rot = _rotvec_quat(u[3:])
    q = pose.quat_wxyz
    if frame is IncrementFrame.WOBJ:
        return Pose(pose.position_mm + dt_mm, _quat_mul(d_rot, q))
    return Pose(pose.position_mm + _quat_rotate(q, dt_mm), _quat_mul(q, d_rot))


def increment_between(
    a: Pose, b: Pose, frame: IncrementFrame = IncrementFrame.WOBJ
) -> NDArray[np.float64]:
    """(6,) float64 ``(Δt m, Δr rad)``: the increment that takes pose ``a`` to pose ``b``.

    Both poses mm, work-object frame; the increment in ``frame``'s axes, the inverse of
    :func:`compose_increment` (``compose_increment(a, increment_between(a, b, f), f)`` is b).
    """
    d_mm = b.position_mm - a.position_mm
    if frame is IncrementFrame.WOBJ:
        turn = b.rotation * a.rotation.inv()
    else:
        d_mm = a.rotation.inv().apply(d_mm)
        turn = a.rotation.inv() * b.rotation
    return np.concatenate([d_mm / 1000.0, turn.as_rotvec()])


def mean_pose(poses: Sequence[Pose]) -> Pose:
    """The mean of ``poses``: positions averaged, orientations by scipy's quaternion mean.

    The mean of poses inside a box is inside it (the box is convex). Raises ControlError on
    an empty sequence.
    """
    if not poses:
        raise ControlError("the mean of no poses")
    rot = Rotation.concatenate([p.rotation for p in poses]).mean()
    return Pose.from_rotation(np.mean([p.position_mm for p in poses], axis=0), rot)


def pose_difference(a: Pose, b: Pose) -> tuple[float, float]:
    """Distance between two poses: (translation mm, rotation angle rad) of ``a⁻¹·b``."""
    dt = float(np.linalg.norm(b.position_mm - a.position_mm))
    d = _quat_mul(a.quat_wxyz * _CONJ, b.quat_wxyz)
    dr = 2.0 * float(np.arctan2(np.linalg.norm(d[1:]), abs(d[0])))
    return dt, dr


# Unit quaternions (w, x, y, z) in plain numpy: the loop composes and checks a few poses per
# move, and scipy's Rotation costs ~50 µs per object (most of a stub round trip).

_CONJ = np.array([1.0, -1.0, -1.0, -1.0])


def _quat_mul(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Hamilton product ``a ⊗ b`` (rotation b first, then a)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])  # fmt: skip


def _quat_rotate(q: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """(3,) ``v`` rotated by the unit quaternion ``q``."""
    w, x, y, z = q
    vx, vy, vz = v
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return np.array([
        vx + w * tx + y * tz - z * ty,
        vy + w * ty + z * tx - x * tz,
        vz + w * tz + x * ty - y * tx,
    ])  # fmt: skip


def _quat_matrix(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """(3, 3) rotation matrix of the unit quaternion ``q``."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def _rotvec_quat(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternion of a rotation vector (axis × angle, rad)."""
    angle = float(np.linalg.norm(r))
    half = 0.5 * angle
    # sin(θ/2)/θ, with its series near 0
    k = np.sin(half) / angle if angle > 1e-8 else 0.5 - angle * angle / 48.0
    return np.array([np.cos(half), *(k * r)])
