"""Occlusion-aware sub-vertex tracking: carry the tracked points from frame k−1 to frame k.

Each tracked point m has a spectral match ``pim[m]`` on the retrieved mesh of frame k (the
basis-tracking step). Taken one by one these matches are noisy, and a point whose material is
hidden (by an occluder, by turning away from the camera, by leaving the view) has no true match
at all: it is matched to whatever visible vertex is closest in spectral space, usually on the
new boundary. So the displacement field ``x_ret[pim] − X(k−1)`` is fitted, by weighted least
squares, in the span of the constant and the first ``smooth_modes`` vectors of the tracked basis
Φ(k−1), with zero weight for points that were hidden at k−1 or whose match lies on the retrieved
boundary. Every point moves by that smooth field; then

- a point whose moved position projects onto the retrieved surface nearby stays **visible**: it
  is placed on the surface (the closest point, sub-vertex) and its basis row is interpolated
  from the retrieved basis;
- a point that lies beyond the retrieved boundary by more than ``hidden_edge`` median edge
  lengths (measured in the plane of the closest face), or more than ``hidden_far`` edges away
  from the surface in any direction, is **hidden**: it keeps the moved
  position (not snapped onto the visible edge, where it would pile up with its neighbours) and
  its basis row is extended smoothly from the visible rows (the linear map between the previous
  and the new basis, fitted on the visible points, applied to its previous row).

Where the retrieved mesh has an occlusion edge (``Mesh.occlusion_boundary``: the object goes
on behind something nearer, or out of the view), the matches are not trusted as they are: a
spectral or nearest-point match on a smooth surface fixes where the surface is, not where
along it the material went, and near an occlusion edge the match follows the edge (a sheet
sliding under a plate is matched as a shrinking sheet, each edge onto an edge). There the
field is fitted by :func:`aperture_fit`: interior matches count along the surface normal only,
matches of the object's own edges also across the edge, and the tangential motion is carried
in from them by keeping the tracked points' edge lengths (a linearised strain penalty). The
same fit runs in every frame of a sequence whose deformation is taken as isometric
(``always_strain``; see ``MapperOptions.isometric_tol``).

Hidden points keep their rows everywhere downstream (see ``docs/mapper.md``): X(k), Π(k) and
e(k) always have M rows, each about the same material point, and ``visible`` says which rows
are measured and which are carried.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from tcmap_cli._jit import lazy_kernel
from tcmap_cli.errors import MappingError
from tcmap_cli.mapping.options import MapperOptions
from tcmap_cli.mapping.surface import SurfacePoints, project_to_surface
from tcmap_cli.mesh import Mesh

__all__ = [
    "CarriedPoints",
    "carry_points",
    "check_motion",
    "limit_hidden_speed",
    "load_compiled",
    "low_pass",
]


@dataclass(frozen=True, eq=False)
class CarriedPoints:
    """Tracked points of frame k, carried from frame k−1.

    Attributes
    ----------
    points : X(k) (M, 3) float64, metres, camera optical frame.
    basis : Φ^M(k) (M, I) float64, rows aligned to the previous basis.
    visible : (M,) bool, False where the point's material is not on the retrieved surface.
    vertex_ids : (M, 3) int64, retrieved vertices a visible point is interpolated from (a
        hidden point: those of its closest surface point).
    weights : (M, 3) float64, the barycentric weights.
    fitted_move : metres, the median move the displacement fit gave the points it was fitted
        on (None: not known, e.g. vertex tracking or no such point).
    held : the fit was rejected and the points moved as in the previous frame.
    """

    points: NDArray[np.float64]
    basis: NDArray[np.float64]
    visible: NDArray[np.bool_]
    vertex_ids: NDArray[np.int64]
    weights: NDArray[np.float64]
    fitted_move: float | None = None
    held: bool = False


def low_pass(
    phi: NDArray[np.float64], weights: NDArray[np.float64], values: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Weighted least-squares fit of ``values`` (M, d) in span{1, phi} (M, S), evaluated."""
    basis = np.concatenate([np.ones((len(phi), 1)), phi], axis=1)
    gram = basis.T @ (weights[:, None] * basis)
    rhs = basis.T @ (weights[:, None] * values)
    coef = np.linalg.solve(gram + 1e-12 * np.trace(gram) * np.eye(len(gram)), rhs)
    return basis @ coef


