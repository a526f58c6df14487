"""The offline pipeline: recording → perception → time-consistent mapper → export, scoring, plots."""

from tcmap_cli.pipeline.compare import PLOTS, compare_outputs, run_compare
from tcmap_cli.pipeline.groundtruth import GroundTruth, Scores, score_maps
from tcmap_cli.pipeline.metrics import jump_mask, method_metrics, rate_stats, total_variation
from tcmap_cli.pipeline.run import METHODS, MethodOutput, RunOptions, RunResult, ntc_result, run_map
from tcmap_cli.pipeline.source import (
    FrameSource,
    IngestFolderSource,
    RecordingOptions,
    RecordingSource,
    SourceFrame,
    is_ingest_folder,
    open_frame_source,
)
from tcmap_cli.pipeline.target import TargetChoice, default_target_path, resolve_target

__all__ = [
    "METHODS",
    "PLOTS",
    "FrameSource",
    "GroundTruth",
    "IngestFolderSource",
    "MethodOutput",
    "RecordingOptions",
    "RecordingSource",
    "RunOptions",
    "RunResult",
    "Scores",
    "SourceFrame",
    "TargetChoice",
    "compare_outputs",
    "default_target_path",
    "is_ingest_folder",
    "jump_mask",
    "method_metrics",
    "ntc_result",
    "open_frame_source",
    "rate_stats",
    "resolve_target",
    "run_compare",
    "run_map",
    "score_maps",
    "total_variation",
]
