"""ZoomOut (Melzi et al. 2019; paper eqs. 8–9, 11–12, 17–18) as one reusable refinement loop.

Directions. ``src`` is the shape whose rows we map (the current shape M, or the previous frame's
tracked points in the basis-tracking step); ``dst`` is where they land (the target N, or the
newly retrieved points). ``pi_src_to_dst[m]`` is the ``dst`` row matched to ``src`` row m and the
functional map ``C`` (I, J) satisfies ``Φ_src[:, :I] C ≈ Π Φ_dst[:, :J]``: it carries ``dst``
coefficients to ``src`` coefficients (pyFM calls it ``FM_12`` with mesh 1 = dst, mesh 2 = src).

* pointwise step (8): for each row of ``Φ_src[:, :I]``, the nearest row of ``Φ_dst[:, :J] Cᵀ``;
* functional step (9): ``C = Φ_src[:, :I]ᵀ diag(A_src) Φ_dst[Π, :J]``.

References
----------
S. Melzi, J. Ren, E. Rodolà, A. Sharma, P. Wonka, M. Ovsjanikov, "ZoomOut: Spectral Upsampling
for Efficient Shape Correspondence", ACM TOG 38(6), 2019, doi:10.1145/3355089.3356524.
I. Cuiral-Zueco, G. López-Nicolás, "Time Consistent Surface Mapping for Deformable Object Shape
Control", IEEE T-ASE, 2025, doi:10.1109/TASE.2025.3529180.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import MappingError
from tcmap_cli.mapping.nn import argmax_rows, local_argmax, nn_brute, nn_local
from tcmap_cli.spectral import SpectralBasis

__all__ = ["Slant", "ZoomOutResult", "fmap_from_pointwise", "refine", "slant_j", "zoomout"]


@dataclass(frozen=True, eq=False)
class ZoomOutResult:
    """Outcome of a ZoomOut refinement.

    Attributes
    ----------
    pi_src_to_dst : (M,) int64, index of the ``dst`` row matched to each ``src`` row.
    fmap : (I, J) float64, the final functional map ``C`` (dst coefficients → src coefficients).
    j_per_i : (S,) int64, the J used after each increment of I (equal to I without slant).
    n_queries : int, number of pointwise (nearest-neighbour) steps done.
    rows : (R,) int64, the ``src`` rows ``pi_src_to_dst`` refers to (then of shape (R,)), when
        the final step matched only some rows (``final_rows``); None = all rows.
    """

    pi_src_to_dst: NDArray[np.int64]
    fmap: NDArray[np.float64]
    j_per_i: NDArray[np.int64]
    n_queries: int
    rows: NDArray[np.int64] | None = None


@dataclass(frozen=True, eq=False)
class Slant:
    """Slanted-diagonal rule (paper III-D, eq. 20): J = max{r : λ_dst[r] ≤ λ_src[I] ρ}.

    Attributes
    ----------
    evals_src : (I_max,) float64, 1/m², eigenvalues of the src basis.
    evals_dst : (J_max,) float64, 1/m², eigenvalues of the dst basis.
    rho : float, sqrt(area_src / area_dst) (eq. 19).
    """

    evals_src: NDArray[np.float64]
    evals_dst: NDArray[np.float64]
    rho: float


def slant_j(slant: Slant, i: int) -> int:
    """J for a basis size ``i`` (1-based count of src eigenvectors), clipped to [1, J_max]."""
    j = int(np.searchsorted(slant.evals_dst, slant.evals_src[i - 1] * slant.rho, side="right"))
    return max(1, min(j, len(slant.evals_dst)))


def fmap_from_pointwise(
    phi_src: NDArray[np.float64],
    area_src: NDArray[np.float64],
    phi_dst: NDArray[np.float64],
    pi_src_to_dst: NDArray[np.int64],
) -> NDArray[np.float64]:
    """Eq. (9): ``C = Φ_srcᵀ diag(A_src) Φ_dst[Π]`` with the given column counts, shape (I, J)."""
    return phi_src.T @ (area_src[:, None] * phi_dst[pi_src_to_dst])


def _pointwise(
    phi_src_i: NDArray[np.float64],
    phi_dst_j: NDArray[np.float64],
    fmap: NDArray[np.float64],
    extra_src: NDArray[np.float64] | None,
    extra_dst: NDArray[np.float64] | None,
    local: tuple[NDArray[np.int64], NDArray[np.int64]] | None = None,
) -> NDArray[np.int64]:
    """Nearest row of ``Φ_dst Cᵀ`` (with the extrinsic columns); near ``local`` = (guess, table)."""
    q = phi_src_i
    p = phi_dst_j @ fmap.T
    if extra_src is not None and extra_dst is not None:
        q = np.concatenate([q, extra_src], axis=1)
        p = np.concatenate([p, extra_dst], axis=1)
    if local is not None:
        return nn_local(q, p, *local)
    return nn_brute(q, p)


#: Largest src × dst block (entries) for which the intermediate steps keep a dense score matrix.
DENSE_BLOCK = 1_500_000


def _query_block(
    phi_src: NDArray[np.float64], extra_src: NDArray[np.float64] | None
) -> tuple[NDArray[np.float32], int]:
    """Augmented query rows [1 | q_e | Φ_src] (M, lead + I_max) float32, and lead = 1 + e.

    Level I scores the first ``lead + I`` columns (a view), in both step classes below.
    """
    lead = 1 + (0 if extra_src is None else extra_src.shape[1])
    q = np.empty((phi_src.shape[0], lead + phi_src.shape[1]), dtype=np.float32)
    q[:, 0] = 1.0
    if extra_src is not None:
        q[:, 1:lead] = extra_src
    q[:, lead:] = phi_src
    return q, lead


class _DenseSteps:
    """Intermediate pointwise steps as one augmented matrix product each.

    argmin_p ‖q − p‖² = argmax_p (q·p − ½‖p‖²), and with the extrinsic columns (q_e, p_e) the
    score gains q_e·p_e − ½‖p_e‖². Both extra terms fold into the product: the queries get the
    columns [1, q_e] and the points [−½(‖p‖² + ‖p_e‖²), p_e], so each level costs one
    (M × (I + 4))(· × N) float32 product and an argmax. The points are kept transposed
    (features × N) in buffers allocated once, so a level writes ``C Φ_dstᵀ`` in place and
    nothing is concatenated or converted per level.
    """

    def __init__(
        self,
        phi_src: NDArray[np.float64],
        phi_dst: NDArray[np.float64],
        extra_src: NDArray[np.float64] | None,
        extra_dst: NDArray[np.float64] | None,
    ) -> None:
        m, n = phi_src.shape[0], phi_dst.shape[0]
        extras = None if extra_src is None or extra_dst is None else (extra_src, extra_dst)
        self.q, self.lead = _query_block(phi_src, None if extras is None else extras[0])
        # Point block, transposed: row 0 = −½(‖p‖² + ‖p_e‖²), then p_eᵀ, then (C Φ_dstᵀ).
        self.phi_dst_t = np.ascontiguousarray(phi_dst.T, dtype=np.float32)  # (J_max, N)
        self.pt = np.empty((self.lead + phi_src.shape[1], n), dtype=np.float32)
        self.half_ed2: NDArray[np.float32] | float = 0.0
        if extras is not None:
            self.pt[1 : self.lead] = extras[1].T
            ed = self.pt[1 : self.lead]
            self.half_ed2 = 0.5 * np.einsum("in,in->n", ed, ed)
        self.score = np.empty((m, n), dtype=np.float32)

    def __call__(self, i: int, j: int, fmap: NDArray[np.float64]) -> NDArray[np.int64]:
        """Nearest dst row (of ``Φ_dst[:, :j] Cᵀ``) of each src row at level ``i``."""
        p_t = self.pt[self.lead : self.lead + i]  # (i, N), contiguous rows
        np.matmul(fmap.astype(np.float32), self.phi_dst_t[:j], out=p_t)
        head = self.pt[0]
        np.einsum("in,in->n", p_t, p_t, out=head)
        head *= -0.5
        head -= self.half_ed2
        np.matmul(self.q[:, : self.lead + i], self.pt[: self.lead + i], out=self.score)
        return np.argmax(self.score, axis=1)


class _LocalSteps:
    """Pointwise steps searched near a guess (:func:`~tcmap_cli.mapping.nn.local_argmax`).

    Same augmented scores as :class:`_DenseSteps`, with the points kept row by row: row n of
    ``p`` is [−½(‖p‖² + ‖p_e‖²), p_e, (Φ_dst Cᵀ)[n]], so that each candidate is one contiguous
    read. Each src row is scored only against the dst rows of ``table`` around its guess.
    """

    def __init__(
        self,
        phi_src: NDArray[np.float64],
        phi_dst: NDArray[np.float64],
        extra_src: NDArray[np.float64] | None,
        extra_dst: NDArray[np.float64] | None,
        table: NDArray[np.int64],
    ) -> None:
        n = phi_dst.shape[0]
        e = 0 if extra_src is None or extra_dst is None else extra_src.shape[1]
        self.q, self.lead = _query_block(phi_src, extra_src if e else None)
        self.phi_dst = np.ascontiguousarray(phi_dst, dtype=np.float32)  # (N, J_max)
        self.p = np.empty((n, self.lead + phi_src.shape[1]), dtype=np.float32)
        self.half_ed2: NDArray[np.float32] | float = 0.0
        if e and extra_dst is not None:
            self.p[:, 1 : self.lead] = extra_dst
            ed = self.p[:, 1 : self.lead]
            self.half_ed2 = 0.5 * np.einsum("ni,ni->n", ed, ed)
        self.table = table
        self.brute = False

    def __call__(
        self, i: int, j: int, fmap: NDArray[np.float64], guess: NDArray[np.int64] | None
    ) -> NDArray[np.int64]:
        """Best dst row (of ``Φ_dst[:, :j] Cᵀ``) of each src row at level ``i``, near ``guess``.

        Without a guess, among all dst rows (one product and an argmax per block of rows).
        """
        proj = self.phi_dst[:, :j] @ fmap.T.astype(np.float32)  # (N, i)
        self.p[:, self.lead : self.lead + i] = proj
        head = np.einsum("ni,ni->n", proj, proj)
        head *= -0.5
        head -= self.half_ed2
        self.p[:, 0] = head
        d = self.lead + i
        if guess is None or self.brute:
            return argmax_rows(self.q, self.p, d, np.arange(len(self.q)))
        pi, passed = local_argmax(self.q, self.p, d, guess, self.table)
        # A failed check (brute force's matches returned) means the matches jump between
        # levels here: the later levels search all rows too.
        self.brute = not passed
        return pi


#: One pointwise step of a refinement: (I, J, C, each src row's guess or None) → matches.
_Search = Callable[[int, int, NDArray[np.float64], NDArray[np.int64] | None], NDArray[np.int64]]


def _level_search(
    phi_src: NDArray[np.float64],
    phi_dst: NDArray[np.float64],
    extra_src: NDArray[np.float64] | None,
    extra_dst: NDArray[np.float64] | None,
    table: NDArray[np.int64] | None,
) -> _Search:
    """The search of a refinement's pointwise steps: local with a table, else brute force."""
    if table is not None:
        return _LocalSteps(phi_src, phi_dst, extra_src, extra_dst, table)
    if phi_src.shape[0] * phi_dst.shape[0] <= DENSE_BLOCK:
        dense = _DenseSteps(phi_src, phi_dst, extra_src, extra_dst)
        return lambda i, j, fmap, _guess: dense(i, j, fmap)
    return lambda i, j, fmap, _guess: _pointwise(
        phi_src[:, :i], phi_dst[:, :j], fmap, extra_src, extra_dst
    )


