"""The mapper's values: the target model and one frame's result (the state the next frame needs).

Shapes as in :mod:`tcmap_cli.mapping.tc`: the target N has N vertices, the tracked points X(k)
are M points, the retrieved mesh of frame k has M_ret(k) vertices.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import MappingError
from tcmap_cli.mapping.options import MapperOptions
from tcmap_cli.mapping.rigid import oriented_normals
from tcmap_cli.mesh import Mesh
from tcmap_cli.spectral import SpectralBasis, laplacian_basis

log = logging.getLogger(__name__)

__all__ = ["FrameResult", "TargetModel"]


@dataclass(frozen=True, eq=False)
class TargetModel:
    """The target shape and its eigenbasis, computed once.

    Attributes
    ----------
    mesh : the target mesh; ``mesh.vertices`` is Y (N, 3) float64, metres, camera optical frame.
    basis : its eigenbasis Φ^N (N, J_max), null vector dropped.
    """

    mesh: Mesh
    basis: SpectralBasis

    def turn_ambiguous(self, tol: float) -> bool:
        """Its first two nonzero eigenvalues within ``tol`` of each other (λ₂ ≤ (1 + tol) λ₁).

        A surface of revolution or a square: a symmetry carries one of the two eigenfunctions
        onto the other, so a spectral map can turn about it (``MapperOptions.symmetric_tol``).
        """
        ev = np.asarray(self.basis.evals, dtype=np.float64)
        return bool(ev.size >= 2 and ev[0] > 0 and ev[1] <= (1.0 + tol) * ev[0])

    @classmethod
    def from_mesh(cls, mesh: Mesh, options: MapperOptions | None = None) -> TargetModel:
        """Compute the target basis (``options.target_k`` eigenvectors, capped by the mesh size)."""
        opts = options or MapperOptions()
        k = min(opts.target_k, mesh.n_vertices - 3)
        if k < opts.i_max:
            msg = (
                f"target mesh has {mesh.n_vertices} vertices, too few for I_max = {opts.i_max} "
                f"(needs {opts.i_max + 3}; lower --i-max or give a finer target)"
            )
            raise MappingError(msg)
        if mesh.n_components > 1:
            kept = mesh.largest_component()
            log.warning(
                "target mesh has %d connected components: mapping to the largest "
                "(%d of %d vertices)",
                mesh.n_components,
                kept.n_vertices,
                mesh.n_vertices,
            )
            mesh = kept
        return cls(mesh, laplacian_basis(mesh, k))

    @property
    def vertices(self) -> NDArray[np.float64]:
        """Y (N, 3) float64, metres."""
        return self.mesh.vertices

    @cached_property
    def closed(self) -> bool:
        """The target has no boundary (a solid's whole surface, e.g. a beam)."""
        return not bool(self.mesh.boundary_vertices.any())

    @cached_property
    def normals(self) -> NDArray[np.float64]:
        """(N, 3) float64 unit vertex normals, camera frame: outwards on a closed target."""
        return oriented_normals(self.mesh)


@dataclass(frozen=True, eq=False)
class FrameResult:
    """The mapper's output for one frame, and the state the next frame starts from.

    Attributes
    ----------
    k : frame number in the mapped sequence, 1-based.
    tracked_points : X(k) (M, 3) float64, metres, camera optical frame.
    pi_cur_to_tgt : Π(k) (M,) int64, target vertex matched to each tracked point.
    fmap : C(I_max, k) (I_max, J) float64.
    j_per_i : (S,) int64, the J used after each increment of I in the map refinement.
    error : E(k) = X(k) − Y[Π(k)] (M, 3) float64, metres (eq. 21).
    n_retrieved : M_ret(k), vertices of the retrieved mesh.
    timings_ms : per-stage wall time in ms ("basis", "track", "map", "total"; "icp" at k = 1).
    basis : Φ^M(k) (M, I_max) float64, the time-consistent basis on the tracked points.
    evals : λ^M(k) (I_max,) float64, 1/m².
    point_areas : A^M(k) (M,) float64, m², weights of the tracked points (sum = retrieved area).
    track_vertices : (M, 3) int64, retrieved-mesh vertices each tracked point is interpolated
        from (Π^M(k) as a sparse matrix; in vertex tracking the three are equal).
    track_weights : (M, 3) float64, the barycentric weights.
    retrieved : the retrieved mesh of frame k.
    retrieved_basis : its own eigenbasis (kept to warm-start the next solve).
    rho : ρ(k) = sqrt(area(M(k)) / area(N)) (eq. 19).
    visible : (M,) bool, False for tracked points whose material is not on the retrieved
        surface (carried by the smooth displacement field, see :mod:`tcmap_cli.mapping.track`);
        None = all visible.
    tracked_edges : (E, 2) int64, pairs of tracked points joined by an edge of the first
        frame's mesh (the tracked points' own connectivity; None = unknown).
    tracked_boundary : (M,) bool, tracked points on that mesh's boundary.
    isometric : the target's area is within ``isometric_tol`` of the first retrieved area: the
        deformation is taken as bending without stretch, and the strain fit runs every frame.
    matched_ratio : area of the target faces matched by the first frame's map (two or more
        vertices matched) over the first retrieved area; gates ``MapperOptions.map_hold``.
    motion : (M, 3) float64, metres, X(k) − X(k−1): how far each tracked point moved in this
        frame (None at k = 1). A frame whose displacement fit is rejected repeats it.
    recent_moves : metres, the median move the displacement fit gave the points it was
        fitted on, in each of the last (up to) three frames, rejected or not, oldest first
        (empty at k = 1); the next frame's fit is checked against their median
        (``MapperOptions.max_speedup``).
    first_pi : Π(1) (M,) int64, the first frame's map (the extrinsic alignment keeps the
        extent of its images, ``extrinsic_spread_tol``).
    fit_rejected : this frame's displacement fit was rejected as implausibly fast
        (``max_speedup``): the tracked points moved as in the frame before.
    fitted_move : metres, this frame's entry of ``recent_moves`` (the median move its fit gave
        the points it was fitted on, rejected or not); None at k = 1 or without fit rows.
    """

    k: int
    tracked_points: NDArray[np.float64]
    pi_cur_to_tgt: NDArray[np.int64]
    fmap: NDArray[np.float64]
    j_per_i: NDArray[np.int64]
    error: NDArray[np.float64]
    n_retrieved: int
    timings_ms: dict[str, float]
    basis: NDArray[np.float64] = field(repr=False)
    evals: NDArray[np.float64] = field(repr=False)
    point_areas: NDArray[np.float64] = field(repr=False)
    track_vertices: NDArray[np.int64] = field(repr=False)
    track_weights: NDArray[np.float64] = field(repr=False)
    retrieved: Mesh = field(repr=False)
    retrieved_basis: SpectralBasis = field(repr=False)
    rho: float = 1.0
    visible: NDArray[np.bool_] | None = field(default=None, repr=False)
    tracked_edges: NDArray[np.int64] | None = field(default=None, repr=False)
    tracked_boundary: NDArray[np.bool_] | None = field(default=None, repr=False)
    isometric: bool = False
    matched_ratio: float = 1.0
    motion: NDArray[np.float64] | None = field(default=None, repr=False)
    recent_moves: tuple[float, ...] = ()
    fit_rejected: bool = False
    first_pi: NDArray[np.int64] | None = field(default=None, repr=False)
    fitted_move: float | None = None

    @property
    def visible_mask(self) -> NDArray[np.bool_]:
        """(M,) bool: ``visible``, all True when not set."""
        if self.visible is None:
            return np.ones(self.n_tracked, dtype=bool)
        return self.visible

    @property
    def error_vector(self) -> NDArray[np.float64]:
        """e(k) (3M,) float64, metres: E(k) flattened row-major (eq. 22)."""
        return self.error.reshape(-1)

    @property
    def error_norm(self) -> float:
        """‖e(k)‖, metres."""
        return float(np.linalg.norm(self.error))

    @property
    def n_tracked(self) -> int:
        """M."""
        return int(self.tracked_points.shape[0])
