"""Load and save meshes (PLY, OBJ, OFF, STL) through trimesh.

A PLY file also carries ``Mesh.occlusion_boundary`` as the vertex property ``occlusion``
(uchar, 1 = on an occlusion edge), which ``tcmap ingest`` writes and the mappers read back;
the other formats drop it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import MeshError
from tcmap_cli.io.atomic import atomic_path
from tcmap_cli.mesh import Mesh

__all__ = ["MESH_SUFFIXES", "load_mesh", "save_mesh"]

MESH_SUFFIXES = (".ply", ".obj", ".off", ".stl")
#: PLY vertex property holding ``Mesh.occlusion_boundary``.
OCCLUSION_PROPERTY = "occlusion"


def _ply_occlusion(loaded: object, n: int) -> NDArray[np.bool_] | None:
    """The ``occlusion`` vertex property of a loaded PLY, if it has one for every vertex."""
    raw: Any = getattr(loaded, "metadata", {}).get("_ply_raw")
    if raw is None:
        return None
    try:
        data = raw["vertex"]["data"]
        if OCCLUSION_PROPERTY not in (data.dtype.names or ()):
            return None
        flags = np.asarray(data[OCCLUSION_PROPERTY]).reshape(-1)
    except (KeyError, TypeError, ValueError):
        return None
    return flags.astype(bool) if len(flags) == n else None


def _check_suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        msg = f"{path}: unsupported mesh format {suffix!r} (use one of {', '.join(MESH_SUFFIXES)})"
        raise MeshError(msg)
    return suffix[1:]


def load_mesh(path: str | os.PathLike[str]) -> Mesh:
    """Read a triangle mesh; vertices are taken as metres.

    Raises
    ------
    MeshError
        If the file is missing, unreadable, not a triangle mesh, or holds an invalid mesh.
    """
    import trimesh

    path = Path(path)
    file_type = _check_suffix(path)
    if not path.is_file():
        msg = f"{path}: no such file"
        raise MeshError(msg)
    try:
        loaded = trimesh.load(path, file_type=file_type, process=False, force="mesh")
    except Exception as err:
        msg = f"{path}: cannot read {file_type.upper()} mesh: {err}"
        raise MeshError(msg) from err
    if file_type == "stl" and hasattr(loaded, "merge_vertices"):
        # STL stores each triangle's corners separately: without merging, every face would be
        # its own connected component (and a target its largest triangle).
        loaded.merge_vertices()
    vertices = np.asarray(getattr(loaded, "vertices", np.empty((0, 3))))
    faces = np.asarray(getattr(loaded, "faces", np.empty((0, 3))))
    if faces.size == 0:
        msg = f"{path}: not a triangle mesh: no faces (a point cloud or an empty file?)"
        raise MeshError(msg)
    try:
        return Mesh(vertices, faces, _ply_occlusion(loaded, len(vertices)))
    except MeshError as err:
        msg = f"{path}: {err}"
        raise MeshError(msg) from err


def save_mesh(
    path: str | os.PathLike[str],
    mesh: Mesh,
    vertex_colors: NDArray[np.uint8] | None = None,
) -> Path:
    """Write ``mesh`` atomically; ``vertex_colors`` (n, 3|4) uint8 RGB(A) where the format has them."""
    import trimesh

    path = Path(path)
    file_type = _check_suffix(path)
    tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False, vertex_colors=vertex_colors)
    if file_type == "ply" and mesh.occlusion_boundary is not None:
        tm.vertex_attributes[OCCLUSION_PROPERTY] = mesh.occlusion_boundary.astype(np.uint8)
    with atomic_path(path) as tmp:
        tm.export(tmp, file_type=file_type)
    return path
