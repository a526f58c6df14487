"""Basis tracking (paper III-B): the tracked points X(k−1) carried onto frame k's retrieved mesh.

ZoomOut from the tracked points to the retrieved vertices, eqs. (11)–(12), aligns the new basis
to the tracked one, eqs. (13)–(14), and moves the points, eq. (15): onto the matched vertices
("vertex" tracking, the paper) or by the smooth displacement field with the visibility test
(:func:`~tcmap_cli.mapping.track.carry_points`, the default).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.mapping.nn import nn_3d
from tcmap_cli.mapping.options import MapperOptions
from tcmap_cli.mapping.state import FrameResult
from tcmap_cli.mapping.surface import mesh_tree
from tcmap_cli.mapping.track import carry_points
from tcmap_cli.mapping.zoomout import fmap_from_pointwise, refine
from tcmap_cli.mesh import Mesh
from tcmap_cli.spectral import SpectralBasis

__all__ = [
    "Tracked",
    "align_basis",
    "extrinsic_scale",
    "limit_hidden_speed",
    "sample_rows",
    "subset",
    "track_frame",
]


def sample_rows(n: int, opts: MapperOptions, seed: int) -> NDArray[np.int64] | None:
    """Rows for the intermediate ZoomOut steps: all (None) or a fixed-seed random subset."""
    return subset(n, opts.max_points, seed)


def subset(n: int, size: int, seed: int) -> NDArray[np.int64] | None:
    """All of n rows (None) when n ≤ size or size ≤ 0, else a sorted fixed-seed random subset."""
    if size <= 0 or n <= size:
        return None
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(n, size, replace=False)).astype(np.int64)


def extrinsic_scale(phi: NDArray[np.float64], area: float) -> float:
    """S = RMS norm of a spectral row / √area: puts positions on the scale of spectral rows."""
    return float(np.sqrt(np.mean(np.einsum("ij,ij->i", phi, phi)))) / np.sqrt(area)


def align_basis(cm: NDArray[np.float64], how: str) -> NDArray[np.float64]:
    """Q with Φ_ret Q ≈ Φ(k−1) on matched rows, from C^M = Φ(k−1)ᵀ A Φ_ret[Π^M] ≈ Qᵀ."""
    if how == "sign":
        s = np.sign(np.diag(cm))
        s[s == 0] = 1.0
        return np.diag(s)  # eq. (13)
    u, _, vt = np.linalg.svd(cm)
    return (u @ vt).T  # nearest orthogonal matrix to C^Mᵀ


@dataclass(frozen=True, eq=False)
class Tracked:
    """The tracked points on frame k (M rows, the first frame's points).

    Attributes
    ----------
    points : X(k) (M, 3) float64, m, camera optical frame: on the retrieved surface where
        visible, the smoothly moved position where hidden.
    basis : Φ^M(k) (M, I_max) float64, the retrieved basis at the points, aligned to Φ^M(k−1)
        (hidden rows extrapolated).
    areas : (M,) float64, m², the points' areas; the visible ones sum to the retrieved area.
    visible : (M,) bool, whether each point's material is in view.
    vertex_ids, weights : (M, 3) int64 and float64, each point's retrieved triangle and its
        barycentric weights.
    """

    points: NDArray[np.float64]
    basis: NDArray[np.float64]
    areas: NDArray[np.float64]
    visible: NDArray[np.bool_]
    vertex_ids: NDArray[np.int64]
    weights: NDArray[np.float64]


def limit_hidden_speed(
    x_prev: NDArray[np.float64],
    points: NDArray[np.float64],
    visible: NDArray[np.bool_],
    factor: float,
) -> NDArray[np.float64]:
    """Hidden points' moves from ``x_prev`` (M, 3) cut to ``factor`` × the visible ones' p95.

    Returns ``points`` (M, 3) float64, m, with each such move shortened, its direction kept.
    A hidden point's motion is extrapolated, not observed: a move much larger than any seen
    is not evidence. Unchanged without a limit or with fewer than 10 visible points.
    """
    hidden = ~visible
    if factor <= 0 or not hidden.any() or visible.sum() < 10:
        return points
    move = points - x_prev
    dist = np.linalg.norm(move, axis=1)
    limit = factor * float(np.percentile(dist[visible], 95))
    far = hidden & (dist > limit)
    if not far.any():
        return points
    out = points.copy()
    out[far] = x_prev[far] + move[far] * (limit / dist[far])[:, None]
    return out


def track_frame(
    prev: FrameResult, mesh: Mesh, basis_ret: SpectralBasis, opts: MapperOptions
) -> Tracked:
    """Carry ``prev``'s tracked points onto ``mesh`` (frame k), whose basis is ``basis_ret``.

    Raises
    ------
    MappingError
        Every tracked point is out of view (nothing to carry the basis from).
    """
    i_max = opts.i_max
    x_ret = mesh.vertices
    phi_ret = basis_ret.evecs
    x_prev = prev.tracked_points
    tree_ret = mesh_tree(mesh)  # shared by the initialisation, the projection and frame k+1
    pim0 = nn_3d(x_prev, x_ret, tree_ret)
    i_tr = opts.track_from
    cm0 = fmap_from_pointwise(prev.basis[:, :i_tr], prev.point_areas, phi_ret[:, :i_tr], pim0)
    extra_src = extra_dst = None
    if opts.track_extrinsic_weight > 0:
        s = opts.track_extrinsic_weight * extrinsic_scale(prev.basis, mesh.area)
        extra_src, extra_dst = s * x_prev, s * x_ret
    track = refine(
        prev.basis,
        prev.point_areas,
        phi_ret,
        cm0,
        i_max,
        step=opts.track_step,
        extra_src=extra_src,
        extra_dst=extra_dst,
        src_sample=sample_rows(len(x_prev), opts, prev.k + 1),
        dst_sample=sample_rows(len(x_ret), opts, prev.k + 1),
        # Smooth tracking only fits a low-pass field to the matches: on a large mesh a subset
        # of the rows is enough and the full-size final search is skipped.
        final_rows=None
        if opts.tracking == "vertex"
        else subset(len(x_prev), opts.track_fit_points, prev.k + 1),
        # Brute force (no neighbour table): where material goes out of sight the tracking's
        # matches jump between levels, and a local search changed 3.4 % of them (occluded
        # sheet: map error 0.033 → 0.037–0.041); see docs/speed.md.
    )
    pim = track.pi_src_to_dst
    fit_rows = prev.visible_mask
    if track.rows is not None:  # matched rows only: the others keep their 3-D match, unfitted
        pim = pim0.copy()
        pim[track.rows] = track.pi_src_to_dst
        fit_rows = np.zeros_like(fit_rows)
        fit_rows[track.rows] = prev.visible_mask[track.rows]
    q = align_basis(track.fmap, opts.align)  # applied to the M picked rows, not all M_ret
    visible = np.ones(len(pim), dtype=bool)
    if opts.tracking == "vertex":
        x = x_ret[pim]
        phi = phi_ret[pim] @ q
        areas = basis_ret.mass[pim]
        track_ids = np.repeat(pim[:, None], 3, axis=1)
        track_w = np.zeros((len(pim), 3))
        track_w[:, 0] = 1.0
    else:
        carried = carry_points(
            x_prev,
            prev.basis,
            prev.point_areas,
            fit_rows,  # the rows whose match the displacement fit may use
            mesh,
            pim,
            phi_ret,
            q,
            smooth_modes=opts.smooth_modes,
            boundary_weight=opts.boundary_weight,
            hidden_edge=opts.hidden_edge,
            hidden_far=opts.hidden_far,
            occlusion_weight=opts.occlusion_weight,
            occlusion_hide=opts.occlusion_hide,
            strain_weight=opts.strain_weight,
            strain_tangential=opts.strain_tangential,
            edges=prev.tracked_edges,
            own_boundary=prev.tracked_boundary,
            always_strain=prev.isometric,
            tree=tree_ret,
        )
        visible = carried.visible
        x = limit_hidden_speed(x_prev, carried.points, visible, opts.hidden_max_speed)
        phi = carried.basis
        areas = prev.point_areas
        track_ids, track_w = carried.vertex_ids, carried.weights
    # The visible points stand for the retrieved surface; hidden ones keep their share.
    areas = areas * (mesh.area / areas[visible].sum())
    return Tracked(x, phi, areas, visible, track_ids, track_w)
