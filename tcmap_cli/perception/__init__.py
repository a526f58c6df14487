"""Segmentation of the object in RGB-D frames and meshing of its visible surface."""

from tcmap_cli.perception.choice import Candidate, ObjectChoice, choose_object
from tcmap_cli.perception.coverage import LOW_COVERAGE, CoverageCheck, frame_coverage
from tcmap_cli.perception.ingest import (
    FrameRecord,
    IngestSummary,
    describe_recording,
    ingest_recording,
)
from tcmap_cli.perception.meshing import MeshOptions, mask_coverage, mesh_from_depth
from tcmap_cli.perception.pipeline import Perceived, Perceiver, perceive
from tcmap_cli.perception.segmentation import (
    SegmentOptions,
    lab_to_hex,
    parse_color,
    segment,
)

__all__ = [
    "LOW_COVERAGE",
    "Candidate",
    "CoverageCheck",
    "FrameRecord",
    "IngestSummary",
    "MeshOptions",
    "ObjectChoice",
    "Perceived",
    "Perceiver",
    "SegmentOptions",
    "choose_object",
    "describe_recording",
    "frame_coverage",
    "ingest_recording",
    "lab_to_hex",
    "mask_coverage",
    "mesh_from_depth",
    "parse_color",
    "perceive",
    "segment",
]