def _check_refine(
    phi_src: NDArray[np.float64],
    phi_dst: NDArray[np.float64],
    i_max: int,
    step: int,
    neighbours: NDArray[np.int64] | None,
) -> None:
    """Raise :class:`MappingError` for arguments :func:`refine` cannot work with."""
    if phi_src.shape[1] < i_max:
        msg = f"src basis has {phi_src.shape[1]} vectors, fewer than I_max = {i_max}"
        raise MappingError(msg)
    if step < 1:
        msg = f"step must be ≥ 1, got {step}"
        raise MappingError(msg)
    if neighbours is not None and neighbours.shape[0] != phi_dst.shape[0]:
        msg = f"neighbour table has {neighbours.shape[0]} rows for {phi_dst.shape[0]} dst rows"
        raise MappingError(msg)


def _sampled(
    phi_src: NDArray[np.float64],
    area_src: NDArray[np.float64],
    phi_dst: NDArray[np.float64],
    extra_src: NDArray[np.float64] | None,
    extra_dst: NDArray[np.float64] | None,
    src_sample: NDArray[np.int64] | None,
    dst_sample: NDArray[np.int64] | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
           NDArray[np.float64] | None, NDArray[np.float64] | None]:  # fmt: skip
    """The rows :func:`refine`'s intermediate steps use, on the samples.

    Returns (Φ_src, areas, Φ_dst, extra_src, extra_dst) restricted to the sampled rows (all
    rows where a sample is None); the sampled src areas are rescaled to the full area.
    """
    if src_sample is None:
        ph_s, a_s = phi_src, area_src
        ex_s = extra_src
    else:
        ph_s, a_s = phi_src[src_sample], area_src[src_sample]
        a_s = a_s * (area_src.sum() / a_s.sum())
        ex_s = None if extra_src is None else extra_src[src_sample]
    if dst_sample is None:
        return ph_s, a_s, phi_dst, ex_s, extra_dst
    ex_d = None if extra_dst is None else extra_dst[dst_sample]
    return ph_s, a_s, phi_dst[dst_sample], ex_s, ex_d


