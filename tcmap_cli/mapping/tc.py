"""The time-consistent mapper (paper Algorithm 1, sections III-A to III-D; see docs/mapper.md).

State is explicit: every frame returns a frozen :class:`FrameResult` that holds what the next
frame needs; :func:`map_first_frame` starts a sequence and :func:`map_next_frame` continues it.
:class:`TimeConsistentMapper` only keeps the last result for callers that stream frames.

Shapes: the target N has N vertices Y (N, 3); the tracked points X(k) are M points (M fixed by the
first frame); the retrieved mesh of frame k has M_ret(k) vertices. ``pi_cur_to_tgt[m]`` is the
target vertex matched to tracked point m; ``fmap`` C (I_max, J) carries target basis
coefficients to current ones (``Φ^M C ≈ Π Φ^N``).

References
----------
I. Cuiral-Zueco, G. López-Nicolás, "Time Consistent Surface Mapping for Deformable Object Shape
Control", IEEE T-ASE, 2025, doi:10.1109/TASE.2025.3529180.
"""

from __future__ import annotations

import logging
import time

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import MappingError, SpectralError
from tcmap_cli.mapping.basis_tracking import extrinsic_scale, sample_rows, track_frame
from tcmap_cli.mapping.extrinsic import (
    extrinsic_columns,
    hold_previous,
    matched_area,
    tracked_normals,
)
from tcmap_cli.mapping.nn import load_compiled as load_nn_kernel
from tcmap_cli.mapping.nn import nn_3d
from tcmap_cli.mapping.options import MapperOptions
from tcmap_cli.mapping.rigid import (
    compatible_nn,
    icp,
    oriented_normals,
)
from tcmap_cli.mapping.state import FrameResult, TargetModel
from tcmap_cli.mapping.surface import load_compiled, mesh_neighbours, mesh_tree, project_to_surface
from tcmap_cli.mapping.track import load_compiled as load_track_kernel
from tcmap_cli.mapping.zoomout import Slant, ZoomOutResult, fmap_from_pointwise, refine, slant_j
from tcmap_cli.mesh import Mesh
from tcmap_cli.spectral import SpectralBasis, laplacian_basis
from tcmap_cli.spectral.basis import load_compiled as load_solve_kernel

log = logging.getLogger(__name__)

__all__ = [
    "MAX_SCALE_RATIO",
    "FrameResult",
    "TargetModel",
    "TimeConsistentMapper",
    "check_scale",
    "frame_basis",
    "map_first_frame",
    "map_next_frame",
    "ntc_map",
]


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1e3


def _check_frame(mesh: Mesh, opts: MapperOptions) -> None:
    if mesh.n_vertices < opts.i_max + 3:
        msg = f"frame mesh has {mesh.n_vertices} vertices, too few for I_max = {opts.i_max}"
        raise MappingError(msg)
    if mesh.n_components > 1:
        msg = f"frame mesh has {mesh.n_components} connected components; mesh one component"
        raise MappingError(msg)


def _slant(
    opts: MapperOptions, evals_cur: NDArray, target: TargetModel, rho: float
) -> Slant | None:
    return Slant(evals_cur, target.basis.evals, rho) if opts.slant else None


def _neighbours(mesh: Mesh, opts: MapperOptions) -> NDArray[np.int64] | None:
    """The local search's candidate table on ``mesh`` (None = brute force)."""
    return mesh_neighbours(mesh, opts.local_candidates) if opts.local_candidates > 0 else None


