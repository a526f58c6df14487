"""A physical prior for each gripper's interaction matrix: the grasped object moving rigidly.

Not in the paper. Eq. (24) with + γ is ridge regression: it shrinks L̂ towards zero along the
action directions the buffer barely excites. ``control.prior`` (not ``none``) shrinks it towards

    L₀ rows of tracked point i:  w_i [A,  −[x_i − p]× A]          (3, 6)

instead: the motion of x_i if it were rigidly attached to the gripper (A the rotation from the
action's axes to the camera's, p the grasp point, the centre the action turns about; both in
the camera frame, :class:`Grasp`), scaled by w_i, how much of that motion reaches the point.
w_i is a kernel of the point's distance to the grasp, ``exp(−(d_i / ℓ)²)`` with ℓ a fraction of
the object's size (``prior: kernel``, ℓ / size = ``prior_kernel``; ``prior: fit_kernel``, ℓ
chosen to explain the buffer best), or fitted to the buffer per point (``prior: points``: the
scalar that best explains the point's rows of ΔX by the rigid motion). The estimate is then
(:func:`~tcmap_cli.control.law.estimate_interaction`)::

    L̂ = argmin ‖(L U − ΔX) W^½‖² + κ ‖(L − L₀) D‖²,   D = diag(unit)

with κ (``prior_weight``) in exploration steps: κ = 1 weighs the prior like one exploration
step along each action axis; κ → 0 is eq. (24), κ → ∞ the prior alone. Measured in the
simulated loop (``docs/control.md``): ``points`` with κ = 3 is the sample yaml's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.control.law import GripperBuffer
from tcmap_cli.errors import ControlError
from tcmap_cli.robot.pose import IncrementFrame

__all__ = [
    "KERNEL_LENGTHS",
    "PRIORS",
    "Grasp",
    "GraspSource",
    "fit_point_weights",
    "kernel_weights",
    "object_size",
    "rigid_interaction",
    "rigid_prior",
]

#: ``control.prior``: ``none`` (eq. 24 with + γ, the paper); ``kernel`` (w_i the kernel with
#: ℓ = ``prior_kernel`` × the object's size); ``points`` (w_i fitted per point to the buffer);
#: ``fit_kernel`` (the kernel with the length of :data:`KERNEL_LENGTHS` that explains the
#: buffer best).
PRIORS = ("none", "kernel", "points", "fit_kernel")

#: kernel lengths (fractions of the object's size) ``fit_kernel`` chooses from.
KERNEL_LENGTHS = (0.125, 0.25, 0.5, 1.0, 2.0, 4.0)


@dataclass(frozen=True, eq=False)
class Grasp:
    """Where a gripper holds the object, and how its actions' axes sit, now.

    Attributes
    ----------
    point : (3,) float64, metres, camera optical frame: the centre the gripper's rotations
        turn the held part about (the grasp point).
    axes : (3, 3) float64, rotation matrix: an action's translation / rotation vector (the
        increment frame's axes) times ``axes`` is the same vector in the camera frame.
    """

    point: NDArray[np.float64]
    axes: NDArray[np.float64]

    def __post_init__(self) -> None:
        p = np.array(self.point, dtype=np.float64).reshape(-1)
        a = np.array(self.axes, dtype=np.float64)
        if (
            p.shape != (3,)
            or a.shape != (3, 3)
            or not (np.isfinite(p).all() and np.isfinite(a).all())
        ):
            msg = f"a grasp needs a point (3,) and axes (3, 3), got {p.shape} {a.shape}"
            raise ControlError(msg)
        p.setflags(write=False)
        a.setflags(write=False)
        object.__setattr__(self, "point", p)
        object.__setattr__(self, "axes", a)


@runtime_checkable
class GraspSource(Protocol):
    """A shape source that knows where the grippers hold the object (e.g. the simulator)."""

    def grasps(self, frame: IncrementFrame) -> Sequence[Grasp] | None:
        """Every gripper's :class:`Grasp` now, in the robots' order, for actions in ``frame``.

        None when this source does not know them (e.g. a wrapper around one that does not).
        """
        ...


def _cross_matrices(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """(M, 3, 3): ``[v_i]×`` for each row of ``v`` (M, 3)."""
    out = np.zeros((v.shape[0], 3, 3))
    out[:, 0, 1], out[:, 0, 2] = -v[:, 2], v[:, 1]
    out[:, 1, 0], out[:, 1, 2] = v[:, 2], -v[:, 0]
    out[:, 2, 0], out[:, 2, 1] = -v[:, 1], v[:, 0]
    return out


def rigid_interaction(points: NDArray[np.float64], grasp: Grasp) -> NDArray[np.float64]:
    """(3M, 6) float64: the tracked points' motion per action if rigidly held by the gripper.

    ``points``: (M, 3) metres, camera frame. Row block i is ``[A, −[x_i − p]× A]``: a
    translation t moves the point by A t, a rotation vector r about the grasp point by
    (A r) × (x_i − p).
    """
    x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    a = grasp.axes
    rot = -_cross_matrices(x - grasp.point) @ a  # (M, 3, 3)
    trans = np.broadcast_to(a, rot.shape)
    return np.concatenate([trans, rot], axis=2).reshape(-1, 6)


def object_size(points: NDArray[np.float64]) -> float:
    """RMS distance of the tracked points (M, 3) from their centroid, metres."""
    x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return float(np.sqrt(np.mean(np.sum((x - x.mean(axis=0)) ** 2, axis=1))))


def kernel_weights(points: NDArray[np.float64], grasp: Grasp, length: float) -> NDArray[np.float64]:
    """(M,) ``exp(−(d_i / length)²)``, d_i the distance of point i (M, 3) to the grasp (m)."""
    if not length > 0:
        msg = f"the prior's kernel length must be > 0, got {length}"
        raise ControlError(msg)
    d = np.linalg.norm(np.asarray(points, dtype=np.float64).reshape(-1, 3) - grasp.point, axis=1)
    return np.asarray(np.exp(-((d / length) ** 2)), dtype=np.float64)


def fit_point_weights(
    buffer: GripperBuffer, rigid: NDArray[np.float64], column_weights: NDArray[np.float64]
) -> NDArray[np.float64]:
    """(M,) per point the scalar w_i in [0, 1] that best explains ΔX by ``w_i`` × the rigid motion.

    ``rigid``: (3M, 6) from :func:`rigid_interaction`; ``column_weights``: (B,) the buffer
    columns' weights (the forgetting's). Least squares over the buffer's columns, clipped.
    """
    den, num = _point_moments(buffer, rigid, column_weights)
    w = np.divide(num, den, out=np.zeros_like(num), where=den > 0)
    return np.asarray(np.clip(w, 0.0, 1.0), dtype=np.float64)


def _point_moments(
    buffer: GripperBuffer, rigid: NDArray[np.float64], column_weights: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(M,) ``Σ_b c_b ‖R_i u_b‖²`` and (M,) ``Σ_b c_b ⟨R_i u_b, Δx_ib⟩`` (R_i point i's rigid rows)."""
    pred = (rigid @ buffer.actions).reshape(-1, 3, buffer.size)  # (M, 3, B)
    seen = buffer.deltas.reshape(-1, 3, buffer.size)
    den = np.einsum("mkb,mkb,b->m", pred, pred, column_weights)
    num = np.einsum("mkb,mkb,b->m", pred, seen, column_weights)
    return den, num


