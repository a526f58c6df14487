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

from tcmap_cli._jit import lazy_kernel
from tcmap_cli.mapping.nn import nn_3d
from tcmap_cli.mapping.options import MapperOptions
from tcmap_cli.mapping.state import FrameResult
from tcmap_cli.mapping.surface import mesh_tree
from tcmap_cli.mapping.track import CarriedPoints, carry_points
from tcmap_cli.mapping.zoomout import fmap_from_pointwise, refine
from tcmap_cli.mesh import Mesh
from tcmap_cli.spectral import SpectralBasis

__all__ = [
    "Tracked",
    "align_basis",
    "extrinsic_scale",
    "sample_rows",
    "subset",
    "surface_noise",
    "track_frame",
    "tracking_weight",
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


def surface_noise(mesh: Mesh) -> float:
    """ν: the surface's depth noise relative to its size, median |n · (x − x̄)| / √area.

    x̄ is the mean of a vertex's neighbours (its umbrella), n its unit normal; the median is over
    the interior vertices (0 when there are none). On a retrieved grid mesh the offset of a
    smooth surface from its umbrella (curvature × edge²) is small against the sensor's noise:
    measured on the stress and held-out recordings (640×480, ≈ 500 vertices, median over the
    frames) 0.0011–0.0014 for sheets and hats 0.45–0.6 m away and the near beam's bent frames,
    0.0024 for the beam 0.8 m away (a near straight beam's first frames, edges in view: 0.0026).
    """
    inner = ~mesh.boundary_vertices
    if not inner.any():
        return 0.0
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    r = _umbrella_kernel()(faces, mesh.vertices, mesh.vertex_normals)
    return float(np.median(r[inner])) / np.sqrt(mesh.area)


def _umbrella_offsets(
    faces: NDArray[np.int64], x: NDArray[np.float64], normals: NDArray[np.float64]
) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """(n,) |n · (x − mean of the neighbours)|, in one pass over the faces.

    Each face adds its two other corners to a vertex (an interior vertex's edges are in two
    faces each, so the mean is the ring's). The numpy version (6 gathers and bincounts) cost
    0.2–0.3 ms a frame at 500 vertices, this one 0.1 ms with the median.
    """
    n = x.shape[0]
    acc = np.zeros((n, 3))
    cnt = np.zeros(n)
    for f in range(faces.shape[0]):
        for c in range(3):
            v = faces[f, c]
            for o in range(1, 3):
                w = faces[f, (c + o) % 3]
                for d in range(3):
                    acc[v, d] += x[w, d]
                cnt[v] += 1.0
    out = np.zeros(n)
    for v in range(n):
        if cnt[v] > 0:
            s = 0.0
            for d in range(3):
                s += (x[v, d] - acc[v, d] / cnt[v]) * normals[v, d]
            out[v] = abs(s)
    return out


_umbrella_kernel = lazy_kernel(_umbrella_offsets)


def tracking_weight(mesh: Mesh, opts: MapperOptions) -> float:
    """The 3-D term's weight in the tracking step onto ``mesh``: it follows the frame's noise.

    ``opts.track_extrinsic_weight`` × min(1, (``opts.track_noise_ref`` / ν)²), ν =
    :func:`surface_noise`: where the retrieved surface is noisier than the reference the term
    would pull the matches onto noisy positions (a beam 0.8 m away: map 0.037 → 0.048 at weight
    6 with it at full weight; docs/mapper.md, "Held-out scenarios"). ``track_noise_ref`` 0: the
    weight as given.
    """
    w = opts.track_extrinsic_weight
    if w <= 0 or opts.track_noise_ref <= 0:
        return w
    nu = surface_noise(mesh)
    return w * min(1.0, (opts.track_noise_ref / nu) ** 2) if nu > 0 else w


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
    carried : the points X(k) (on the retrieved surface where visible), their aligned basis
        rows Φ^M(k), visibility and barycentric ids and weights (:class:`CarriedPoints`).
    areas : (M,) float64, m², the points' areas; the visible ones sum to the retrieved area.
    """

    carried: CarriedPoints
    areas: NDArray[np.float64]


def _tracking_areas(prev: FrameResult, hidden_weight: float) -> NDArray[np.float64]:
    """(M,) float64, m²: the tracked points' areas in the tracking's functional map.

    Points hidden at k − 1 weigh ``hidden_weight`` times their area (their material is not on
    the retrieved surface); all of them when every point would weigh nothing.
    """
    if hidden_weight >= 1 or prev.visible is None or prev.visible.all():
        return prev.point_areas
    areas = prev.point_areas * np.where(prev.visible, 1.0, hidden_weight)
    return areas if areas.sum() > 0 else prev.point_areas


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
    areas_tr = _tracking_areas(prev, opts.track_hidden_weight)
    cm0 = fmap_from_pointwise(prev.basis[:, :i_tr], areas_tr, phi_ret[:, :i_tr], pim0)
    extra_src = extra_dst = None
    w_3d = tracking_weight(mesh, opts)
    if w_3d > 0:
        s = w_3d * extrinsic_scale(prev.basis, mesh.area)
        extra_src, extra_dst = s * x_prev, s * x_ret
    track = refine(
        prev.basis,
        areas_tr,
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
    if opts.tracking == "vertex":
        w = np.zeros((len(pim), 3))
        w[:, 0] = 1.0
        ids = np.repeat(pim[:, None], 3, axis=1)
        carried = CarriedPoints(x_ret[pim], phi_ret[pim] @ q, np.ones(len(pim), bool), ids, w)
        areas = basis_ret.mass[pim]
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
            opts,
            edges=prev.tracked_edges,
            own_boundary=prev.tracked_boundary,
            always_strain=prev.isometric,
            tree=tree_ret,
            motion=prev.motion,
            recent_moves=prev.recent_moves,
            seed=prev.k + 1,
        )
        areas = prev.point_areas
    # The visible points stand for the retrieved surface; hidden ones keep their share.
    return Tracked(carried, areas * (mesh.area / areas[carried.visible].sum()))