def _map_to_target(
    phi: NDArray[np.float64],
    areas: NDArray[np.float64],
    points: NDArray[np.float64],
    fmap0: NDArray[np.float64],
    evals: NDArray[np.float64],
    rho: float,
    area: float,
    target: TargetModel,
    opts: MapperOptions,
    pi_prev: NDArray[np.int64] | None,
    weight: float,
    seed: int,
    guess: NDArray[np.int64] | None,
    normals: NDArray[np.float64] | None = None,
    hold: float = 0.0,
    first_pi: NDArray[np.int64] | None = None,
) -> ZoomOutResult:
    """Refinement (17)–(18) towards the target, with the optional extrinsic term.

    ``guess`` (M,) int64: each row's previous target vertex, where the final full-size step of
    a subsampled refinement searches for rows outside the sample (None = brute force there:
    the first frame has no previous map). ``normals`` (M, 3) float64: unit normals of the
    points in their own frame (0 rows for none), appended to the extrinsic term with
    ``opts.normal_weight`` once turned like the points (None = positions only). ``hold`` > 0:
    the final matches keep ``guess`` unless the new vertex is nearer by more than a factor
    1 + ``hold`` (:func:`~tcmap_cli.mapping.extrinsic.hold_previous`). ``first_pi`` (M,) int64:
    the first frame's matches, whose extent the alignment to Y[``pi_prev``] keeps (None: not).
    """
    scale = weight * extrinsic_scale(phi, area) if weight > 0 else 0.0
    extra_src, extra_dst = extrinsic_columns(points, target, opts, scale, pi_prev, normals,
                                             first_pi)  # fmt: skip
    res = refine(
        phi,
        areas,
        target.basis.evecs,
        fmap0,
        opts.i_max,
        step=opts.step,
        slant=_slant(opts, evals, target, rho),
        extra_src=extra_src,
        extra_dst=extra_dst,
        src_sample=sample_rows(len(points), opts, seed),
        dst_sample=sample_rows(len(target.vertices), opts, 0),
        prior=guess,
        neighbours=_neighbours(target.mesh, opts),
    )
    if hold <= 0 or guess is None:
        return res
    emb = (phi, target.basis.evecs, extra_src, extra_dst)
    pi = hold_previous(emb, res.fmap, res.pi_src_to_dst, guess, hold)
    return ZoomOutResult(pi, res.fmap, res.j_per_i, res.n_queries, res.rows)


def _solve_basis(
    mesh: Mesh, k: int, warm: NDArray[np.float64] | None, tol: float = 1e-2
) -> SpectralBasis:
    try:
        return laplacian_basis(mesh, k, warm_start=warm, warm_tol=tol)
    except SpectralError as err:
        msg = f"frame mesh: {err}"
        raise MappingError(msg) from err


def frame_basis(
    mesh: Mesh, opts: MapperOptions, prev: tuple[Mesh, SpectralBasis] | None = None
) -> SpectralBasis:
    """The retrieved mesh's own eigenbasis Φ_ret (n, I_max), solved as the mapper solves it.

    ``prev`` is the previous mapped frame's retrieved mesh and basis (None for the first frame):
    the solve is warm-started from it. It depends on nothing else the mapper computes, so a
    producer may solve it ahead and hand it to :meth:`TimeConsistentMapper.step`.

    Raises
    ------
    MappingError
        If the mesh is too small or not connected, or the eigensolver fails.
    """
    _check_frame(mesh, opts)
    warm = None
    if prev is not None and opts.eig_warm_start:
        # Transfer by barycentric interpolation on the previous surface: a smooth start, so
        # that 2–3 shift-invert iterations converge (a nearest-vertex transfer needs 5–6).
        on_prev = project_to_surface(prev[0], mesh.vertices, n_vertices=1)
        warm = on_prev.interpolate(prev[1].subspace)
    return _solve_basis(mesh, opts.i_max, warm, opts.eig_tol)


def _basis_of(
    mesh: Mesh,
    opts: MapperOptions,
    prev: tuple[Mesh, SpectralBasis] | None,
    given: tuple[SpectralBasis, float] | None,
) -> tuple[SpectralBasis, float]:
    """The frame's basis and its ms: the one given (solved ahead, with its time), else solved."""
    if given is not None:
        _check_frame(mesh, opts)
        return given
    t0 = time.perf_counter()
    return frame_basis(mesh, opts, prev), _ms(t0)