def _extend_rows(
    phi_prev: NDArray[np.float64],
    phi_new: NDArray[np.float64],
    weights: NDArray[np.float64],
    rows: NDArray[np.bool_],
) -> NDArray[np.float64]:
    """Rows ``rows`` of the new basis, from the previous basis by a map fitted on the others.

    T = argmin Σ_m w_m ‖Φ_prev[m] T − Φ_new[m]‖² over the rows with weight, with a small ridge
    towards the identity (the bases are aligned, so T ≈ I when little has changed).
    """
    gram = phi_prev.T @ (weights[:, None] * phi_prev)
    lam = 1e-3 * np.trace(gram) / len(gram)
    eye = np.eye(gram.shape[0], phi_new.shape[1])
    rhs = phi_prev.T @ (weights[:, None] * phi_new) + lam * eye
    t = np.linalg.solve(gram + lam * np.eye(len(gram)), rhs)
    return phi_prev[rows] @ t


def _face_edge_lengths(
    v: NDArray[np.float64], f: NDArray[np.int64]
) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """(F, 3): the length of each face's edge from corner c − 1 to corner c.

    3.1 → 0.6 ms at 10 k faces (machine loaded) against the numpy gathers; same sums, same order.
    """
    out = np.empty((f.shape[0], 3))
    for t in range(f.shape[0]):
        for c in range(3):
            a, b = f[t, c], f[t, (c + 2) % 3]
            dx = v[a, 0] - v[b, 0]
            dy = v[a, 1] - v[b, 1]
            dz = v[a, 2] - v[b, 2]
            out[t, c] = np.sqrt(dx * dx + dy * dy + dz * dz)
    return out


_edge_lengths_kernel = lazy_kernel(_face_edge_lengths)


def load_compiled() -> None:
    """Load (or compile) the edge-length kernel and run it once on a tiny input."""
    v, f = np.zeros((3, 3)), np.arange(3, dtype=np.int64)[None, :]
    v.flags.writeable = f.flags.writeable = False  # as a Mesh's arrays (numba types them apart)
    _edge_lengths_kernel()(v, f)


def _edge_directions(mesh: Mesh) -> NDArray[np.float64]:
    """(n, 3, 3): mean of t tᵀ over the unit boundary edges t at each vertex (0 inside)."""
    n = mesh.n_vertices
    be = mesh.boundary_edges
    t = mesh.vertices[be[:, 1]] - mesh.vertices[be[:, 0]]
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-30)
    tt = (t[:, :, None] * t[:, None, :]).reshape(-1, 9)
    ends = be.ravel()
    out = np.column_stack([np.bincount(ends, np.repeat(tt[:, c], 2), n) for c in range(9)])
    count = np.bincount(ends, minlength=n)
    return (out / np.maximum(count, 1)[:, None]).reshape(n, 3, 3)


