"""Analytic deforming sheets with exact correspondences, for tests and benchmarks.

A sheet is parametrised by material coordinates ``uv`` (metres, u ∈ [0, width], v ∈ [0, height]).
Each frame re-samples it (a jittered grid with a different vertex count and order, Delaunay
triangulated in ``uv``), deforms it analytically and adds noise, so a point's material
coordinates, and therefore its exact image on the target, are known. The target is the last
deformation state sampled on a regular grid.

Deformations: ``bend`` (isometric: the sheet rolls onto a cylinder whose curvature grows),
``stretch`` (a beam stretched along its length, non-isometric), ``bend-twist`` (bend plus a rigid
turn of the whole sheet).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import Delaunay
from scipy.spatial.transform import Rotation

from tcmap_cli.mapping.state import FrameResult
from tcmap_cli.mesh import Mesh

__all__ = [
    "SheetMotion",
    "SyntheticSequence",
    "bent_copy",
    "make_sequence",
    "sample_sheet",
    "score_sequence",
]


@dataclass(frozen=True)
class SheetMotion:
    """A sheet and how it deforms over normalised time τ ∈ [0, 1].

    Attributes
    ----------
    kind : "bend", "stretch" or "bend-twist".
    width, height : material size, metres.
    bend_angle : total angle the sheet's length subtends at τ = 1, radians.
    stretch : relative elongation along u at τ = 1 ("stretch" only).
    distance : camera-to-sheet distance, metres (along the optical axis).
    tilt : rotation of the sheet about the camera x axis, radians.
    twist : extra rotation about the camera y axis at τ = 1, radians ("bend-twist").
    """

    kind: Literal["bend", "stretch", "bend-twist"] = "bend"
    width: float = 0.30
    height: float = 0.20
    bend_angle: float = 2.0
    stretch: float = 0.18
    distance: float = 0.6
    tilt: float = 0.35
    twist: float = 0.35

    def position(self, uv: NDArray[np.float64], tau: float) -> NDArray[np.float64]:
        """(n, 3) float64, metres, camera optical frame: where material points ``uv`` are at τ."""
        u = uv[:, 0] - self.width / 2
        v = uv[:, 1] - self.height / 2
        if self.kind == "stretch":
            s = 1.0 + self.stretch * tau
            kappa = 0.6 / self.width * tau  # a slight bend so the beam is not planar
            x, z = _bend(s * u, kappa)
        else:
            kappa = self.bend_angle / self.width * tau
            x, z = _bend(u, kappa)
        local = np.column_stack([x, v, z])
        rot = Rotation.from_rotvec([self.tilt, 0.0, 0.0])
        if self.kind == "bend-twist":
            rot = Rotation.from_rotvec([0.0, self.twist * tau, 0.0]) * rot
        return rot.apply(local) + np.array([0.0, 0.0, self.distance])


def _bend(u: NDArray[np.float64], kappa: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Arc-length ``u`` rolled onto a circle of curvature ``kappa`` (isometric), bulging to +z."""
    if abs(kappa) < 1e-9:
        return u.copy(), np.zeros_like(u)
    theta = kappa * u
    return np.sin(theta) / kappa, (1.0 - np.cos(theta)) / kappa


