"""Rest shapes for the simulator and gripper placement on them.

All shapes are built in an *object frame* (metres): the object lies on the plane z = 0 of that
frame (its lowest point at z = 0), centred on the origin in x and y. Triangles are close to
equilateral or right-isosceles with edges about ``spacing`` long, a good input for ARAP and for
the Laplacian. Faces are oriented so that normals point up (+z) / outwards.
"""

from __future__ import annotations

import os

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import Delaunay

from tcmap_cli.errors import SimulationError
from tcmap_cli.mesh import Mesh

__all__ = ["beam", "grip_by_ids", "grip_by_point", "hat", "mesh_file", "sheet"]


def _grid(nx: int, ny: int) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Unit-square grid: (nx*ny, 2) parameters in [0, 1]² and (2(nx-1)(ny-1), 3) faces (CCW)."""
    u, v = np.meshgrid(np.linspace(0.0, 1.0, nx), np.linspace(0.0, 1.0, ny), indexing="xy")
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    # Alternate the diagonal in a checkerboard so the mesh has no preferred shear direction.
    flip = ((np.arange(ny - 1)[:, None] + np.arange(nx - 1)[None, :]) % 2 == 1).ravel()
    t1 = np.where(flip[:, None], np.c_[a, b, d], np.c_[a, b, c])
    t2 = np.where(flip[:, None], np.c_[b, c, d], np.c_[a, c, d])
    faces = np.concatenate([t1, t2]).astype(np.int64)
    return np.c_[u.ravel(), v.ravel()], faces


def _count(length: float, spacing: float) -> int:
    return max(2, round(length / spacing) + 1)


def _check_positive(**values: float) -> None:
    for name, value in values.items():
        if not np.isfinite(value) or value <= 0:
            msg = f"{name} must be a positive number of metres, got {value}"
            raise SimulationError(msg)


def sheet(
    width: float = 0.30,
    height: float = 0.20,
    resolution: tuple[int, int] | None = None,
    spacing: float = 0.011,
    camber: float = 0.0,
) -> Mesh:
    """Build a rectangular sheet in the plane z = 0, ``width`` along x and ``height`` along y.

    Parameters
    ----------
    width, height : float, metres
    resolution : (nx, ny) vertex counts along x and y; default from ``spacing``.
    spacing : float, metres
        Target edge length when ``resolution`` is not given (default: 28 × 19 = 532 vertices).
    camber : float, metres
        Height of a slight cosine arch along x (0 = flat). A few millimetres make a compressed
        sheet bend upwards smoothly instead of snapping out of plane (a real sheet is never
        perfectly flat).
    """
    _check_positive(width=width, height=height, spacing=spacing)
    nx, ny = (
        resolution if resolution is not None else (_count(width, spacing), _count(height, spacing))
    )
    if nx < 2 or ny < 2:
        msg = f"sheet resolution must be at least 2x2 vertices, got {nx}x{ny}"
        raise SimulationError(msg)
    uv, faces = _grid(int(nx), int(ny))
    if not np.isfinite(camber) or camber < 0:
        msg = f"camber must be a number of metres ≥ 0, got {camber}"
        raise SimulationError(msg)
    x = (uv[:, 0] - 0.5) * width
    v = np.c_[x, (uv[:, 1] - 0.5) * height, camber * np.cos(np.pi * x / width)]
    return Mesh(v, faces)


def beam(
    length: float = 0.36, width: float = 0.06, height: float = 0.05, spacing: float = 0.015
) -> Mesh:
    """Build the closed surface of a box beam, ``length`` along x, lying on z = 0, normals outwards.

    Each of the six sides is a grid of about ``spacing``; shared edge vertices are merged.
    """
    _check_positive(length=length, width=width, height=height, spacing=spacing)
    size = np.array([length, width, height])
    counts = [_count(s, spacing) for s in size]
    verts, faces, offset = [], [], 0
    # For each side: the fixed axis, its side (0 or 1), and the two in-plane axes ordered so that
    # (axis_u × axis_v) points outwards.
    for axis in range(3):
        a_u, a_v = (axis + 1) % 3, (axis + 2) % 3
        for side in (0, 1):
            u_ax, v_ax = (a_u, a_v) if side == 1 else (a_v, a_u)
            uv, f = _grid(counts[u_ax], counts[v_ax])
            p = np.zeros((len(uv), 3))
            p[:, u_ax], p[:, v_ax] = uv[:, 0], uv[:, 1]
            p[:, axis] = side
            verts.append(p)
            faces.append(f + offset)
            offset += len(uv)
    unit = np.concatenate(verts)
    key = np.round(unit * 1e6).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)  # keep vertices in first-seen order
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    v = (unit[first[order]] - [0.5, 0.5, 0.0]) * size
    f = rank[inverse.ravel()][np.concatenate(faces)]
    return Mesh(v, f)


def hat(
    radius: float = 0.14,
    bump_height: float = 0.04,
    bump_radius: float = 0.06,
    spacing: float = 0.011,
) -> Mesh:
    """Build a disk with a smooth central bump (a "Mexican hat"), normals up.

    z(r) = bump_height · (1 + cos(π r / bump_radius)) / 2 for r < bump_radius, else 0; vertices
    on concentric rings about ``spacing`` apart, Delaunay-triangulated in the plane.
    """
    _check_positive(
        radius=radius, bump_height=bump_height, bump_radius=bump_radius, spacing=spacing
    )
    if bump_radius >= radius:
        msg = f"bump_radius {bump_radius} must be smaller than the disk radius {radius}"
        raise SimulationError(msg)
    n_rings = max(2, round(radius / spacing))
    pts = [np.zeros((1, 2))]
    for k in range(1, n_rings + 1):
        r = radius * k / n_rings
        m = max(6, round(2 * np.pi * r / spacing))
        a = 2 * np.pi * (np.arange(m) + 0.5 * (k % 2)) / m
        pts.append(np.c_[r * np.cos(a), r * np.sin(a)])
    xy = np.concatenate(pts)
    tri = Delaunay(xy).simplices.astype(np.int64)
    e1, e2 = xy[tri[:, 1]] - xy[tri[:, 0]], xy[tri[:, 2]] - xy[tri[:, 0]]
    cw = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] < 0
    tri[cw] = tri[cw][:, [0, 2, 1]]
    r = np.linalg.norm(xy, axis=1)
    z = np.where(r < bump_radius, bump_height * 0.5 * (1 + np.cos(np.pi * r / bump_radius)), 0.0)
    return Mesh(np.c_[xy, z], tri)


def mesh_file(path: str | os.PathLike[str], scale: float = 1.0) -> Mesh:
    """Load a mesh file (PLY/OBJ/OFF/STL), scaled, centred in x/y and lifted onto z = 0."""
    from tcmap_cli.io.mesh_io import load_mesh

    _check_positive(scale=scale)
    m = load_mesh(path)
    v = m.vertices * scale
    lo, hi = v.min(axis=0), v.max(axis=0)
    v = v - [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]]
    return Mesh(v, m.faces)


def grip_by_point(mesh: Mesh, point: ArrayLike, radius: float) -> NDArray[np.int64]:
    """Vertex ids (h,) int64 within ``radius`` metres of ``point`` (object frame, metres)."""
    p = np.asarray(point, dtype=np.float64).reshape(-1)
    if p.shape != (3,) or not np.isfinite(p).all():
        msg = f"gripper point must be 3 finite numbers (metres), got {point!r}"
        raise SimulationError(msg)
    _check_positive(radius=radius)
    ids = np.flatnonzero(np.linalg.norm(mesh.vertices - p, axis=1) <= radius).astype(np.int64)
    if len(ids) < 3:
        nearest = float(np.linalg.norm(mesh.vertices - p, axis=1).min())
        msg = (
            f"gripper at {p.tolist()} with radius {radius} m holds {len(ids)} vertices (need 3; "
            f"the nearest vertex is {nearest:.4f} m away)"
        )
        raise SimulationError(msg)
    return ids


def grip_by_ids(mesh: Mesh, ids: ArrayLike) -> NDArray[np.int64]:
    """Validate and de-duplicate vertex ids (h,) int64 for a gripper."""
    try:
        arr = np.asarray(ids, dtype=np.int64).reshape(-1)
    except (TypeError, ValueError) as err:
        msg = f"gripper vertex ids must be integers, got {ids!r}"
        raise SimulationError(msg) from err
    if len(arr) < 3:
        msg = f"a gripper needs at least 3 vertex ids, got {len(arr)}"
        raise SimulationError(msg)
    if arr.min() < 0 or arr.max() >= mesh.n_vertices:
        msg = f"gripper vertex ids {arr.min()}..{arr.max()} out of range 0..{mesh.n_vertices - 1}"
        raise SimulationError(msg)
    return np.unique(arr)