def aperture_fit(
    phi: NDArray[np.float64],
    weights: NDArray[np.float64],
    values: NDArray[np.float64],
    metric: NDArray[np.float64],
    points: NDArray[np.float64],
    edges: NDArray[np.int64],
    strain_weight: float,
    rows: NDArray[np.int64] | None = None,
) -> NDArray[np.float64]:
    """Displacement field in span{1, phi} from matches trusted along some directions only.

    Minimises Σ_m w_m (d_m − v_m)ᵀ G_m (d_m − v_m) + β' Σ_(i,j) (êᵢⱼ · (d_j − d_i))², with
    d = [1, phi] c, over c ((S+1) × 3), where êᵢⱼ is the unit edge (i, j) at ``points`` and
    β' = β Σw / (number of edges), so that β weighs the strain against the data per point.
    A field that keeps every edge length (a translation, a small rotation, bending of a
    sheet) costs nothing in the second term; the directions G_m leaves free are filled in by
    it from the points whose G_m pins them.

    Parameters
    ----------
    phi : (M, S) float64, the tracked basis.
    weights : (R,) float64, w_m (m²; 0 = no data) of the data rows.
    values : (R, 3) float64, m, the matched displacements v_m of the data rows.
    metric : (R, 3, 3) float64, G_m of the data rows, symmetric positive semi-definite.
    points : (M, 3) float64, m, the tracked points X(k−1).
    edges : (E, 2) int64, pairs of tracked points that keep their distance.
    strain_weight : β.
    rows : (R,) int64, the tracked points the data rows belong to (None: all M, R = M).

    Returns
    -------
    (M, 3) float64, m: the fitted displacement of every tracked point.
    """
    b = np.concatenate([np.ones((len(phi), 1)), phi], axis=1)
    b_data = b if rows is None else b[rows]  # (R, S + 1)
    size = b.shape[1]
    edge = points[edges[:, 1]] - points[edges[:, 0]]
    edge /= np.maximum(np.linalg.norm(edge, axis=1, keepdims=True), 1e-30)
    db = b[edges[:, 1]] - b[edges[:, 0]]  # (E, S + 1)
    beta = strain_weight * float(weights.sum()) / max(len(edges), 1)
    wg = weights[:, None, None] * metric
    gram = np.empty((3, size, 3, size))
    rhs = np.empty((3, size))
    for d in range(3):
        rhs[d] = b_data.T @ np.einsum("me,me->m", wg[:, d, :], values)
        for e in range(d, 3):
            block = b_data.T @ (wg[:, d, e, None] * b_data)
            block += beta * (db.T @ ((edge[:, d] * edge[:, e])[:, None] * db))
            gram[d, :, e, :] = block
            gram[e, :, d, :] = block.T
    full = gram.reshape(3 * size, 3 * size)
    full += 1e-9 * np.trace(full) / len(full) * np.eye(len(full))
    coef = np.linalg.solve(full, rhs.reshape(-1)).reshape(3, size)
    return b @ coef.T


def _occluded_fit(
    x_prev: NDArray[np.float64],
    basis: NDArray[np.float64],
    weights: NDArray[np.float64],
    mesh: Mesh,
    pim: NDArray[np.int64],
    own_prev: NDArray[np.bool_],
    edges: NDArray[np.int64],
    strain_weight: float,
    tangential: float,
    closest: bool = False,
    tree: cKDTree | None = None,
    rows: NDArray[np.int64] | None = None,
) -> NDArray[np.float64]:
    """The displacement field of a frame with occlusion edges (see the module docstring).

    Trust per match: none on an occlusion edge; on an own edge of the retrieved mesh, for a
    point that was on the tracked points' own boundary, everything but the along-edge part
    (τ of it); elsewhere the normal part (and τ of the tangential part). With ``closest`` the
    normal part of the latter is where the surface is under X(k−1) (its closest point on the
    retrieved mesh, with the normal there) instead of the match's: the match can jump along
    the surface where the mesh loses material, and then its normal part is off too.
    ``rows`` (int64 indices): the tracked points whose data enter the fit (None: all); every
    point is moved by the fitted field.
    """
    x_data = x_prev
    if rows is not None:
        x_data, weights, pim, own_prev = x_prev[rows], weights[rows], pim[rows], own_prev[rows]
    occ = mesh.occlusion_mask[pim]
    own = mesh.boundary_vertices[pim] & ~occ & own_prev
    values = mesh.vertices[pim] - x_data
    n = mesh.vertex_normals[pim]
    if closest:
        surf = project_to_surface(mesh, x_data, tree=tree)
        n_surf = surf.interpolate(mesh.vertex_normals)
        n_surf /= np.maximum(np.linalg.norm(n_surf, axis=1, keepdims=True), 1e-30)
        n = np.where(own[:, None], n, n_surf)
        off = surf.points - x_data
        # normal part from the surface, tangential part (weight τ) from the match
        normal_part = np.einsum("md,md->m", off - values, n)[:, None] * n
        values = np.where(own[:, None], values, values + normal_part)
    nn = n[:, :, None] * n[:, None, :]
    eye = np.eye(3)
    metric = np.where(
        own[:, None, None],
        eye - (1.0 - tangential) * _edge_directions(mesh)[pim],
        nn + tangential * (eye - nn),
    )
    w = weights * ~occ
    return aperture_fit(basis, w, values, metric, x_prev, edges, strain_weight, rows)