def sample_sheet(
    width: float,
    height: float,
    n_nodes: int,
    rng: np.random.Generator | None = None,
    jitter: float = 0.3,
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """A jittered grid of about ``n_nodes`` points on the rectangle, Delaunay-triangulated.

    Returns ``uv`` (n, 2) float64 metres and ``faces`` (f, 3) int64. With ``rng=None`` the grid
    is regular. Boundary points move only along the boundary, so the outline stays a rectangle.
    """
    nx = max(3, round(np.sqrt(n_nodes * width / height)))
    ny = max(3, round(n_nodes / nx))
    gu, gv = np.meshgrid(np.linspace(0, width, nx), np.linspace(0, height, ny))
    uv = np.column_stack([gu.ravel(), gv.ravel()])
    if rng is not None and jitter > 0:
        du, dv = width / (nx - 1), height / (ny - 1)
        j = rng.uniform(-jitter, jitter, uv.shape) * [du, dv]
        on_u = np.isclose(uv[:, 0], 0) | np.isclose(uv[:, 0], width)
        on_v = np.isclose(uv[:, 1], 0) | np.isclose(uv[:, 1], height)
        j[on_u, 0] = 0.0
        j[on_v, 1] = 0.0
        uv = uv + j
    faces = Delaunay(uv).simplices.astype(np.int64)
    # Orient counter-clockwise in uv.
    a, b, c = uv[faces[:, 0]], uv[faces[:, 1]], uv[faces[:, 2]]
    cross = (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]
    faces[cross < 0] = faces[cross < 0][:, [0, 2, 1]]
    keep = np.abs(cross) > 1e-12 * width * height
    return uv, faces[keep]


@dataclass(frozen=True, eq=False)
class SyntheticSequence:
    """Frames of a deforming sheet with exact material coordinates.

    Attributes
    ----------
    motion : the deformation.
    frames : per-frame meshes (M_ret(k) vertices, noisy, camera optical frame, metres).
    frame_uv : per-frame (M_ret(k), 2) material coordinates of the vertices.
    taus : (K,) float64, normalised time of each frame.
    target : the target mesh (the τ = 1 state on a regular grid, noise-free).
    target_uv : (N, 2) material coordinates of the target vertices.
    """

    motion: SheetMotion
    frames: tuple[Mesh, ...]
    frame_uv: tuple[NDArray[np.float64], ...]
    taus: NDArray[np.float64]
    target: Mesh
    target_uv: NDArray[np.float64]


def make_sequence(
    motion: SheetMotion | None = None,
    *,
    n_frames: int = 30,
    n_nodes: int = 500,
    target_nodes: int | None = None,
    noise: float = 0.0005,
    seed: int = 0,
) -> SyntheticSequence:
    """Sample ``n_frames`` frames from τ = 0 to 1; vertex count varies ±10 % per frame."""
    motion = motion or SheetMotion()
    rng = np.random.default_rng(seed)
    taus = np.linspace(0.0, 1.0, n_frames)
    frames = []
    uvs = []
    for tau in taus:
        n_k = int(n_nodes * rng.uniform(0.9, 1.1))
        uv, faces = sample_sheet(motion.width, motion.height, n_k, rng)
        inv = _shuffle(len(uv), rng)
        uv = uv[np.argsort(inv)]
        faces = inv[faces]
        pts = motion.position(uv, float(tau)) + rng.normal(0.0, noise, (len(uv), 3))
        frames.append(Mesh(pts, faces))
        uvs.append(uv)
    t_uv, t_faces = sample_sheet(motion.width, motion.height, target_nodes or n_nodes, None)
    target = Mesh(motion.position(t_uv, 1.0), t_faces)
    return SyntheticSequence(motion, tuple(frames), tuple(uvs), taus, target, t_uv)


def _shuffle(n: int, rng: np.random.Generator) -> NDArray[np.int64]:
    """A random vertex renumbering: old vertex i becomes new vertex ``inv[i]``."""
    perm = rng.permutation(n)
    inv = np.empty_like(perm)
    inv[perm] = np.arange(n)
    return inv


def bent_copy(
    n_nodes: int = 500, seed: int = 0, bend_angle: float = 2.5
) -> tuple[Mesh, Mesh, NDArray[np.int64]]:
    """A jittered flat sheet, an isometrically bent copy with shuffled vertices, and the truth.

    Returns ``(src, dst, gt_src_to_dst)``: src vertex i is dst vertex ``gt_src_to_dst[i]``.
    """
    rng = np.random.default_rng(seed)
    motion = SheetMotion(kind="bend", bend_angle=bend_angle)
    uv, faces = sample_sheet(motion.width, motion.height, n_nodes, rng)
    inv = _shuffle(len(uv), rng)
    src = Mesh(motion.position(uv, 0.0), faces)
    dst = Mesh(motion.position(uv, 1.0)[np.argsort(inv)], inv[faces])
    return src, dst, inv


def score_sequence(
    seq: SyntheticSequence,
    results: list[FrameResult],
    pis: list[NDArray[np.int64]] | None = None,
) -> dict[str, NDArray[np.float64]]:
    """Accuracy against ground truth, per frame, in units of √(target area).

    ``results[k]`` is frame k's result; ``pis`` optionally replaces each frame's point map (to
    score the NTC map on the same tracked points).

    Returns arrays of length K: ``map_error`` (mean over tracked points of |Y[π] − true image of
    the material point the tracked point sits on now|), ``drift`` (median distance, on the
    target, between each tracked point's current and first-frame material point), ``jump_frac``
    (fraction of points whose matched target point moved > 0.1·√area since the previous frame;
    0 at k = 1).
    """
    scale = np.sqrt(seq.target.area)
    y = seq.target.vertices
    first_img = None
    prev_pi = None
    out: dict[str, list[float]] = {"map_error": [], "drift": [], "jump_frac": []}
    for idx, res in enumerate(results):
        frame_no = res.k - 1
        uv = seq.frame_uv[frame_no]
        mat = np.einsum("mk,mkd->md", res.track_weights, uv[res.track_vertices])
        img = seq.motion.position(mat, 1.0)
        pi = res.pi_cur_to_tgt if pis is None else pis[idx]
        out["map_error"].append(float(np.linalg.norm(y[pi] - img, axis=1).mean() / scale))
        if first_img is None:
            first_img = img
        out["drift"].append(float(np.median(np.linalg.norm(img - first_img, axis=1)) / scale))
        if prev_pi is None:
            out["jump_frac"].append(0.0)
        else:
            jump = np.linalg.norm(y[pi] - y[prev_pi], axis=1) > 0.1 * scale
            out["jump_frac"].append(float(jump.mean()))
        prev_pi = pi
    return {k: np.asarray(v) for k, v in out.items()}
