"""Rigid alignment: weighted Kabsch fit and point-to-point ICP (paper III-A initialisation).

Hand-written (40 lines) because the first frame needs only a plain point-to-point ICP between
two ~500-point sets and importing open3d for it costs ~1 s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

__all__ = ["RigidFit", "affine_fit", "icp", "kabsch"]


@dataclass(frozen=True, eq=False)
class RigidFit:
    """``x ↦ rotation @ x + translation`` (rotation (3, 3), translation (3,) metres)."""

    rotation: NDArray[np.float64]
    translation: NDArray[np.float64]
    rms: float = 0.0

    def apply(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Transform (n, 3) points."""
        return points @ self.rotation.T + self.translation


def kabsch(
    src: NDArray[np.float64], dst: NDArray[np.float64], weights: NDArray[np.float64] | None = None
) -> RigidFit:
    """Least-squares rigid motion taking ``src`` (n, 3) onto ``dst`` (n, 3) (no reflection)."""
    w = np.ones(len(src)) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w / w.sum()
    mu_s = w @ src
    mu_d = w @ dst
    h = (src - mu_s).T @ ((dst - mu_d) * w[:, None])
    u, _, vt = np.linalg.svd(h)
    s = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))])
    r = vt.T @ s @ u.T
    t = mu_d - r @ mu_s
    res = src @ r.T + t - dst
    return RigidFit(r, t, float(np.sqrt(w @ np.einsum("ij,ij->i", res, res))))


def icp(
    src: NDArray[np.float64], dst: NDArray[np.float64], *, iterations: int = 30, tol: float = 1e-7
) -> RigidFit:
    """Point-to-point ICP of ``src`` (n, 3) onto ``dst`` (m, 3), from the identity."""
    tree = cKDTree(dst)
    r = np.eye(3)
    t = np.zeros(3)
    prev = np.inf
    fit = RigidFit(r, t)
    for _ in range(iterations):
        moved = src @ r.T + t
        _, idx = tree.query(moved)
        step = kabsch(moved, dst[idx])
        r = step.rotation @ r
        t = step.rotation @ t + step.translation
        fit = RigidFit(r, t, step.rms)
        if prev - step.rms < tol:
            break
        prev = step.rms
    return fit


def affine_fit(src: NDArray[np.float64], dst: NDArray[np.float64]) -> RigidFit:
    """Least-squares affine map ``x ↦ A x + b`` taking ``src`` (n, 3) onto ``dst`` (n, 3).

    Returned as a :class:`RigidFit` whose ``rotation`` is the (3, 3) linear part ``A`` (not
    necessarily orthogonal): it absorbs stretch as well as motion.
    """
    h = np.column_stack([src, np.ones(len(src))])
    sol, *_ = np.linalg.lstsq(h, dst, rcond=None)
    a = sol[:3].T
    b = sol[3]
    res = src @ a.T + b - dst
    rms = float(np.sqrt(np.mean(np.einsum("ij,ij->i", res, res))))
    return RigidFit(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64), rms)