def rigid_prior(
    mode: str,
    points: NDArray[np.float64],
    grasp: Grasp,
    *,
    kernel: float,
    size: float,
    buffer: GripperBuffer,
    column_weights: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """(3M, 6) L₀: the rigid motion of the points (M, 3) scaled by their weights.

    ``mode`` (:data:`PRIORS` but ``none``): ``kernel``, weights
    ``exp(−(d / (kernel · size))²)`` (``size`` metres, e.g. :func:`object_size` at the start);
    ``points``, weights fitted to ``buffer`` (:func:`fit_point_weights`); ``fit_kernel``, the
    kernel whose length (× ``size``, from :data:`KERNEL_LENGTHS`) leaves the least residual on
    the buffer. ``column_weights`` (B,): the buffer columns' weights (default all 1).
    """
    rigid = rigid_interaction(points, grasp)
    cw = np.ones(buffer.size) if column_weights is None else column_weights
    if mode == "points":
        return np.asarray(rigid * np.repeat(fit_point_weights(buffer, rigid, cw), 3)[:, None])
    if mode == "kernel":
        lengths: tuple[float, ...] = (kernel,)
    elif mode == "fit_kernel":
        lengths = KERNEL_LENGTHS
    else:
        msg = f"unknown prior {mode!r} (expected one of {', '.join(PRIORS[1:])})"
        raise ControlError(msg)
    if len(lengths) == 1:
        w = kernel_weights(points, grasp, lengths[0] * size)
    else:  # the buffer's residual Σ_i Σ_b c_b ‖w_i R_i u_b − Δx_ib‖², up to a constant
        den, num = _point_moments(buffer, rigid, cw)
        ws = [kernel_weights(points, grasp, length * size) for length in lengths]
        w = min(ws, key=lambda v: float(np.sum(v**2 * den - 2 * v * num)))
    return np.asarray(rigid * np.repeat(w, 3)[:, None], dtype=np.float64)