def _initial_match(
    mesh: Mesh, target: TargetModel, opts: MapperOptions, n_x: NDArray[np.float64] | None
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
    """ICP start of the first map (III-A).

    ``n_x`` (M, 3): the view's oriented normals on a closed target (None on an open one).
    Returns the first frame's points rigidly aligned to the target (M, 3) float64, m, their
    nearest target vertices (M,) int64, and the ICP's rotation (3, 3).
    """
    x, y = mesh.vertices, target.vertices
    # Only a closed target has a far side for a partial view to slide onto; on an open one
    # the normal test only rejects good pairs where the shapes still differ (steep parts).
    if opts.icp_normals and n_x is not None:
        fit = icp(x, y, iterations=opts.icp_iterations, normals=(n_x, target.normals))
        x_icp = fit.apply(x)
        n_icp = n_x @ fit.rotation.T
        pi0 = compatible_nn(mesh_tree(target.mesh), x_icp, n_icp, target.normals, 0.5)
        return x_icp, pi0, fit.rotation
    fit = icp(x, y, iterations=opts.icp_iterations)
    x_icp = fit.apply(x)
    return x_icp, nn_3d(x_icp, y), fit.rotation


#: The target and the object's first mapped view may differ in linear size (√area) by less
#: than this factor. Measured (√ of the target's area over the first frame mesh's): 0.96–1.2
#: for sheets and hats, 1.6–2.1 for closed beams (one side seen), 1.2 for a sheet half out
#: of view; a target in millimetres is 1000×, in centimetres 100×.
MAX_SCALE_RATIO = 10.0


def check_scale(mesh: Mesh, target: Mesh) -> float:
    """ρ = √(area of ``mesh`` / area of ``target``), refused when the two are not one size.

    Raises
    ------
    MappingError
        When the √areas differ by :data:`MAX_SCALE_RATIO` or more (a target in other units).
    """
    rho = float(np.sqrt(mesh.area / target.area)) if target.area > 0 else float("inf")
    if 1.0 / MAX_SCALE_RATIO < rho < MAX_SCALE_RATIO:
        return rho
    ratio = 1.0 / rho if rho > 0 else float("inf")
    size = f"{ratio:.0f}× the object's" if ratio > 1 else f"1/{1 / ratio:.0f} of the object's"
    msg = (
        f"the target's size is {size} (√area {target.area**0.5:.3g} "
        f"against {mesh.area**0.5:.3g} m on the first frame): both must be in metres "
        "(a target in millimetres is 1000×), and the target the same object's shape"
    )
    raise MappingError(msg)


def map_first_frame(
    mesh: Mesh,
    target: TargetModel,
    opts: MapperOptions,
    basis_ahead: tuple[SpectralBasis, float] | None = None,
) -> FrameResult:
    """Frame k = 1 (III-A): X(1) = retrieved points, ICP + nearest neighbour, eq. (10), ZoomOut.

    ``basis_ahead`` is ``frame_basis(mesh, opts)`` and its ms, if already solved.

    Raises
    ------
    MappingError
        If the mesh is too small or not connected, or not of the target's size
        (:func:`check_scale`); the caller may skip the frame.
    """
    t_all = time.perf_counter()
    rho = check_scale(mesh, target.mesh)  # before any work: a target in other units
    basis, t_basis = _basis_of(mesh, opts, None, basis_ahead)

    t0 = time.perf_counter()
    x = mesh.vertices
    y = target.vertices
    # the view's normals (camera-facing: outwards), for the ICP and the map on a closed target
    n_x = oriented_normals(mesh) if target.closed else None
    x_icp, pi0, r_icp = _initial_match(mesh, target, opts, n_x)
    if opts.normal_weight <= 0:
        n_x = None  # positions only in the map
    t_icp = _ms(t0)

    t0 = time.perf_counter()
    slant = _slant(opts, basis.evals, target, rho)
    j0 = slant_j(slant, opts.i_initial) if slant is not None else opts.i_initial
    c0 = fmap_from_pointwise(
        basis.evecs[:, : opts.i_initial], basis.mass, target.basis.evecs[:, :j0], pi0
    )
    # The extrinsic term uses the ICP-aligned points as they are (no previous map to fit).
    res = _map_to_target(
        basis.evecs,
        basis.mass,
        x_icp,
        c0,
        basis.evals,
        rho,
        mesh.area,
        target,
        opts,
        None,
        opts.first_extrinsic_weight,
        1,
        None,
        None if n_x is None else n_x @ r_icp.T,
    )
    for _ in range(opts.first_refits if target.closed else opts.first_refits_open):
        # Re-fit the extrinsic alignment to the map just found (affine: absorbs stretch that
        # the rigid ICP cannot) and refine again from it.
        # From 2/5 of I_max (the low modes are set by the map just found): started at full
        # size the re-fit skipped the ladder (twisted beam's first map 0.044 → 0.08); from
        # 4–6 one hat's first map slid (0.023 → 0.040); 10 was worse on one synthetic beam.
        i0 = max(opts.i_initial, (2 * opts.i_max) // 5)
        c1 = fmap_from_pointwise(
            basis.evecs[:, :i0], basis.mass, target.basis.evecs[:, :i0], res.pi_src_to_dst
        )
        res = _map_to_target(basis.evecs, basis.mass, x, c1, basis.evals, rho, mesh.area,
                             target, opts, res.pi_src_to_dst, opts.first_extrinsic_weight, 1,
                             None, n_x)  # fmt: skip
    t_map = _ms(t0)
    ids = np.arange(mesh.n_vertices, dtype=np.int64)
    w = np.zeros((mesh.n_vertices, 3))
    w[:, 0] = 1.0
    return FrameResult(
        k=1,
        tracked_points=x,
        pi_cur_to_tgt=res.pi_src_to_dst,
        fmap=res.fmap,
        j_per_i=res.j_per_i,
        error=x - y[res.pi_src_to_dst],
        n_retrieved=mesh.n_vertices,
        timings_ms={
            "basis": t_basis,
            "icp": t_icp,
            "track": 0.0,
            "map": t_map,
            "total": _ms(t_all),
        },
        basis=basis.evecs,
        evals=basis.evals,
        point_areas=basis.mass,
        track_vertices=np.repeat(ids[:, None], 3, axis=1),
        track_weights=w,
        retrieved=mesh,
        retrieved_basis=basis,
        rho=rho,
        tracked_edges=mesh.edges,
        tracked_boundary=mesh.boundary_vertices,
        isometric=abs(target.mesh.area / mesh.area - 1) < opts.isometric_tol,
        matched_ratio=matched_area(target.mesh, res.pi_src_to_dst) / mesh.area,
        first_pi=res.pi_src_to_dst,
    )


def _limit_hidden_moves(
    pi: NDArray[np.int64],
    pi_prev: NDArray[np.int64],
    visible: NDArray[np.bool_],
    target: TargetModel,
    max_move: float,
) -> NDArray[np.int64]:
    """Π(k) with each hidden point's image moved at most ``max_move`` √area from Π(k−1).

    A longer move is cut short: the point takes the target vertex nearest to the point
    ``max_move`` along the straight line from its previous image to its new one.
    """
    y = target.vertices
    r = max_move * float(np.sqrt(target.mesh.area))
    step = y[pi] - y[pi_prev]
    dist = np.linalg.norm(step, axis=1)
    far = ~visible & (dist > r)
    if not far.any():
        return pi
    aim = y[pi_prev[far]] + step[far] * (r / dist[far])[:, None]
    out = pi.copy()
    out[far] = nn_3d(aim, y, mesh_tree(target.mesh))
    return out


def _recent(moves: tuple[float, ...], move: float | None, keep: int = 3) -> tuple[float, ...]:
    """The last ``keep`` fitted moves, with this frame's (if known) appended."""
    return moves[-keep:] if move is None else (*moves, move)[-keep:]


def _hold(prev: FrameResult, target: TargetModel, opts: MapperOptions) -> float:
    """ε of the map's hysteresis this frame: ``map_hold`` on an open target that does not stretch."""
    if target.closed or abs(prev.matched_ratio - 1) >= opts.map_hold_tol:
        return 0.0
    return opts.map_hold


def map_next_frame(
    prev: FrameResult,
    mesh: Mesh,
    target: TargetModel,
    opts: MapperOptions,
    basis_ahead: tuple[SpectralBasis, float] | None = None,
) -> FrameResult:
    """Frame k > 1: basis tracking (III-B), warm start (III-C), refinement with slant (III-D).

    ``prev`` is not modified; on an error the caller keeps ``prev`` as the state.
    ``basis_ahead`` is ``frame_basis(mesh, opts, (prev.retrieved, prev.retrieved_basis))`` and
    its ms, if already solved.

    Raises
    ------
    MappingError
        If the mesh is too small or not connected (the caller may skip the frame).
    """
    t_all = time.perf_counter()
    i_up = opts.map_start

    # --- basis of the retrieved mesh, warm-started from the previous retrieved subspace.
    prev_ret = (prev.retrieved, prev.retrieved_basis)
    basis_ret, t_basis = _basis_of(mesh, opts, prev_ret, basis_ahead)

    # --- III-B: tracked points → retrieved points, eqs. (11)–(12), then (13)–(15).
    t0 = time.perf_counter()
    tracked = track_frame(prev, mesh, basis_ret, opts)
    carried, areas = tracked.carried, tracked.areas
    x, phi, visible = carried.points, carried.basis, carried.visible
    t_track = _ms(t0)

    # --- III-C warm start (16) and refinement (17)–(18) with the slanted J (19)–(20).
    t0 = time.perf_counter()
    rho = float(np.sqrt(areas.sum() / target.mesh.area))
    # Hidden rows are extrapolated: their weight in the functional map is an option.
    map_areas = areas * np.where(visible, 1.0, opts.hidden_map_weight)
    if opts.warm == "block":
        c0 = prev.fmap[:i_up, :i_up]
    else:
        c0 = fmap_from_pointwise(
            phi[:, :i_up], map_areas, target.basis.evecs[:, :i_up], prev.pi_cur_to_tgt
        )
    res = _map_to_target(
        phi,
        map_areas,
        x,
        c0,
        basis_ret.evals,
        rho,
        mesh.area,
        target,
        opts,
        prev.pi_cur_to_tgt,
        opts.map_extrinsic_weight(prev.isometric, target.turn_ambiguous(opts.symmetric_tol)),
        prev.k + 1,
        prev.pi_cur_to_tgt,
        tracked_normals(mesh, carried, target, opts),
        _hold(prev, target, opts),
        prev.first_pi,
    )
    t_map = _ms(t0)
    pi = res.pi_src_to_dst
    if opts.hidden_keep_map and not visible.all():
        # No observation of a hidden point's material: its target image stays what it was
        # (the map of an extrapolated basis row jumps; see docs/mapper.md).
        pi = np.where(visible, pi, prev.pi_cur_to_tgt)
    elif opts.hidden_max_move > 0 and not visible.all():
        pi = _limit_hidden_moves(pi, prev.pi_cur_to_tgt, visible, target, opts.hidden_max_move)
    return FrameResult(
        k=prev.k + 1,
        tracked_points=x,
        pi_cur_to_tgt=pi,
        fmap=res.fmap,
        j_per_i=res.j_per_i,
        error=x - target.vertices[pi],
        n_retrieved=mesh.n_vertices,
        timings_ms={"basis": t_basis, "track": t_track, "map": t_map, "total": _ms(t_all)},
        basis=phi,
        evals=basis_ret.evals,
        point_areas=areas,
        track_vertices=carried.vertex_ids,
        track_weights=carried.weights,
        retrieved=mesh,
        retrieved_basis=basis_ret,
        rho=rho,
        visible=visible,
        tracked_edges=prev.tracked_edges,
        tracked_boundary=prev.tracked_boundary,
        isometric=prev.isometric,
        matched_ratio=prev.matched_ratio,
        motion=x - prev.tracked_points,
        recent_moves=_recent(prev.recent_moves, carried.fitted_move),
        fit_rejected=carried.held,
        first_pi=prev.first_pi,
        fitted_move=carried.fitted_move,
    )


def ntc_map(result: FrameResult, target: TargetModel, opts: MapperOptions) -> NDArray[np.int64]:
    """Plain ZoomOut on the same tracked points and basis (the paper's NTC baseline).

    From C = identity (I_initial × I_initial), J = I, no warm start; returns Π_NTC (M,) int64.
    """
    res = refine(
        result.basis,
        result.point_areas,
        target.basis.evecs,
        np.eye(opts.i_initial),
        opts.i_max,
        step=opts.step,
        src_sample=sample_rows(result.n_tracked, opts, result.k),
        dst_sample=sample_rows(len(target.vertices), opts, 0),
    )
    return res.pi_src_to_dst


class TimeConsistentMapper:
    """Streams frames through the mapper; its only state is the last good :class:`FrameResult`.

    A frame that raises :class:`~tcmap_cli.errors.MappingError` leaves the state as it was, so
    the caller can skip it and continue.
    """

    def __init__(self, target: TargetModel | Mesh, options: MapperOptions | None = None) -> None:
        self.options = options or MapperOptions()
        self.target = (
            target
            if isinstance(target, TargetModel)
            else TargetModel.from_mesh(target, self.options)
        )
        self.last: FrameResult | None = None
        load_compiled()  # once per process, before the first frame rather than in the second
        load_nn_kernel()
        load_solve_kernel()
        load_track_kernel()

    def step(
        self, mesh: Mesh, basis_ahead: tuple[SpectralBasis, float] | None = None
    ) -> FrameResult:
        """Map one frame's retrieved mesh; returns (and keeps) its result.

        ``basis_ahead``: the mesh's basis and its ms if already solved, as :func:`frame_basis`
        does from the last result's retrieved mesh and basis (or from none on the first frame).
        """
        if self.last is None:
            res = map_first_frame(mesh, self.target, self.options, basis_ahead)
        else:
            res = map_next_frame(self.last, mesh, self.target, self.options, basis_ahead)
        self.last = res
        return res

    def ntc(self, result: FrameResult) -> NDArray[np.int64]:
        """Plain-ZoomOut map of the same tracked points (see :func:`ntc_map`)."""
        return ntc_map(result, self.target, self.options)
