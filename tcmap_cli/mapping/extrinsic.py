"""The map's 3-D terms beside the spectral rows: positions, normals, and a hold on near-ties.

Each map step towards the target appends extrinsic columns to the spectral rows (paper
eq. (17) with an extrinsic term, docs/mapper.md "Extrinsic term"): the tracked points aligned
to their previous matches, and on a closed target their unit normals turned by that
alignment's rotation, against the target's positions and outward normals.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.mapping.options import MapperOptions
from tcmap_cli.mapping.rigid import (
    RigidFit,
    affine_fit,
    kabsch,
    nearest_rotation,
    oriented_normals,
)
from tcmap_cli.mapping.state import TargetModel
from tcmap_cli.mapping.track import CarriedPoints
from tcmap_cli.mesh import Mesh

__all__ = [
    "extrinsic_columns",
    "hold_previous",
    "keep_spread",
    "matched_area",
    "tracked_normals",
]


def extrinsic_columns(
    points: NDArray[np.float64],
    target: TargetModel,
    opts: MapperOptions,
    scale: float,
    pi_prev: NDArray[np.int64] | None,
    normals: NDArray[np.float64] | None,
    first_pi: NDArray[np.int64] | None = None,
) -> tuple[NDArray[np.float64] | None, NDArray[np.float64] | None]:
    """The extrinsic columns (M, e) of the points and (N, e) of the target, or (None, None).

    ``points`` X (M, 3) m are aligned to their previous matches Y[``pi_prev``] by
    ``opts.extrinsic_fit`` (as they are when ``pi_prev`` is None: already aligned); ``scale``
    (1/m, the weight times the spectral rows' scale; 0 = no term) multiplies the positions.
    ``normals`` (M, 3) unit (0 rows: no preference) join them, turned by the alignment's
    rotation, at ``opts.normal_weight`` √(target area) per unit of normal difference. With
    ``first_pi`` (M,) int64, the first frame's matches, and ``opts.extrinsic_spread_tol`` > 0
    the alignment keeps the extent of the images (:func:`keep_spread`).
    """
    if scale <= 0:
        return None, None
    y = target.vertices
    rotation = np.eye(3)
    aligned = points
    if pi_prev is not None:
        ref = y[pi_prev]
        fit = (affine_fit if opts.extrinsic_fit == "affine" else kabsch)(points, ref)
        if first_pi is not None and opts.extrinsic_spread_tol > 0:
            fit = keep_spread(fit, ref, y[first_pi], opts.extrinsic_spread_tol)
        aligned = fit.apply(points)
        rotation = nearest_rotation(fit.rotation)
    extra_src, extra_dst = scale * aligned, scale * y
    if normals is not None and opts.normal_weight > 0:
        sn = scale * opts.normal_weight * np.sqrt(target.mesh.area)
        extra_src = np.hstack([extra_src, sn * (normals @ rotation.T)])
        extra_dst = np.hstack([extra_dst, sn * target.normals])
    return extra_src, extra_dst


def keep_spread(
    fit: RigidFit, ref: NDArray[np.float64], first: NDArray[np.float64], tol: float
) -> RigidFit:
    """``fit`` followed by a scaling about ``ref``'s centroid along ``ref``'s principal axes.

    ``ref`` (M, 3) m are the previous matches, ``first`` (M, 3) m the first frame's. Along each
    principal axis of ``ref`` its spread (std) is brought back to within a factor 1 ± ``tol``
    of the spread of ``first`` along the same axis. The tracked points are one material, so
    the extent of their images on the target does not change as the object moves, bends or
    stretches, while a map drifting into a compressed state shrinks it (docs/mapper.md,
    "Keeping the extent of the images"). Axes with a spread below 1 % of the largest (a flat
    set of images) are left alone.
    """
    c = ref.mean(axis=0)
    w, u = np.linalg.eigh(np.cov((ref - c).T))
    s = np.sqrt(w.clip(0.0))
    s1 = np.sqrt(np.einsum("di,de,ei->i", u, np.cov(first.T), u).clip(0.0))
    floor = 0.01 * max(float(s.max()), float(s1.max()), 1e-12)
    s, s1 = s.clip(floor), s1.clip(floor)
    d = (u * (np.clip(s, s1 * (1 - tol), s1 * (1 + tol)) / s)) @ u.T
    return RigidFit(d @ fit.rotation, c + d @ (fit.translation - c))


def tracked_normals(
    mesh: Mesh, carried: CarriedPoints, target: TargetModel, opts: MapperOptions
) -> NDArray[np.float64] | None:
    """(M, 3) unit normals of the retrieved surface under the tracked points, or None.

    None unless the normals enter the map (a closed target, ``normal_weight`` > 0). A hidden
    point's row is 0 (no preference): the surface it was carried onto is not its material.
    """
    if opts.normal_weight <= 0 or not target.closed:
        return None
    n = np.einsum("mk,mkd->md", carried.weights, oriented_normals(mesh)[carried.vertex_ids])
    n /= np.linalg.norm(n, axis=1, keepdims=True).clip(1e-12)
    n[~carried.visible] = 0.0
    return n


def hold_previous(
    emb: tuple[NDArray[np.float64], NDArray[np.float64],
               NDArray[np.float64] | None, NDArray[np.float64] | None],
    fmap: NDArray[np.float64],
    pi: NDArray[np.int64],
    pi_prev: NDArray[np.int64],
    eps: float,
) -> NDArray[np.int64]:  # fmt: skip
    """Π (M,) int64 with each point's previous vertex kept unless the new one is clearly nearer.

    ``emb`` = (Φ (M, ≥ I), Φ_N (N, ≥ J), extra_src (M, e) or None, extra_dst (N, e) or None):
    the final pointwise step's embedding, rows [Φ[:, :I], extra_src] against
    [Φ_N[:, :J] Cᵀ, extra_dst] with C = ``fmap`` (I, J). A point whose match changed keeps
    ``pi_prev`` unless its distance to the new vertex times 1 + ``eps`` is below its distance
    to the previous one: a near-tie between two vertices does not flip the image back and forth.
    """
    moved = np.flatnonzero(pi != pi_prev)
    if moved.size == 0:
        return pi
    phi, phi_tgt, extra_src, extra_dst = emb
    i, j = fmap.shape
    q = phi[moved, :i]

    def dist(idx: NDArray[np.int64]) -> NDArray[np.float64]:
        d = q - phi_tgt[idx, :j] @ fmap.T
        d2 = np.einsum("ij,ij->i", d, d)
        if extra_src is not None and extra_dst is not None:
            e = extra_src[moved] - extra_dst[idx]
            d2 += np.einsum("ij,ij->i", e, e)
        return np.sqrt(d2)

    keep = dist(pi_prev[moved]) <= (1.0 + eps) * dist(pi[moved])
    out = pi.copy()
    out[moved[keep]] = pi_prev[moved[keep]]
    return out


def matched_area(target: Mesh, pi: NDArray[np.int64]) -> float:
    """m²: area of the target faces with at least two vertices among the matched ``pi``."""
    hit = np.zeros(target.n_vertices, dtype=bool)
    hit[pi] = True
    faces = np.asarray(target.faces)
    return float(target.face_areas[hit[faces].sum(axis=1) >= 2].sum())
