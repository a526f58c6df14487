"""The shape-control law of the paper's section IV-A, as pure functions on frozen buffers.

Each gripper g keeps the last B actions ``U_g`` (6, B) and the changes they caused ``ΔX_g``
(3M, B), newest first (column 0). The interaction matrix is estimated by eq. (24) and the action
by eq. (25)::

    L̂_g = ΔX_g U_gᵀ (U_g U_gᵀ + γ I₆)⁻¹          (3M, 6)
    u_g = −α L̂_g⁺ e                              (6,)

The paper prints "− γ I₆" in (24); a Tikhonov term is "+ γ" (with − γ a near-singular U Uᵀ gets
worse), so tcmap uses + γ (``docs/mapper.md``). For a good estimate L̂ = L the error obeys
Δe = −α e (eq. 26): it decays geometrically by (1 − α) per iteration.

Hidden tracked points (material not visible in the frame) keep their rows in e and ΔX with the
positions the mapper carried them to, so every row of L̂ refers to the same material point in
every column; the law treats them like the others (``docs/mapper.md``, "Hidden points").

References
----------
I. Cuiral-Zueco and G. López-Nicolás, "Time-consistent surface mapping for deformable object
shape control", IEEE T-ASE, 2025. doi:10.1109/TASE.2025.3529180
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tcmap_cli.errors import ControlError

__all__ = [
    "GripperBuffer",
    "StopReason",
    "adapt_gain",
    "broyden_update",
    "control_action",
    "dither_action",
    "estimate_interaction",
    "excited_directions",
    "exploratory_actions",
    "held_best_index",
    "limit_step",
    "stop_reason",
]


@dataclass(frozen=True, eq=False)
class GripperBuffer:
    """The data buffers of one gripper.

    Attributes
    ----------
    actions : (6, B) float64, ``U_g``: columns ``(Δt m, Δr rad)``, newest first.
    deltas : (3M, B) float64, metres, ``ΔX_g``: the change of the tracked points ``x`` (flattened
        row-major (M, 3), camera frame) each action caused, newest first.
    filled : how many columns hold data (the rest are zero until the exploration is done).
    """

    actions: NDArray[np.float64]
    deltas: NDArray[np.float64]
    filled: int = 0

    def __post_init__(self) -> None:
        u = np.array(self.actions, dtype=np.float64)
        dx = np.array(self.deltas, dtype=np.float64)
        if u.ndim != 2 or u.shape[0] != 6 or u.shape[1] < 6:
            msg = f"U must have shape (6, B) with B >= 6, got {u.shape}"
            raise ControlError(msg)
        if dx.ndim != 2 or dx.shape[1] != u.shape[1] or dx.shape[0] % 3:
            msg = f"ΔX must have shape (3M, {u.shape[1]}), got {dx.shape}"
            raise ControlError(msg)
        u.setflags(write=False)
        dx.setflags(write=False)
        object.__setattr__(self, "actions", u)
        object.__setattr__(self, "deltas", dx)

    @classmethod
    def empty(cls, size: int, n_points: int) -> GripperBuffer:
        """Zero buffers for ``size`` (B ≥ 6) actions and ``n_points`` (M) tracked points."""
        return cls(np.zeros((6, size)), np.zeros((3 * n_points, size)), 0)

    @property
    def size(self) -> int:
        """B."""
        return int(self.actions.shape[1])

    @property
    def full(self) -> bool:
        """Whether B actions have been recorded."""
        return self.filled >= self.size

    def push(self, u: ArrayLike, dx: ArrayLike) -> GripperBuffer:
        """Return new buffers with ``(u, Δx)`` as the newest column and the oldest dropped.

        Parameters
        ----------
        u : (6,) the action applied (after clamping), m and rad.
        dx : (3M,) the change of the tracked points it caused, m.
        """
        u = np.asarray(u, dtype=np.float64).reshape(-1)
        dx = np.asarray(dx, dtype=np.float64).reshape(-1)
        if u.shape != (6,) or dx.shape != (self.deltas.shape[0],):
            msg = f"push needs u (6,) and Δx ({self.deltas.shape[0]},), got {u.shape} {dx.shape}"
            raise ControlError(msg)
        if not (np.isfinite(u).all() and np.isfinite(dx).all()):
            msg = "push got NaN or infinite values"
            raise ControlError(msg)
        actions = np.column_stack([u, self.actions[:, :-1]])
        deltas = np.column_stack([dx, self.deltas[:, :-1]])
        return GripperBuffer(actions, deltas, min(self.filled + 1, self.size))


def _weights(buffer: GripperBuffer, forgetting: float) -> NDArray[np.float64]:
    """(B,) column weights ``λ^i`` (column 0 the newest); all 1 for ``forgetting`` = 1."""
    if not 0 < forgetting <= 1:
        msg = f"the forgetting factor must be in (0, 1], got {forgetting}"
        raise ControlError(msg)
    return np.asarray(forgetting ** np.arange(buffer.size), dtype=np.float64)


def estimate_interaction(
    buffer: GripperBuffer,
    gamma: float,
    forgetting: float = 1.0,
    *,
    prior: NDArray[np.float64] | None = None,
    prior_weight: float = 0.0,
    unit: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Eq. (24) with + γ: ``L̂ = ΔX Uᵀ (U Uᵀ + γ I₆)⁻¹``.

    ``forgetting`` λ (not in the paper; 1 = the paper's equal weights) weighs column i (0 the
    newest) by ``λ^i``: the exponentially weighted least squares of recursive least squares
    with forgetting, truncated to the buffer, ``L̂ = ΔX W Uᵀ (U W Uᵀ + γ I₆)⁻¹``.

    ``prior`` L₀ (3M, 6) with ``prior_weight`` κ > 0 (not in the paper; :mod:`.prior`):
    shrink towards L₀ instead of zero, ``argmin ‖(L U − ΔX) W^½‖² + κ ‖(L − L₀) D‖² + γ ‖L‖²``
    with D = diag(``unit``) (an action's size per component, m and rad, so κ counts
    exploration steps), i.e. ``L̂ = (ΔX W Uᵀ + κ L₀ D²)(U W Uᵀ + κ D² + γ I₆)⁻¹``. κ = 0 is
    eq. (24).

    Returns
    -------
    (3M, 6) float64: metres of tracked-point motion per metre / radian of action.
    """
    if gamma <= 0:
        msg = f"γ must be > 0, got {gamma}"
        raise ControlError(msg)
    if prior_weight < 0:
        msg = f"the prior's weight must be >= 0, got {prior_weight}"
        raise ControlError(msg)
    w = _weights(buffer, forgetting)
    u, dx = buffer.actions, buffer.deltas
    uw = u * w  # (6, B)
    gram = uw @ u.T + gamma * np.eye(6)  # (6, 6), symmetric positive definite
    rhs = uw @ dx.T  # (6, 3M)
    if prior is not None and prior_weight > 0:
        if prior.shape != (dx.shape[0], 6) or unit is None:
            msg = f"a prior needs L₀ ({dx.shape[0]}, 6) and the action units"
            raise ControlError(msg)
        d2 = prior_weight * np.asarray(unit, dtype=np.float64).reshape(6) ** 2
        gram = gram + np.diag(d2)
        rhs = rhs + d2[:, None] * prior.T
    # L̂ᵀ = gram⁻¹ (U W ΔXᵀ + …) (gram is symmetric): one 6×6 solve, no explicit inverse.
    return np.asarray(np.linalg.solve(gram, rhs).T, dtype=np.float64)