def _fit_subset(
    weights: NDArray[np.float64], edges: NDArray[np.int64], max_points: int, seed: int
) -> tuple[NDArray[np.int64] | None, NDArray[np.int64]]:
    """Data rows and edges of the strain fit on a large set of tracked points.

    Up to ``max_points`` points (or ``max_points`` ≤ 0) everything is used. Above, the fit
    takes the rows with data only (the tracking matched a subset of that size; the others have
    weight 0) and a fixed-seed random subset of the edges in the same proportion, so that the
    strain term keeps its weight against the data (β' is per edge, scaled by the data's
    weight). The field has 3 (S + 1) coefficients, so a thousand rows determine it as well as
    five thousand; at 5000 points the full fit took ≈ 25 ms of a ≈ 100 ms step.
    """
    m = len(weights)
    if max_points <= 0 or m <= max_points:
        return None, edges
    rows = np.flatnonzero(weights > 0).astype(np.int64)
    if rows.size == 0:
        return None, edges
    n_edges = max(1, round(len(edges) * rows.size / m))
    pick = np.random.default_rng(seed).choice(len(edges), n_edges, replace=False)
    return rows, edges[np.sort(pick)]


def check_motion(
    disp: NDArray[np.float64],
    fit_rows: NDArray[np.bool_],
    motion: NDArray[np.float64] | None,
    recent_moves: tuple[float, ...],
    edge: float,
    factor: float,
) -> tuple[NDArray[np.float64], float | None, bool]:
    """The frame's displacement field, or the previous frame's motion if the fit has failed.

    The fit fails when the points it was fitted on (``fit_rows``) move, in the median, more
    than ``factor`` × the median of ``recent_moves`` (the last frames' fitted median moves)
    + ``edge`` / 2.
    A deforming object's material does not speed up that much from one frame to the next;
    a fit does where the retrieved mesh's edges change their kind (an occlusion edge taken
    for the object's own edge pins the points to it). The reference is made of the *fitted*
    moves even where a fit was rejected, so that a true change of speed is taken a frame or
    two late instead of never; the median of three lets one bad frame neither hide the next
    nor reject a good one.

    Parameters
    ----------
    disp : (M, 3) float64, m, the fitted displacement of every tracked point.
    fit_rows : (M,) bool, the points the fit used.
    motion : (M, 3) float64, m, X(k−1) − X(k−2), or None (no previous frame: no check).
    recent_moves : m, the last frames' fitted median moves (empty: no check).
    edge : m, the retrieved mesh's median edge length.
    factor : the speed-up allowed (≤ 0: no check).

    Returns
    -------
    (M, 3) float64 displacement, this frame's fitted median move (None without fit rows),
    and whether the fit was rejected.
    """
    if not fit_rows.any():
        return disp, None, False
    move = float(np.median(np.linalg.norm(disp[fit_rows], axis=1)))
    if factor <= 0 or motion is None or not recent_moves:
        return disp, move, False
    if move > factor * float(np.median(recent_moves)) + 0.5 * edge:
        return motion, move, True
    return disp, move, False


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


