"""Each gripper's interaction-matrix estimate L̂ over a run, as ``control.jacobian_update`` says.

- ``buffer`` (the paper): eq. (24) on the gripper's buffer before every action;
- ``broyden``: eq. (24) once, on the exploration, then after each control action the rank-one
  correction of :func:`~tcmap_cli.control.law.broyden_update`; every ``broyden_refill``
  control actions of the gripper (0 = never) eq. (24) on the buffer again instead;
- ``secant``: eq. (24) on the buffer, then the rank-one correction by its newest column.

Not in the paper but ``buffer``; measured in the simulated loop (``docs/control.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.control.config import ControlOptions
from tcmap_cli.control.law import GripperBuffer, broyden_update, estimate_interaction

__all__ = ["InteractionEstimate"]


@dataclass(frozen=True, eq=False)
class InteractionEstimate:
    """One gripper's L̂ between actions (immutable: every method returns a new one).

    Attributes
    ----------
    opts : the control options (``jacobian_update``, ``broyden_*``, ``gamma``, ``forgetting``).
    unit : (6,) float64, an action's size per component (m, rad): the exploration step.
    matrix : (3M, 6) float64 or None, the ``broyden`` estimate once the control phase started.
    n_updates : control actions of this gripper so far (``broyden``).
    """

    opts: ControlOptions
    unit: NDArray[np.float64]
    matrix: NDArray[np.float64] | None = None
    n_updates: int = 0

    def _buffer(
        self, buf: GripperBuffer, prior: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        opts = self.opts
        return estimate_interaction(
            buf, opts.gamma, opts.forgetting, prior=prior, prior_weight=opts.prior_weight,
            unit=self.unit,
        )  # fmt: skip

    def current(
        self, buf: GripperBuffer, prior: NDArray[np.float64] | None = None
    ) -> tuple[NDArray[np.float64], InteractionEstimate]:
        """L̂ (3M, 6) for the next action, given the gripper's buffer; and the new state.

        ``prior``: (3M, 6) L₀ to shrink eq. (24) towards (``control.prior``, :mod:`.prior`);
        None = towards zero (the paper).
        """
        opts = self.opts
        if opts.jacobian_update == "broyden":
            if self.matrix is None:  # the first control action: eq. (24) on the exploration
                lhat = self._buffer(buf, prior)
                return lhat, InteractionEstimate(opts, self.unit, lhat, self.n_updates)
            return self.matrix, self
        lhat = self._buffer(buf, prior)
        if opts.jacobian_update == "secant":  # the newest column's secant held by L̂
            lhat = broyden_update(
                lhat, buf.actions[:, 0], buf.deltas[:, 0], self.unit, opts.broyden_gain
            )
        return lhat, self

    def after(
        self, buf: GripperBuffer, u: NDArray[np.float64], dx: NDArray[np.float64]
    ) -> InteractionEstimate:
        """The state after a control action ``u`` (6,) that changed the points by ``dx`` (3M,).

        ``buf`` already holds that action. Only ``broyden`` keeps state: the rank-one
        correction, or eq. (24) on ``buf`` every ``broyden_refill`` actions.
        """
        opts = self.opts
        if opts.jacobian_update != "broyden" or self.matrix is None:
            return self
        n = self.n_updates + 1
        if opts.broyden_refill > 0 and n % opts.broyden_refill == 0:
            return InteractionEstimate(opts, self.unit, self._buffer(buf), n)
        lhat = broyden_update(
            self.matrix, u, dx, self.unit, opts.broyden_gain, opts.broyden_min_step
        )
        return InteractionEstimate(opts, self.unit, lhat, n)