def broyden_update(
    interaction: NDArray[np.float64],
    u: ArrayLike,
    dx: ArrayLike,
    unit: ArrayLike,
    gain: float = 1.0,
    min_size: float = 0.0,
) -> NDArray[np.float64]:
    """A rank-one ("good" Broyden) correction of ``L̂`` by one action and the change it caused.

    Not in the paper (eq. 24 re-estimates ``L̂`` from the whole buffer)::

        L̂ ← L̂ + β (Δx − L̂ u) (W u)ᵀ / (uᵀ W u),   W = diag(1 / unit²)

    With β = 1 the new ``L̂`` reproduces the newest secant exactly (``L̂ u = Δx``); along every
    action direction W-orthogonal to u it is unchanged. W measures actions in exploration steps,
    so a translation and a rotation of one step weigh alike.

    Parameters
    ----------
    interaction : (3M, 6) L̂, metres of tracked-point motion per metre / radian of action.
    u : (6,) the action applied, ``(Δt m, Δr rad)``.
    dx : (3M,) the change of the tracked points it caused, metres.
    unit : (6,) an action's size per component (metres, radians), > 0.
    gain : β in (0, 1].
    min_size : an action smaller than this, in exploration steps (``√(uᵀ W u)``), leaves L̂
        unchanged: its Δx is mostly perception noise and the matches' switching.

    Returns
    -------
    (3M, 6) float64, the corrected L̂ (a new array; ``interaction`` is not modified). An action
    of size zero returns L̂ unchanged.
    """
    lhat = np.asarray(interaction, dtype=np.float64)
    a = np.asarray(u, dtype=np.float64).reshape(-1)
    d = np.asarray(dx, dtype=np.float64).reshape(-1)
    w = np.asarray(unit, dtype=np.float64).reshape(-1)
    if lhat.ndim != 2 or lhat.shape[1] != 6 or a.shape != (6,) or d.shape != (lhat.shape[0],):
        msg = (
            f"a Broyden update needs L̂ (3M, 6), u (6,) and Δx (3M,), got "
            f"{lhat.shape} {a.shape} {d.shape}"
        )
        raise ControlError(msg)
    if w.shape != (6,) or not (w > 0).all():
        msg = f"a Broyden update needs 6 action units > 0, got {w.tolist()}"
        raise ControlError(msg)
    if not 0 < gain <= 1:
        msg = f"the Broyden gain must be in (0, 1], got {gain}"
        raise ControlError(msg)
    if not (np.isfinite(lhat).all() and np.isfinite(a).all() and np.isfinite(d).all()):
        msg = "a Broyden update got NaN or infinite values"
        raise ControlError(msg)
    wu = a / w**2  # (6,) W u
    size = float(a @ wu)  # uᵀ W u, squared exploration steps
    if size <= 0 or size < min_size**2:
        return lhat.copy()
    return np.asarray(lhat + np.outer(gain * (d - lhat @ a), wu / size), dtype=np.float64)