def _fitted_displacement(
    x_prev: NDArray[np.float64],
    basis_prev: NDArray[np.float64],
    areas_prev: NDArray[np.float64],
    visible_prev: NDArray[np.bool_],
    mesh: Mesh,
    pim: NDArray[np.int64],
    opts: MapperOptions,
    edges: NDArray[np.int64] | None,
    own_boundary: NDArray[np.bool_] | None,
    always_strain: bool,
    tree: cKDTree | None,
    seed: int,
) -> NDArray[np.float64]:
    """(M, 3) float64, m: the smooth displacement of the tracked points from X(k−1).

    The strain fit (:func:`aperture_fit`) where ``mesh`` has an occlusion edge or the sequence
    is isometric (``always_strain``), else the low-pass fit of the matched displacements with
    boundary and occlusion-edge matches down-weighted. The fit's weights are the visible
    points' areas (m²); the arguments as in :func:`carry_points`.
    """
    occ = mesh.occlusion_mask
    seen = areas_prev * visible_prev
    smooth_modes = opts.smooth_modes
    if opts.strain_weight > 0 and edges is not None and (occ.any() or always_strain):
        own_prev = np.ones(len(pim), dtype=bool) if own_boundary is None else own_boundary
        # Without an occlusion edge nothing drags the matches along the surface but the
        # silhouette; a little of their tangential part anchors the slides that keep every
        # edge length (a U turning about its own axis), which nothing else sees.
        tau = opts.strain_tangential
        if not occ.any():
            tau = max(tau, opts.isometric_tangential)
        rows, fit_edges = _fit_subset(seen, edges, opts.track_fit_points, seed)
        return _occluded_fit(x_prev, basis_prev[:, :smooth_modes], seen, mesh, pim, own_prev,
                             fit_edges, opts.strain_weight, tau,
                             opts.isometric_closest and not occ.any(), tree, rows)  # fmt: skip
    w = seen
    if opts.boundary_weight < 1.0:
        w = w * np.where(mesh.boundary_vertices[pim], opts.boundary_weight, 1.0)
    if opts.occlusion_weight != opts.boundary_weight:
        w = np.where(occ[pim], seen * opts.occlusion_weight, w)
    if not np.any(w > 0):  # nothing reliable: fall back to every match
        w = areas_prev
    return low_pass(basis_prev[:, :smooth_modes], w, mesh.vertices[pim] - x_prev)


def _hidden(
    mesh: Mesh,
    moved: NDArray[np.float64],
    surf: SurfacePoints,
    pim: NDArray[np.int64],
    h: float,
    opts: MapperOptions,
) -> NDArray[np.bool_]:
    """(M,) bool: tracked points whose material is out of view in frame k.

    ``moved`` (M, 3) m are the points carried by the fitted field, ``surf`` their closest
    points on ``mesh``, ``h`` its median edge length (m). A point is hidden when it lies beyond
    the retrieved surface (``hidden_edge``), far from it (``hidden_far``), or near an occlusion
    edge and off it (``occlusion_hide``), or its match is an occlusion-edge vertex.
    """
    hidden = np.zeros(len(moved), dtype=bool)
    if opts.hidden_edge <= 0 and opts.hidden_far <= 0:
        return hidden
    occ = mesh.occlusion_mask
    off = moved - surf.points
    tri = mesh.vertices[surf.vertex_ids]  # (M, 3, 3)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-30)
    # Beyond the boundary the offset to the closest point lies in the surface's plane;
    # over the surface it is along the normal (noise, or a point carried off the surface).
    along = np.einsum("pd,pd->p", off, normal)[:, None] * normal
    tangential = np.linalg.norm(off - along, axis=1)
    if opts.hidden_edge > 0:
        hidden |= tangential > opts.hidden_edge * h
    if opts.hidden_far > 0:
        hidden |= np.linalg.norm(off, axis=1) > opts.hidden_far * h
    if opts.occlusion_hide >= 0 and occ.any():
        near_occ = (occ[surf.vertex_ids] & (surf.weights > 0)).any(axis=1)
        hidden |= near_occ & (tangential > max(opts.occlusion_hide, 1e-3) * h)
        hidden |= occ[pim]
    return hidden


