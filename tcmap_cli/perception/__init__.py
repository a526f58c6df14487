"""Segmentation of the object in RGB-D frames and meshing of its visible surface."""

from tcmap_cli.perception.ingest import (
    FrameRecord,
    IngestSummary,
    describe_recording,
    ingest_recording,
)
from tcmap_cli.perception.meshing import MeshOptions, mesh_from_depth
from tcmap_cli.perception.pipeline import Perceived, perceive
from tcmap_cli.perception.segmentation import (
    SegmentOptions,
    auto_color,
    lab_to_hex,
    parse_color,
    resolve_color,
    segment,
)

__all__ = [
    "FrameRecord",
    "IngestSummary",
    "MeshOptions",
    "Perceived",
    "SegmentOptions",
    "auto_color",
    "describe_recording",
    "ingest_recording",
    "lab_to_hex",
    "mesh_from_depth",
    "parse_color",
    "perceive",
    "resolve_color",
    "segment",
]