def excited_directions(
    buffer: GripperBuffer,
    gamma: float,
    rel: float = 1e-6,
    kappa: float = 10.0,
    forgetting: float = 1.0,
) -> NDArray[np.float64]:
    """Orthonormal basis of the action directions the buffer has excited.

    Eigenvectors of ``U W Uᵀ`` (W the ``forgetting`` weights of :func:`estimate_interaction`,
    the identity by default) whose eigenvalue λ is ≥ ``rel``·λ_max and ≥ ``kappa``·γ. In the
    other directions eq. (24) only returns the Tikhonov-shrunk ``L·λ/(λ+γ)``; inverting that
    in eq. (25) inflates the action by ``(λ+γ)/λ`` (measured on a linear system: single actions
    30–900× too large once the buffer holds near-collinear actions, which it does as the error
    converges). Restricting ``L̂⁺`` to these directions removes the inflation and keeps eq. (26)
    exact on the excited subspace (``tests/control/test_law.py``).

    Returns
    -------
    (6, r) float64, r ≤ 6 orthonormal columns (r = 0 when nothing is excited yet).
    """
    u = buffer.actions
    lam, vec = np.linalg.eigh((u * _weights(buffer, forgetting)) @ u.T)
    if lam[-1] <= 0:
        return np.zeros((6, 0))
    keep = lam >= max(rel * lam[-1], kappa * gamma)
    return vec[:, keep]


