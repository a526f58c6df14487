"""Choosing the target shape: a mesh file, a recording's frame, or the defaults beside the input."""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from tcmap_cli.errors import InputError, MappingError, MeshError, PerceptionError, SpectralError
from tcmap_cli.io.mesh_io import MESH_SUFFIXES, load_mesh
from tcmap_cli.mapping import MapperOptions, TimeConsistentMapper
from tcmap_cli.mesh import Mesh
from tcmap_cli.pipeline.source import FrameSource

__all__ = ["TargetChoice", "default_target_path", "resolve_target", "target_mapper"]

from tcmap_cli._log import NOTE

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class TargetChoice:
    """The target mesh and where it came from.

    Attributes
    ----------
    mesh : the target N, vertices Y (N, 3) float64, metres, camera optical frame.
    path : the file or recording it was read from.
    how : "file", "default file" (found beside the recording) or "recording frame K".
    frame : the recording frame used, or None for a file.
    components : connected components of the mesh as read; when > 1, ``mesh`` is the largest
        (what is mapped) and ``vertices_read`` the vertex count of the whole file.
    vertices_read : vertices of the mesh as read (None: ``mesh`` is the mesh as read).
    """

    mesh: Mesh
    path: Path
    how: str
    frame: int | None = None
    components: int = 1
    vertices_read: int | None = None

    def describe(self) -> dict[str, object]:
        """JSON-able description for the summary (of the mesh actually mapped)."""
        out: dict[str, object] = {
            "path": str(self.path),
            "how": self.how,
            "frame": self.frame,
            "vertices": self.mesh.n_vertices,
            "faces": self.mesh.n_faces,
            "area_m2": self.mesh.area,
        }
        if self.components > 1:
            out["components"] = self.components
            out["vertices_read"] = self.vertices_read
        return out


def target_mapper(
    target: TargetChoice, options: MapperOptions
) -> tuple[TimeConsistentMapper, TargetChoice]:
    """The mapper for ``target``, and the choice describing the mesh it actually maps.

    A target of several connected components is mapped to its largest; the returned choice
    then holds that component (so the summary matches ``maps.npz``).

    Raises
    ------
    MappingError, MeshError, SpectralError
        The target cannot be mapped (too few vertices for I_max, degenerate), naming the file.
    """
    try:
        mapper = TimeConsistentMapper(target.mesh, options)
    except (MappingError, MeshError, SpectralError) as err:
        why = str(err)
        if why.startswith("mesh "):
            why = f"target {why}"
        elif not why.startswith("target mesh"):
            why = f"target mesh: {why}"
        raise type(err)(f"{target.path}: {why}") from err
    mapped = mapper.target.mesh
    if mapped is not target.mesh:
        target = replace(
            target, mesh=mapped, components=target.mesh.n_components,
            vertices_read=target.mesh.n_vertices,
        )  # fmt: skip
    return mapper, target


def default_target_path(recording: Path) -> Path | None:
    """``target.ply`` or ``<stem>.target.ply`` beside (or, for a folder, inside) the recording."""
    recording = Path(recording)
    cands = [recording.parent / "target.ply", recording.parent / f"{recording.stem}.target.ply"]
    if recording.is_dir():
        cands.insert(0, recording / "target.ply")
    return next((c for c in cands if c.is_file()), None)


def _frame_of(src: FrameSource, frame: int | None) -> tuple[Mesh, int]:
    best: tuple[Mesh, int] | None = None
    last_reason = ""
    for f in src.frames():
        if frame is not None and f.k != frame:
            continue
        if f.mesh is None:
            last_reason = f"frame {f.k}: {f.reason}"
            if frame is not None:
                break
            continue
        best = (f.mesh, f.k)
        if frame is not None:
            break
    if best is None:
        what = f"frame {frame}" if frame is not None else "any frame"
        why = f" ({last_reason})" if last_reason else " (no such frame)"
        msg = f"{src.path}: no target mesh from {what}{why}"
        raise PerceptionError(msg)
    return best


def resolve_target(
    recording: Path,
    target: str | os.PathLike[str] | None,
    target_frame: int | None,
    open_source: Callable[[Path], FrameSource],
) -> TargetChoice:
    """The target: a mesh file, a frame of a recording, or the defaults.

    Parameters
    ----------
    recording : the recording being mapped (for the defaults).
    target : a mesh file (PLY/OBJ/OFF/STL), a recording or ingest folder, or None: then
        :func:`default_target_path` if it exists, else ``recording``'s last meshed frame.
    target_frame : the frame of a recording target to use (default: the last that meshed).
    open_source : opens a recording as a :class:`FrameSource` (with the run's perception options).

    Raises
    ------
    MeshError
        Unreadable or invalid mesh file.
    InputError
        A missing target path, or ``target_frame`` with a mesh file.
    PerceptionError
        No frame of the target recording gave a mesh.
    """
    if target is None:
        found = default_target_path(recording)
        if found is not None and target_frame is None:
            log.log(NOTE, "target: %s (found beside the recording)", found)
            return TargetChoice(load_mesh(found), found, "default file")
        path = Path(recording)
        how_default = True
    else:
        path = Path(target)
        how_default = False
        if path.suffix.lower() in MESH_SUFFIXES:
            if target_frame is not None:
                msg = f"{path}: --target-frame needs a recording as target, not a mesh file"
                raise InputError(msg)
            return TargetChoice(load_mesh(path), path, "file")
        if not path.exists():
            msg = f"{path}: no such target (a mesh file .ply/.obj/.off/.stl or a recording)"
            raise InputError(msg)
    with open_source(path) as src:
        mesh, k = _frame_of(src, target_frame)
    which = "last meshed frame" if target_frame is None else "frame"
    if how_default:
        log.log(NOTE, "target: no target.ply beside %s; using its %s %d", path, which, k)
    else:
        log.log(NOTE, "target: %s, %s %d", path, which, k)
    return TargetChoice(mesh, path, f"recording frame {k}", k)