def carry_points(
    x_prev: NDArray[np.float64],
    basis_prev: NDArray[np.float64],
    areas_prev: NDArray[np.float64],
    visible_prev: NDArray[np.bool_],
    mesh: Mesh,
    pim: NDArray[np.int64],
    phi_ret: NDArray[np.float64],
    align: NDArray[np.float64],
    opts: MapperOptions,
    *,
    edges: NDArray[np.int64] | None = None,
    own_boundary: NDArray[np.bool_] | None = None,
    always_strain: bool = False,
    tree: cKDTree | None = None,
    motion: NDArray[np.float64] | None = None,
    recent_moves: tuple[float, ...] = (),
    seed: int = 0,
) -> CarriedPoints:
    """Move the tracked points by the smooth displacement field and decide their visibility.

    Parameters
    ----------
    x_prev : X(k−1) (M, 3) float64, m.
    basis_prev : Φ^M(k−1) (M, I) float64.
    areas_prev : A^M(k−1) (M,) float64, m².
    visible_prev : (M,) bool, visibility at k−1.
    mesh : the retrieved mesh of frame k (M_ret vertices).
    pim : (M,) int64, spectral match of each tracked point among the retrieved vertices.
    phi_ret : (M_ret, I) float64, the retrieved basis.
    align : (I, I) float64, Q with Φ_ret Q ≈ Φ^M(k−1) on matched rows (applied to the M
        interpolated rows only).
    opts : the mapper's options; this uses ``smooth_modes`` (basis vectors besides the constant
        in the displacement fit), ``boundary_weight`` and ``occlusion_weight`` (weights there of
        points matched to a boundary or an occlusion-edge vertex), ``hidden_edge`` and
        ``hidden_far`` (visibility thresholds in median edge lengths of ``mesh``; ≤ 0 disables
        the test), ``occlusion_hide``, ``strain_weight`` and ``strain_tangential`` (β and τ of
        :func:`aperture_fit`, used when ``mesh`` has an occlusion edge and ``edges`` are given),
        ``isometric_tangential`` and ``isometric_closest`` (with ``always_strain``) and
        ``hidden_max_speed`` (:func:`limit_hidden_speed`). See :class:`MapperOptions`.
    edges : (E, 2) int64, the tracked points' edges (their first frame's mesh).
    own_boundary : (M,) bool, tracked points on that mesh's boundary (None = all may be).
    always_strain : use that fit in every frame (an isometric sequence), not only in frames
        with an occlusion edge.
    tree : ``cKDTree(mesh.vertices)``, if already built.
    motion, recent_moves : the previous frame's motion X(k−1) − X(k−2) (M, 3) and the last
        frames' fitted median moves (m), for :func:`check_motion` (``max_speedup``); None or
        empty = no check.
    seed : of the edge subset the strain fit uses above ``opts.track_fit_points`` points.

    Raises
    ------
    MappingError
        Every point is hidden: no visible point to carry the basis rows from.
    """
    x_ret = mesh.vertices
    disp = _fitted_displacement(x_prev, basis_prev, areas_prev, visible_prev, mesh, pim, opts,
                                edges, own_boundary, always_strain, tree, seed)  # fmt: skip
    h = 0.0  # median edge length, for the checks below that need it
    if opts.hidden_edge > 0 or opts.hidden_far > 0 or (opts.max_speedup > 0 and recent_moves):
        # Over the faces' edges (interior edges counted twice: same median for practical
        # purposes, and no per-frame unique over the edges).
        h = float(np.median(_edge_lengths_kernel()(x_ret, mesh.faces)))
    disp, fitted_move, held = check_motion(disp, visible_prev, motion, recent_moves, h,
                                           opts.max_speedup)  # fmt: skip
    moved = x_prev + disp
    surf = project_to_surface(mesh, moved, tree=tree)
    hidden = _hidden(mesh, moved, surf, pim, h, opts)
    if hidden.all():
        # Nothing left to fit the hidden rows' basis on (the least squares below would be
        # singular): the frame cannot be mapped; the caller skips it with the state unchanged.
        msg = f"every tracked point ({len(hidden)}) is out of view in this frame"
        raise MappingError(msg)
    points = limit_hidden_speed(x_prev, np.where(hidden[:, None], moved, surf.points), ~hidden,
                                opts.hidden_max_speed)  # fmt: skip
    basis = surf.interpolate(phi_ret) @ align
    if hidden.any():
        fit_w = areas_prev * ~hidden
        basis[hidden] = _extend_rows(basis_prev, basis, fit_w, hidden)
    return CarriedPoints(points, basis, ~hidden, surf.vertex_ids, surf.weights, fitted_move, held)
