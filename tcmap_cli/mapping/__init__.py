"""Surface mapping: ZoomOut and the time-consistent mapper (paper section III)."""

from tcmap_cli.mapping.options import MapperOptions
from tcmap_cli.mapping.state import FrameResult, TargetModel
from tcmap_cli.mapping.tc import (
    TimeConsistentMapper,
    frame_basis,
    map_first_frame,
    map_next_frame,
    ntc_map,
)
from tcmap_cli.mapping.zoomout import Slant, ZoomOutResult, refine, slant_j, zoomout

__all__ = [
    "FrameResult",
    "MapperOptions",
    "Slant",
    "TargetModel",
    "TimeConsistentMapper",
    "ZoomOutResult",
    "frame_basis",
    "map_first_frame",
    "map_next_frame",
    "ntc_map",
    "refine",
    "slant_j",
    "zoomout",
]