def refine(
    phi_src: NDArray[np.float64],
    area_src: NDArray[np.float64],
    phi_dst: NDArray[np.float64],
    fmap0: NDArray[np.float64],
    i_max: int,
    *,
    step: int = 1,
    slant: Slant | None = None,
    extra_src: NDArray[np.float64] | None = None,
    extra_dst: NDArray[np.float64] | None = None,
    final_pointwise: bool = True,
    src_sample: NDArray[np.int64] | None = None,
    dst_sample: NDArray[np.int64] | None = None,
    final_rows: NDArray[np.int64] | None = None,
    prior: NDArray[np.int64] | None = None,
    neighbours: NDArray[np.int64] | None = None,
) -> ZoomOutResult:
    """Grow and refine ``fmap0`` (I0, J0) up to I = ``i_max`` (Algorithm 1, lines 10–15).

    Parameters
    ----------
    phi_src : (M, ≥ i_max) float64, src basis (rows = src points).
    area_src : (M,) float64, m², lumped areas of the src points.
    phi_dst : (N, J_max) float64, dst basis.
    fmap0 : (I0, J0) float64, initial functional map.
    i_max : final number of src eigenvectors.
    step : increment of I per iteration (1 in the paper; the authors' code allows 4).
    slant : the rule of eq. (20) for J; without it J = I (classic ZoomOut).
    extra_src, extra_dst : (M, e), (N, e) float64, optional extrinsic features appended to both
        sides of every pointwise step (scaled by the caller).
    final_pointwise : do a last pointwise step with the final C, so that the returned map is
        the one C(I_max) induces (ZoomOut's usual output). Otherwise it is the map C was
        computed from.
    src_sample, dst_sample : optional row subsets (int64 indices) used by the intermediate
        steps on large meshes (ZoomOut's subsampling): C is estimated from the sampled src rows
        (areas rescaled to the full area) matched among the sampled dst rows; the final
        pointwise step is done on all rows.
    final_rows : optional src rows (int64 indices): the final pointwise step matches only
        these (among all dst rows) and the result says so in ``rows``; for callers that use
        the matches as samples of a smooth field (a 5000-row final step is 5000 × 5000).
    neighbours : (N, K) int64, each dst row's K nearest dst rows (itself first), e.g.
        :func:`~tcmap_cli.mapping.surface.mesh_neighbours`. Then the pointwise steps after the
        first search near each row's match of the step before instead of among all dst rows
        (:func:`~tcmap_cli.mapping.nn.local_argmax`); steps on a dst subsample stay brute force.
    prior : (M,) int64, a guess of each src row's dst match (e.g. the previous frame's), for
        the final step of a subsampled refinement: with ``neighbours`` it searches near the
        row's last match, or near this guess for rows outside the sample (None: brute force).
    """
    _check_refine(phi_src, phi_dst, i_max, step, neighbours)
    fmap = np.asarray(fmap0, dtype=np.float64)
    i, j = fmap.shape
    j_max = phi_dst.shape[1]
    js: list[int] = []
    n_q = 0
    # Rows the intermediate steps work on (all of them unless subsampled).
    s_rows = src_sample if src_sample is not None else slice(None)
    ph_s, a_s, ph_d, ex_s, ex_d = _sampled(phi_src, area_src, phi_dst, extra_src, extra_dst,
                                           src_sample, dst_sample)  # fmt: skip
    # With a neighbour table, the first level searches all dst rows and every later one near
    # the level before's matches (started at the previous frame's map, the levels got stuck
    # where that map was wrong). ``guess``: each src row's latest match, for the final step of
    # a subsampled refinement (rows outside the sample keep ``prior``).
    table = neighbours if dst_sample is None else None
    search = _level_search(ph_s, ph_d, ex_s, ex_d, table)
    guess = None if prior is None or neighbours is None else np.array(prior, dtype=np.int64)
    # Eq. (9) per level as (Φ_srcᵀ diag(A))[:I] Φ_dst[Π, :J]: the weighted transpose once.
    ph_s_wt = np.ascontiguousarray((a_s[:, None] * ph_s[:, :i_max]).T)  # (I_max, M)
    pi = np.zeros(ph_s.shape[0], dtype=np.int64)
    while i < i_max:
        pi = search(i, j, fmap, pi if n_q and table is not None else None)
        if dst_sample is not None:
            pi = dst_sample[pi]
        if guess is not None:
            guess[s_rows] = pi
        n_q += 1
        i = min(i + step, i_max)
        j = slant_j(slant, i) if slant is not None else min(i, j_max)
        js.append(j)
        fmap = ph_s_wt[:i] @ phi_dst[pi, :j]
    rows = None
    if final_rows is not None:
        ex_f = None if extra_src is None else extra_src[final_rows]
        loc_f = None if guess is None or neighbours is None else (guess[final_rows], neighbours)
        pi = _pointwise(phi_src[final_rows, :i], phi_dst[:, :j], fmap, ex_f, extra_dst, loc_f)
        rows = final_rows
        n_q += 1
    elif final_pointwise or n_q == 0 or src_sample is not None:
        if src_sample is None and dst_sample is None:  # the levels' search covers every row
            pi = search(i, j, fmap, pi if n_q and table is not None else None)
        else:
            local = None if guess is None or neighbours is None else (guess, neighbours)
            pi = _pointwise(phi_src[:, :i], phi_dst[:, :j], fmap, extra_src, extra_dst, local)
        n_q += 1
    return ZoomOutResult(pi, fmap, np.asarray(js, dtype=np.int64), n_q, rows)


def zoomout(
    src: SpectralBasis,
    dst: SpectralBasis,
    *,
    i_start: int = 4,
    i_max: int = 30,
    fmap0: NDArray[np.float64] | None = None,
    step: int = 1,
) -> ZoomOutResult:
    """Plain ZoomOut between two bases, from ``fmap0`` or the identity of size ``i_start``.

    J = I throughout (no slant); ``dst`` needs at least ``i_max`` eigenvectors.
    """
    if dst.k < i_max or src.k < i_max:
        msg = f"both bases need ≥ {i_max} eigenvectors (src {src.k}, dst {dst.k})"
        raise MappingError(msg)
    c0 = np.eye(i_start) if fmap0 is None else np.asarray(fmap0, dtype=np.float64)
    return refine(src.evecs, src.mass, dst.evecs, c0, i_max, step=step)
