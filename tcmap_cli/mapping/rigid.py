"""Rigid alignment: weighted Kabsch fit and point-to-point ICP (paper III-A initialisation).

Hand-written (40 lines) because the first frame needs only a plain point-to-point ICP between
two ~500-point sets and importing open3d for it costs ~1 s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from tcmap_cli.mesh import Mesh

__all__ = [
    "RigidFit",
    "affine_fit",
    "compatible_nn",
    "icp",
    "kabsch",
    "nearest_rotation",
    "oriented_normals",
]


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
    src: NDArray[np.float64],
    dst: NDArray[np.float64],
    *,
    iterations: int = 30,
    tol: float = 1e-7,
    normals: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    min_cos: float = 0.5,
) -> RigidFit:
    """Point-to-point ICP of ``src`` (n, 3) onto ``dst`` (m, 3), from the identity.

    With ``normals`` = (src normals (n, 3), dst normals (m, 3)), unit and consistently
    oriented, each point is matched to the nearest ``dst`` point whose normal is within
    arccos(``min_cos``) of its own (rotated) normal, among its 8 nearest: a partial view then
    cannot slide onto the far side of a closed target.
    """
    tree = cKDTree(dst)
    r = np.eye(3)
    t = np.zeros(3)
    prev = np.inf
    fit = RigidFit(r, t)
    for _ in range(iterations):
        moved = src @ r.T + t
        if normals is None:
            _, idx = tree.query(moved)
        else:
            idx = compatible_nn(tree, moved, normals[0] @ r.T, normals[1], min_cos)
        step = kabsch(moved, dst[idx])
        r = step.rotation @ r
        t = step.rotation @ t + step.translation
        fit = RigidFit(r, t, step.rms)
        if prev - step.rms < tol:
            break
        prev = step.rms
    return fit


def compatible_nn(
    tree: cKDTree,
    points: NDArray[np.float64],
    n_src: NDArray[np.float64],
    n_dst: NDArray[np.float64],
    min_cos: float,
    k: int = 8,
) -> NDArray[np.int64]:
    """Nearest of the ``k`` nearest whose normal agrees (cos ≥ ``min_cos``), else the nearest."""
    _, near = tree.query(points, k=min(k, tree.n))
    near = near.reshape(len(points), -1)
    ok = np.einsum("pkd,pd->pk", n_dst[near], n_src) >= min_cos
    first = np.where(ok.any(axis=1), np.argmax(ok, axis=1), 0)
    return near[np.arange(len(points)), first].astype(np.int64)


def oriented_normals(mesh: Mesh) -> NDArray[np.float64]:
    """(n, 3) unit vertex normals of a mesh in the camera frame, consistently oriented.

    ``mesh.vertex_normals`` (area-weighted, in the faces' winding), flipped where needed: a
    closed mesh is oriented outwards (positive signed volume), an open one (a view from the
    camera at the origin) towards the camera.
    """
    v = mesh.vertices
    f = mesh.faces
    if mesh.is_closed:
        flip = np.einsum("fi,fi->", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])) < 0  # 6 × volume
    else:  # most area faces away from the camera
        flip = np.einsum("fi,fi->", mesh.face_normals_scaled, -v[f].sum(axis=1)) < 0
    n = mesh.vertex_normals
    return -n if flip else n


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


def nearest_rotation(linear: NDArray[np.float64]) -> NDArray[np.float64]:
    """(3, 3) the rotation nearest to a (3, 3) linear map (its polar factor, det +1).

    The mapper turns normals by it, not by an affine fit's inverse transpose: a thin object's
    view is nearly planar, so that inverse is ill-conditioned (measured: the twisted beam's
    map 0.051 → 0.115 √area with it).
    """
    u, _, vt = np.linalg.svd(linear)
    if np.linalg.det(u @ vt) < 0:
        u = u * np.array([1.0, 1.0, -1.0])
    return u @ vt
