"""Per-frame perception: segment, then mesh, with timings."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.io.frames import RgbdFrame
from tcmap_cli.mesh import Mesh
from tcmap_cli.perception.meshing import MeshOptions, mesh_from_depth
from tcmap_cli.perception.segmentation import SegmentOptions, resolve_color, segment

__all__ = ["Perceived", "perceive"]


@dataclass(frozen=True, eq=False)
class Perceived:
    """What perception made of one frame.

    Attributes
    ----------
    mesh : Mesh, metres, camera optical frame.
    mask : (H, W) bool, the segmented object.
    color_lab : (L*, a*, b*) the object colour used.
    timings_ms : dict, milliseconds: ``segment``, ``mesh``, ``total``.
    """

    mesh: Mesh
    mask: NDArray[np.bool_]
    color_lab: tuple[float, float, float]
    timings_ms: dict[str, float]


def perceive(frame: RgbdFrame, seg_opts: SegmentOptions, mesh_opts: MeshOptions) -> Perceived:
    """Segment the object and mesh its visible surface.

    Parameters
    ----------
    frame : RgbdFrame.
    seg_opts : SegmentOptions; ``color_lab`` None picks the automatic colour of *this* frame
        (``ingest_recording`` fixes it on the first frame instead, for consistency over time).
    mesh_opts : MeshOptions.

    Returns
    -------
    Perceived, the mesh in metres in the camera optical frame.

    Raises
    ------
    FrameSkipped
        When the frame has no usable mesh (the reason says why).
    PerceptionError
        When no object colour can be chosen automatically.
    """
    t0 = time.perf_counter()
    seg_opts = resolve_color(frame, seg_opts)
    mask = segment(frame, seg_opts)
    t1 = time.perf_counter()
    mesh = mesh_from_depth(frame, mask, mesh_opts)
    t2 = time.perf_counter()
    assert seg_opts.color_lab is not None
    return Perceived(
        mesh,
        mask,
        seg_opts.color_lab,
        {"segment": 1e3 * (t1 - t0), "mesh": 1e3 * (t2 - t1), "total": 1e3 * (t2 - t0)},
    )
