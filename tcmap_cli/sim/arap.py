"""As-rigid-as-possible (ARAP) deformation of a surface held by rigid grippers.

The object is a triangle mesh; each gripper holds a region of vertices (a *handle*) rigidly, and
its 6-DoF motion is a rigid transform ``T_g`` (4, 4) applied to the handle's rest positions. The
free vertices follow by minimising the ARAP energy (Sorkine & Alexa 2007, "As-rigid-as-possible
surface modeling", SGP; spokes-and-rims energy), solved by libigl's local/global iterations on a
system factorised once (``igl.arap_precomputation`` / ``igl.arap_solve``).

Local/global iterations converge slowly for large out-of-plane rotations of thin shapes (a sheet
rotated by 0.5 rad about an in-plane axis is still 2 cm off after 50 iterations started at rest).
So each solve is *warm-started* from the previous state moved by a predictor: every vertex moves
by the blend of the grippers' incremental transforms with biharmonic weights (computed once). A
rigid motion shared by all grippers is then reproduced exactly, and small per-frame increments
need only a few ARAP iterations.

Table contact (``floor``): no free vertex goes below the plane z = ``floor``. A solve whose
libigl result stays on or above it is that result, unchanged; one that would put a free vertex
below it is solved again from there with the table as a bound in the global step
(:mod:`tcmap_cli.sim.contact`: the vertices that meet the table are held on it in z and slide
freely in x and y, without friction; the rest of the shape responds). A gripper moved below
the floor presses its held vertices onto the table: they keep their x and y and stay at
z = ``floor`` (the held part slips in the gripper, as the table would stop a real robot's
push). Without this a handle pushed under the table levered the free part up around it
(a 2 cm push: edges twice their rest length, the far side 2 cm up), which the closed loop
learned to use.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tcmap_cli.errors import SimulationError
from tcmap_cli.mesh import Mesh
from tcmap_cli.sim.contact import TableContact

__all__ = ["CONTACT_TOLERANCE", "ArapModel", "rigid_transform"]

#: Metres: a free vertex of libigl's solution lower than ``floor − CONTACT_TOLERANCE`` starts the
#: contact solve (below that the unconstrained result is kept, bit for bit).
CONTACT_TOLERANCE = 1e-9


def rigid_transform(
    rotvec: ArrayLike = (0.0, 0.0, 0.0),
    translation: ArrayLike = (0.0, 0.0, 0.0),
    center: ArrayLike = (0.0, 0.0, 0.0),
) -> NDArray[np.float64]:
    """(4, 4) float64: rotate by ``rotvec`` (radians, axis·angle) about ``center`` then translate.

    ``x' = R (x - c) + c + t`` with ``c`` and ``t`` in metres.
    """
    from scipy.spatial.transform import Rotation

    r = Rotation.from_rotvec(np.asarray(rotvec, dtype=np.float64).reshape(3)).as_matrix()
    c = np.asarray(center, dtype=np.float64).reshape(3)
    t = np.asarray(translation, dtype=np.float64).reshape(3)
    out = np.eye(4)
    out[:3, :3] = r
    out[:3, 3] = c + t - r @ c
    return out


class ArapModel:
    """ARAP model of ``rest`` with rigid handles, pre-factorised for repeated solves.

    The only state is the factorisation and the predictor weights, both fixed at construction
    (and, with a ``floor``, the contact solver's factorisations, built on first use and kept):
    :meth:`solve` is a function of its arguments.

    Parameters
    ----------
    rest : Mesh
        Rest shape (n vertices, metres, any frame: the world frame in the simulator).
    handles : sequence of (h_g,) int arrays
        Vertex ids held by each gripper g; disjoint, at least 3 each.
    max_iter : int
        Local/global iterations per solve.
    floor : float | None
        World z (metres) of the table as the object's vertices meet it: no free vertex ends a
        solve below it (frictionless contact, see the module docstring). None = no table.

    Raises
    ------
    SimulationError
        On overlapping or out-of-range handles, or if libigl cannot factorise the system.
    """

    def __init__(
        self,
        rest: Mesh,
        handles: Sequence[ArrayLike],
        *,
        max_iter: int = 10,
        floor: float | None = None,
    ) -> None:
        import igl

        if len(handles) == 0:
            msg = "ARAP needs at least one gripper handle"
            raise SimulationError(msg)
        hs = [np.asarray(h, dtype=np.int64).reshape(-1) for h in handles]
        for g, h in enumerate(hs):
            if len(h) < 3 or h.min() < 0 or h.max() >= rest.n_vertices:
                msg = f"handle {g}: needs ≥ 3 vertex ids in 0..{rest.n_vertices - 1}"
                raise SimulationError(msg)
        b = np.concatenate(hs)
        if len(np.unique(b)) != len(b):
            msg = "gripper handles overlap (a vertex is held by two grippers)"
            raise SimulationError(msg)
        if max_iter < 1:
            msg = f"max_iter must be ≥ 1, got {max_iter}"
            raise SimulationError(msg)
        if floor is not None and not np.isfinite(floor):
            msg = f"the table's floor must be a finite height in metres, got {floor}"
            raise SimulationError(msg)
        self.rest = rest
        self.handles: tuple[NDArray[np.int64], ...] = tuple(hs)
        self.max_iter = int(max_iter)
        self._b = b
        self.floor = None if floor is None else float(floor)
        self._free = np.ones(rest.n_vertices, dtype=bool)
        self._free[b] = False
        self._contact: TableContact | None = None  # built on the first solve that meets the table
        v = np.ascontiguousarray(rest.vertices)
        f = np.ascontiguousarray(rest.faces, dtype=np.int64)
        self._data = igl.ARAPData()
        self._data.max_iter = self.max_iter
        self._data.energy = igl.ARAP_ENERGY_TYPE_SPOKES_AND_RIMS
        try:
            igl.arap_precomputation(v, f, 3, b.astype(np.int32), self._data)
            indicator = np.zeros((len(b), len(hs)))
            indicator[np.arange(len(b)), np.repeat(np.arange(len(hs)), [len(h) for h in hs])] = 1
            weights = igl.harmonic(v, f, b, indicator, 2) if len(hs) > 1 else np.ones((len(v), 1))
        except Exception as err:  # libigl raises RuntimeError/ValueError on a bad system
            msg = f"ARAP precomputation failed: {err}"
            raise SimulationError(msg) from err
        if not np.isfinite(weights).all():
            msg = "ARAP predictor weights are not finite (is every vertex connected to a handle?)"
            raise SimulationError(msg)
        #: (n, G) float64 biharmonic weights of the grippers, rows summing to 1.
        self.weights = np.clip(weights, 0.0, None)
        self.weights /= self.weights.sum(axis=1, keepdims=True)

    @property
    def n_grippers(self) -> int:
        """Number of gripper handles G."""
        return len(self.handles)

    def handle_positions(self, transforms: ArrayLike) -> NDArray[np.float64]:
        """(sum h_g, 3) float64 m: the held vertices under the gripper transforms (G, 4, 4)."""
        t = self._check_transforms(transforms)
        rest = self.rest.vertices
        return np.concatenate(
            [rest[h] @ t[g, :3, :3].T + t[g, :3, 3] for g, h in enumerate(self.handles)]
        )

    def solve(
        self,
        transforms: ArrayLike,
        previous: ArrayLike | None = None,
        previous_transforms: ArrayLike | None = None,
    ) -> NDArray[np.float64]:
        """Deformed vertices (n, 3) float64 m for gripper transforms (G, 4, 4) relative to rest.

        Parameters
        ----------
        transforms : (G, 4, 4) rigid transforms of the grippers, relative to the rest shape.
        previous : (n, 3) the previous solution (warm start); default the rest shape.
        previous_transforms : (G, 4, 4) the transforms ``previous`` was solved for; default
            identity. The predictor moves ``previous`` by their blended increments first.

        With a ``floor``, every vertex of the result is at z ≥ ``floor`` (exactly after a
        contact solve, to ``CONTACT_TOLERANCE`` otherwise), the held ones too (see the module
        docstring).
        """
        import igl

        t = self._check_transforms(transforms)
        n = self.rest.n_vertices
        if previous is None:
            prev = self.rest.vertices
            t_prev = np.broadcast_to(np.eye(4), t.shape)
        else:
            prev = np.asarray(previous, dtype=np.float64)
            if prev.shape != (n, 3):
                msg = f"previous state must have shape ({n}, 3), got {prev.shape}"
                raise SimulationError(msg)
            t_prev = (
                np.broadcast_to(np.eye(4), t.shape)
                if previous_transforms is None
                else self._check_transforms(previous_transforms)
            )
        delta = t @ np.linalg.inv(t_prev)  # (G, 4, 4): increment of each gripper
        blend = np.einsum("ig,gab->iab", self.weights, delta[:, :3, :])  # (n, 3, 4)
        guess = np.einsum("iab,ib->ia", blend[:, :, :3], prev) + blend[:, :, 3]
        held = self.handle_positions(t)
        if self.floor is not None and (held[:, 2] < self.floor - CONTACT_TOLERANCE).any():
            # a gripper below the table presses its held part onto it (the part slips in the
            # gripper, as the table would stop a real robot's push): no vertex under the table
            held[:, 2] = np.maximum(held[:, 2], self.floor)
        if self._below(guess):  # the predictor already pushes the object into the table
            out = self._contact_solver().solve(guess, held)
        else:
            out = igl.arap_solve(held, self._data, np.ascontiguousarray(guess))
            if np.isfinite(out).all() and self._below(out):
                out = self._contact_solver().solve(out, held)
        if not np.isfinite(out).all():
            msg = "ARAP solve diverged (non-finite vertices)"
            raise SimulationError(msg)
        return out

    def _below(self, x: NDArray[np.float64]) -> bool:
        """Whether a free vertex of ``x`` (n, 3) is below the floor (by CONTACT_TOLERANCE)."""
        return self.floor is not None and bool(
            (x[self._free, 2] < self.floor - CONTACT_TOLERANCE).any()
        )

    def _contact_solver(self) -> TableContact:
        if self._contact is None:
            assert self.floor is not None
            self._contact = TableContact(self.rest, self._b, self.floor, self.max_iter)
        return self._contact

    def _check_transforms(self, transforms: ArrayLike) -> NDArray[np.float64]:
        t = np.asarray(transforms, dtype=np.float64)
        if t.shape != (self.n_grippers, 4, 4):
            msg = f"expected {self.n_grippers} gripper transforms of shape (4, 4), got {t.shape}"
            raise SimulationError(msg)
        r = t[:, :3, :3]
        ortho = np.abs(r @ np.transpose(r, (0, 2, 1)) - np.eye(3)).max()
        if not np.isfinite(t).all() or ortho > 1e-6 or np.any(np.linalg.det(r) < 0):
            msg = "gripper transforms must be finite rigid motions (orthonormal, det +1)"
            raise SimulationError(msg)
        return t