def control_action(
    interaction: NDArray[np.float64],
    error: ArrayLike,
    alpha: float,
    directions: NDArray[np.float64] | None = None,
    *,
    unit: ArrayLike | None = None,
    damping: float = 0.0,
) -> NDArray[np.float64]:
    """Eq. (25): ``u = −α L̂⁺ e`` (left pseudo-inverse by least squares).

    Parameters
    ----------
    interaction : (3M, 6) L̂.
    error : (3M,) e = x − Π y, metres.
    alpha : gain in (0, 1].
    directions : (6, r) orthonormal action directions to act in (see
        :func:`excited_directions`); None for the plain pseudo-inverse of the paper.
    unit : (6,) an action's size per component (metres, radians), for ``damping``.
    damping : ρ ≥ 0, not in the paper: a damped least squares (Levenberg–Marquardt)
        ``min ‖L̂ u + e‖² + μ² ‖u / unit‖²`` with ``μ = ρ σ_max``, σ_max the largest singular
        value of ``L̂ · diag(unit)`` on the directions acted in. An action direction whose
        response σ is much weaker than μ gets the coefficient ``σ / (σ² + μ²)`` instead of
        ``1 / σ``: the noise of e along a response the map barely shows is not amplified into
        a large motion. The fixed point (``L̂ᵀ e = 0``) is the same as without damping.

    Returns
    -------
    (6,) float64, ``(Δt m, Δr rad)``, before the per-step limits.
    """
    e = np.asarray(error, dtype=np.float64).reshape(-1)
    if e.shape != (interaction.shape[0],):
        msg = f"error has {e.size} values, the interaction matrix {interaction.shape[0]} rows"
        raise ControlError(msg)
    if not np.isfinite(e).all():
        msg = "the shape error has NaN or infinite values"
        raise ControlError(msg)
    basis = np.eye(6) if directions is None else directions
    if basis.shape[1] == 0:
        return np.zeros(6)
    a = interaction @ basis  # (3M, r)
    if damping > 0 and unit is not None:
        w = basis / np.asarray(unit, dtype=np.float64).reshape(6, 1)  # (6, r): u/unit per s
        mu = damping * float(np.linalg.svd(a @ np.linalg.pinv(w), compute_uv=False)[0])
        a = np.vstack([a, mu * w])
        e = np.concatenate([e, np.zeros(6)])
    sol, *_ = np.linalg.lstsq(a, e, rcond=None)
    return np.asarray(-alpha * (basis @ sol), dtype=np.float64)


def limit_step(u: ArrayLike, unit: ArrayLike, cap: float) -> NDArray[np.float64]:
    """``u`` scaled down, direction kept, to at most ``cap`` units of translation and rotation.

    ``unit`` (6,): one unit per component (m, rad); the larger of the translation's and the
    rotation's sizes in units is what is capped.

    Not in the paper: the loop gives ``cap`` proportional to ‖e‖ (``control.adaptive_step``),
    a step limit that shrinks with the error, so near the target an action much larger than
    the error asks for (noise along a weak response) is cut.

    Returns
    -------
    (6,) float64, ``(Δt m, Δr rad)``.
    """
    a = np.asarray(u, dtype=np.float64).reshape(6)
    s = a / np.asarray(unit, dtype=np.float64).reshape(6)
    size = max(float(np.linalg.norm(s[:3])), float(np.linalg.norm(s[3:])))
    if not cap > 0:
        msg = f"the step cap must be > 0, got {cap}"
        raise ControlError(msg)
    return a * min(1.0, cap / size) if size > 0 else a.copy()


def exploratory_actions(
    count: int, translation_m: float, rotation_rad: float, seed: int = 0
) -> NDArray[np.float64]:
    """``count`` (≥ 6) small actions whose matrix has full rank (when both sizes are > 0).

    The rows of the (6, count) matrix are orthogonal (a random orthonormal frame), scaled so
    that each action moves about ``translation_m`` and turns about ``rotation_rad``.

    Returns
    -------
    (count, 6) float64, one action ``(Δt m, Δr rad)`` per row.
    """
    if count < 6:
        msg = f"need at least 6 exploratory actions, got {count}"
        raise ControlError(msg)
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.standard_normal((count, 6)))  # (count, 6) orthonormal columns
    u = q.T.copy()  # (6, count), orthonormal rows
    scale = np.sqrt(count / 3.0)  # mean squared column norm of a 3-row block is 3 / count
    u[:3] *= translation_m * scale
    u[3:] *= rotation_rad * scale
    return u.T


def dither_action(
    rng: np.random.Generator, translation_m: float, rotation_rad: float
) -> NDArray[np.float64]:
    """A random action of fixed size, added to each control action (persistent excitation).

    Not in the paper. Eq. (25) only acts in the directions the buffer has excited, so a sliding
    buffer filled with its own, near-collinear actions loses rank and never regains it; and a
    tiny action's column is noise in ΔX (the perceived points jitter by ~1 mm between frames
    even at rest), which inflates L̂ and shrinks the next actions. Measured on the simulated
    sheet-bend loop (render → perceive → map): without it the loop stalled at 45–55 % error
    reduction in 60 iterations, with every action on one line.

    Returns
    -------
    (6,) float64: a translation of ``translation_m`` and a rotation of ``rotation_rad`` about
    independent uniformly random axes.
    """
    t = rng.standard_normal(3)
    r = rng.standard_normal(3)
    t *= translation_m / max(float(np.linalg.norm(t)), 1e-12)
    r *= rotation_rad / max(float(np.linalg.norm(r)), 1e-12)
    return np.r_[t, r]


