"""The triangle-mesh value type shared by every subsystem.

A :class:`Mesh` is immutable: its arrays are validated once, copied and made read-only, so it can
be passed between stages and cached without defensive copies. Operations return new meshes.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from tcmap_cli._jit import lazy_kernel
from tcmap_cli.errors import MeshError

__all__ = ["Mesh", "component_roots", "largest_component_faces"]


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh.

    Attributes
    ----------
    vertices : (n, 3) float64, metres, in the frame its producer documents (for perceived and
        simulated meshes: the camera optical frame, x right, y down, z forward).
    faces : (f, 3) int64, indices into ``vertices``, counter-clockwise seen from the camera.
    occlusion_boundary : (n,) bool or None. True for a boundary vertex where the surface goes
        on out of sight — a nearer surface beside it in the depth image (an occluder in front),
        or the image border — as opposed to the object's own edge (its silhouette against a
        farther background). Set by perception's meshing; None = not known (a mesh read from a
        file without it, a target): every boundary is taken as the object's own edge.

    Raises
    ------
    MeshError
        On empty arrays, wrong shapes, NaN/inf vertices or out-of-range faces.
    """

    vertices: NDArray[np.float64]
    faces: NDArray[np.int64]
    occlusion_boundary: NDArray[np.bool_] | None = None

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices)
        f = np.asarray(self.faces)
        if v.ndim != 2 or v.shape[1] != 3:
            msg = f"vertices must have shape (n, 3), got {v.shape}"
            raise MeshError(msg)
        if v.shape[0] == 0:
            msg = "mesh is empty: no vertices"
            raise MeshError(msg)
        if not np.issubdtype(v.dtype, np.number):
            msg = f"vertices must be numeric, got dtype {v.dtype}"
            raise MeshError(msg)
        v = np.array(v, dtype=np.float64, order="C")
        if not np.isfinite(v).all():
            bad = int((~np.isfinite(v).all(axis=1)).sum())
            msg = f"{bad} of {v.shape[0]} vertices are NaN or infinite"
            raise MeshError(msg)
        if f.size == 0:
            msg = "mesh is empty: no faces"
            raise MeshError(msg)
        if f.ndim != 2 or f.shape[1] != 3:
            msg = f"faces must have shape (f, 3), got {f.shape}"
            raise MeshError(msg)
        integral = np.issubdtype(f.dtype, np.floating) and bool(np.all(f == np.round(f)))
        if not np.issubdtype(f.dtype, np.integer) and not integral:
            msg = f"faces must be integer vertex indices, got dtype {f.dtype}"
            raise MeshError(msg)
        f = np.array(f, dtype=np.int64, order="C")
        if f.min() < 0 or f.max() >= v.shape[0]:
            msg = (
                f"faces index vertices {int(f.min())}..{int(f.max())}, "
                f"but there are only {v.shape[0]} vertices"
            )
            raise MeshError(msg)
        v.setflags(write=False)
        f.setflags(write=False)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
        if self.occlusion_boundary is not None:
            occ = np.array(self.occlusion_boundary, dtype=bool).reshape(-1)
            if occ.shape[0] != v.shape[0]:
                msg = f"occlusion_boundary has {occ.shape[0]} entries for {v.shape[0]} vertices"
                raise MeshError(msg)
            occ.setflags(write=False)
            object.__setattr__(self, "occlusion_boundary", occ)

    def with_occlusion_boundary(self, occlusion_boundary: NDArray[np.bool_] | None) -> Mesh:
        """The same mesh with ``occlusion_boundary`` set, keeping what was computed of it.

        The cached geometry (areas, normals, edges, boundary, components) depends on vertices
        and faces only, so it is carried over instead of being recomputed.
        """
        out = Mesh(self.vertices, self.faces, occlusion_boundary)
        for name, value in self.__dict__.items():
            if name not in ("vertices", "faces", "occlusion_boundary"):
                out.__dict__[name] = value
        return out

    @property
    def occlusion_mask(self) -> NDArray[np.bool_]:
        """(n,) bool: ``occlusion_boundary``, all False when not known."""
        if self.occlusion_boundary is None:
            return np.zeros(self.n_vertices, dtype=bool)
        return self.occlusion_boundary

    @classmethod
    def from_arrays(cls, vertices: ArrayLike, faces: ArrayLike) -> Mesh:
        """Build a mesh from any array-likes (validated as in the constructor)."""
        return cls(np.asarray(vertices), np.asarray(faces))

    @property
    def n_vertices(self) -> int:
        """Number of vertices."""
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        """Number of faces."""
        return int(self.faces.shape[0])

    @cached_property
    def face_normals_scaled(self) -> NDArray[np.float64]:
        """(f, 3) float64, m²: cross product of two edges (length = twice the face area)."""
        v = self.vertices
        f = self.faces
        return np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])

    @cached_property
    def face_areas(self) -> NDArray[np.float64]:
        """(f,) float64, m²: area of each face."""
        return 0.5 * np.linalg.norm(self.face_normals_scaled, axis=1)

    @property
    def area(self) -> float:
        """Total surface area, m²."""
        return float(self.face_areas.sum())

    @cached_property
    def vertex_areas(self) -> NDArray[np.float64]:
        """(n,) float64, m²: lumped (barycentric) area, a third of each incident face's area."""
        areas: NDArray[np.float64] = np.bincount(
            self.faces.ravel(),
            weights=np.repeat(self.face_areas / 3.0, 3),
            minlength=self.n_vertices,
        ).astype(np.float64, copy=False)
        return areas

    @cached_property
    def _edge_counts(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Unique undirected edges as keys i·n + j (i < j), and how many faces hold each."""
        f = self.faces
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        e.sort(axis=1)
        # Unique on a 1-D key is ~10× faster than np.unique(axis=0).
        keys, counts = np.unique(e[:, 0] * np.int64(self.n_vertices) + e[:, 1], return_counts=True)
        return keys, counts

    def _edges_of(self, keys: NDArray[np.int64]) -> NDArray[np.int64]:
        return np.column_stack([keys // self.n_vertices, keys % self.n_vertices])

    @cached_property
    def edges(self) -> NDArray[np.int64]:
        """(e, 2) int64: unique undirected edges, each row sorted (i < j)."""
        return self._edges_of(self._edge_counts[0])

    @cached_property
    def boundary_edges(self) -> NDArray[np.int64]:
        """(b, 2) int64: the edges with one incident face, each row sorted (i < j)."""
        keys, counts = self._edge_counts
        return self._edges_of(keys[counts == 1])

    @property
    def is_closed(self) -> bool:
        """Every edge is shared by exactly two faces (a watertight surface)."""
        return bool(np.all(self._edge_counts[1] == 2))

    @cached_property
    def boundary_vertices(self) -> NDArray[np.bool_]:
        """(n,) bool: vertices on a boundary edge (an edge with one incident face)."""
        out = np.zeros(self.n_vertices, dtype=bool)
        out[self.boundary_edges.ravel()] = True
        return out

    @cached_property
    def vertex_normals(self) -> NDArray[np.float64]:
        """(n, 3) float64: unit area-weighted vertex normals, in the faces' winding.

        Not oriented; ``mapping.rigid.oriented_normals`` orients them outwards or to the camera.
        """
        fn = self.face_normals_scaled
        idx = self.faces.ravel()
        n = np.column_stack(
            [np.bincount(idx, np.repeat(fn[:, d], 3), self.n_vertices) for d in range(3)]
        )
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)

    def adjacency(self) -> sp.csr_matrix:
        """(n, n) sparse bool: vertex adjacency through edges."""
        f = self.faces
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])  # duplicates are harmless
        n = self.n_vertices
        data = np.ones(2 * len(e), dtype=bool)
        return sp.csr_matrix(
            (data, (np.concatenate([e[:, 0], e[:, 1]]), np.concatenate([e[:, 1], e[:, 0]]))),
            shape=(n, n),
        )

    @cached_property
    def _components(self) -> tuple[int, NDArray[np.int64]]:
        # checked on every mapped frame: see component_roots
        return component_roots(self.faces, self.n_vertices)

    @property
    def n_components(self) -> int:
        """Number of connected components among the vertices used by faces."""
        return self._components[0]

    def submesh(self, keep_faces: NDArray[np.bool_]) -> Mesh:
        """Mesh of the selected faces, with unused vertices removed (order kept)."""
        faces = self.faces[np.asarray(keep_faces, dtype=bool)]
        if len(faces) == 0:
            msg = "no faces selected"
            raise MeshError(msg)
        used = np.unique(faces)
        remap = np.full(self.n_vertices, -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        occ = None if self.occlusion_boundary is None else self.occlusion_boundary[used]
        return Mesh(self.vertices[used], remap[faces], occ)

    def largest_component(self) -> Mesh:
        """The connected component with the largest area (the first one on a tie)."""
        return self.submesh(largest_component_faces(self.faces, self.face_areas,
                                                    self._components))  # fmt: skip

    def without_degenerate_faces(self, rel_area: float = 1e-10) -> Mesh:
        """Drop faces with repeated vertices or area below ``rel_area`` × mean face area."""
        f = self.faces
        distinct = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
        mean = float(self.face_areas[distinct].mean()) if distinct.any() else 0.0
        keep = distinct & (self.face_areas > rel_area * mean)
        if keep.all():
            return self
        return self.submesh(keep)

    def transformed(self, rotation: ArrayLike, translation: ArrayLike) -> Mesh:
        """Rigidly moved copy: ``x' = R x + t`` (R (3,3), t (3,) metres)."""
        r = np.asarray(rotation, dtype=np.float64).reshape(3, 3)
        t = np.asarray(translation, dtype=np.float64).reshape(3)
        return Mesh(self.vertices @ r.T + t, self.faces, self.occlusion_boundary)


def component_roots(faces: NDArray[np.int64], n: int) -> tuple[int, NDArray[np.int64]]:
    """Connected components of the vertices used by ``faces`` (n vertices in all).

    Returns the number of components among the used vertices and, per vertex, its component's
    smallest vertex index (an unused vertex is its own). A compiled union-find over the faces:
    ≈ 0.05 ms at 500 vertices, against ≈ 0.8 ms to build a sparse graph for scipy.
    """
    count, roots = _union_find_kernel()(np.ascontiguousarray(faces, dtype=np.int64), n)
    return int(count), roots


def largest_component_faces(
    faces: NDArray[np.int64],
    face_areas: NDArray[np.float64],
    components: tuple[int, NDArray[np.int64]],
) -> NDArray[np.bool_]:
    """(F,) bool: the faces of the component with the largest area (the first on a tie).

    ``components`` is :func:`component_roots` of these faces.
    """
    n_comp, roots = components
    if n_comp <= 1:
        return np.ones(len(faces), dtype=bool)
    face_root = roots[faces[:, 0]]
    best = int(np.argmax(np.bincount(face_root, weights=face_areas, minlength=len(roots))))
    return np.asarray(face_root == best)


def _union_find(
    faces: NDArray[np.int64], n: int
) -> tuple[int, NDArray[np.int64]]:  # pragma: no cover
    parent = np.arange(n)
    for t in range(faces.shape[0]):
        a = faces[t, 0]
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        for c in (1, 2):
            b = faces[t, c]
            while parent[b] != b:
                parent[b] = parent[parent[b]]
                b = parent[b]
            if a != b:  # the smaller index stays the root
                if a < b:
                    parent[b] = a
                else:
                    parent[a] = b
                    a = b
    used = np.zeros(n, dtype=np.bool_)
    for t in range(faces.shape[0]):
        for c in range(3):
            used[faces[t, c]] = True
    count = 0
    for i in range(n):  # parents have smaller indices, so one pass resolves every root
        parent[i] = parent[parent[i]]
        if used[i] and parent[i] == i:
            count += 1
    return count, parent


_union_find_kernel = lazy_kernel(_union_find)