def adapt_gain(scale: float, before: float, after: float, lowest: float) -> float:
    """The gain's scale after an action: up by 1.2 when ‖e‖ fell, down by 0.6 when it rose.

    Not in the paper (a "bold driver" step size). Near the floor of ‖e‖ (the perception
    and map noise) a constant α keeps the object jittering around the target by α times the
    noise; rises are then as frequent as falls and the scale sinks towards ``lowest``, which
    averages the noise out. While ‖e‖ falls it climbs back to 1 (α as given).
    """
    scale = scale * 1.2 if after < before else scale * 0.6
    return float(min(1.0, max(lowest, scale)))


class StopReason(enum.Enum):
    """Why the loop stopped."""

    CONVERGED = "converged"
    PLATEAU = "plateau"
    MAX_ITERATIONS = "max_iterations"
    DIVERGED = "diverged"
    FAULT = "fault"
    REFUSED = "refused"
    INTERRUPTED = "interrupted"
    SOURCE_ENDED = "source_ended"


#: actions in a row ‖e‖ must stay at or below a level for it to count as the best reached.
HOLD = 3


def _held_levels(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """(len(v) − HOLD + 1,) the largest of each ``HOLD`` values in a row of ``v``."""
    return np.asarray(np.lib.stride_tricks.sliding_window_view(v, HOLD).max(axis=1))


def _held_best(norms: Sequence[float]) -> float:
    """The lowest level ‖e‖ stayed at or below for ``HOLD`` values in a row.

    The plain minimum while there are fewer values.
    """
    v = np.asarray(norms, dtype=np.float64)
    if v.size < HOLD:
        return float(v.min())
    return float(_held_levels(v).min())


def held_best_index(norms: Sequence[float]) -> int:
    """Index of the lowest of the ``HOLD`` values in a row whose largest is the lowest.

    That window's largest is the value ``_held_best`` returns (one lucky low reading alone is
    not picked); with fewer values than ``HOLD``, the plain minimum. Ties: the earliest.
    """
    v = np.asarray(norms, dtype=np.float64)
    if v.size == 0:
        msg = "no ||e|| values to pick the best from"
        raise ControlError(msg)
    if v.size < HOLD:
        return int(np.argmin(v))
    i = int(np.argmin(_held_levels(v)))
    return i + int(np.argmin(v[i : i + HOLD]))


def stop_reason(
    norms: Sequence[float],
    *,
    max_iterations: int,
    stop_error: float = 0.0,
    stop_ratio: float = 0.0,
    plateau_iterations: int = 0,
    plateau_improvement: float = 0.02,
    divergence_ratio: float = 0.2,
    divergence_iterations: int = 5,
) -> StopReason | None:
    """Whether to stop after the control iterations whose ‖e‖ are ``norms``.

    ``norms[0]`` is ‖e‖ before the first control action, ``norms[k]`` after action k. In this
    order:

    - ``converged``: ‖e‖ < ``stop_error`` or < ``stop_ratio`` · norms[0];
    - ``diverged``: ‖e‖ above (1 + ``divergence_ratio``) × the best ‖e‖ held so far, in each
      of the last ``divergence_iterations`` actions (a noisy ‖e‖ wandering near its best is
      not a divergence). The best held is the lowest level ‖e‖ stayed at or below for
      ``HOLD`` actions in a row: one lucky low reading does not set it (measured on the
      simulated beam: a single dip to 0.35 of the initial ‖e‖, then 0.39–0.45, stopped the
      run as diverged after 30 iterations);
    - ``plateau``: the best ‖e‖ of the last ``plateau_iterations`` actions (0 = off) is not
      ``plateau_improvement`` (a fraction) below the best before them;
    - ``max_iterations``: that many actions.
    """
    if not norms:
        return None
    last = norms[-1]
    if last < stop_error or (stop_ratio > 0 and last < stop_ratio * norms[0]):
        return StopReason.CONVERGED
    n = divergence_iterations
    if len(norms) > n:
        best = _held_best(norms[:-n])
        if all(v > (1.0 + divergence_ratio) * best for v in norms[-n:]):
            return StopReason.DIVERGED
    w = plateau_iterations
    if w > 0 and len(norms) > w and min(norms[-w:]) > (1 - plateau_improvement) * min(norms[:-w]):
        return StopReason.PLATEAU
    if len(norms) - 1 >= max_iterations:
        return StopReason.MAX_ITERATIONS
    return None
