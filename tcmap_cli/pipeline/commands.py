"""One call per CLI command: ``map_recording`` (``tcmap map``) and ``compare_recording``.

They resolve the defaults the card promises (the bundled sample without a recording, a
``target.ply`` beside the recording, a new output folder named after the recording), open the
frames, run, and return the summaries.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from tcmap_cli._log import NOTE
from tcmap_cli.errors import InputError, OutputError, PerceptionError
from tcmap_cli.io.export import PARTS_DIR, FrameRow
from tcmap_cli.io.output import OutputClaim, claim_file, claim_folder
from tcmap_cli.mapping import MapperOptions
from tcmap_cli.pipeline.compare import PLOTS, run_compare
from tcmap_cli.pipeline.groundtruth import GroundTruth
from tcmap_cli.pipeline.run import MethodOutput, RunOptions, RunResult, run_map
from tcmap_cli.pipeline.source import FrameSource, RecordingOptions, open_frame_source
from tcmap_cli.pipeline.target import TargetChoice, resolve_target

if TYPE_CHECKING:
    from tcmap_cli.perception import MeshOptions, SegmentOptions

__all__ = [
    "SAMPLE_RECORDING",
    "Inputs",
    "Progress",
    "bundled_sample",
    "check_output_dir",
    "compare_recording",
    "default_output_dir",
    "map_recording",
    "sample_candidates",
]

log = logging.getLogger(__name__)

#: The sample shipped in the repository, relative to its root.
SAMPLE_RECORDING = Path("sample_data") / "sheet-bend" / "recording.mcap"


class Progress(Protocol):
    """Progress reporting: ``start(total)`` once, then ``update(row)`` per recording frame."""

    def start(self, total: int | None) -> None:
        """Begin; ``total`` is an upper bound on the frames (None = unknown)."""

    def update(self, row: FrameRow) -> None:
        """One recording frame done (mapped or skipped)."""


@dataclass(frozen=True)
class Inputs:
    """What to read and how (the options shared by ``map`` and ``compare``).

    Attributes
    ----------
    recording : a recording (any container ingest reads) or an ingest folder; None = the sample.
    target : a mesh file or a recording; None = ``target.ply`` beside, else the last frame.
    target_frame : frame of a recording target (default: its last meshed frame).
    groundtruth : ``groundtruth.npz`` of ``tcmap simulate``, to score the maps.
    rec_opts : stream choice. seg_opts, mesh_opts : perception (None = defaults).
    mapper : mapper options.
    force : go on when the object mask looks like background (``--force``).
    """

    recording: Path | None = None
    target: Path | None = None
    target_frame: int | None = None
    groundtruth: Path | None = None
    rec_opts: RecordingOptions = field(default_factory=RecordingOptions)
    seg_opts: SegmentOptions | None = None
    mesh_opts: MeshOptions | None = None
    mapper: MapperOptions = field(default_factory=MapperOptions)
    force: bool = False


def sample_candidates() -> list[Path]:
    """Where the bundled sample may be, in order.

    Installed package data first (a wheel's ``tcmap_cli/sample_data/``), then the source
    checkout's ``sample_data/`` (editable installs and running from the repository).
    """
    import tcmap_cli

    pkg = Path(tcmap_cli.__file__).resolve().parent
    return [pkg / SAMPLE_RECORDING, pkg.parent / SAMPLE_RECORDING]


def bundled_sample(candidates: list[Path] | None = None) -> Path:
    """The bundled sample recording (``sample_data/sheet-bend/recording.mcap``).

    Parameters
    ----------
    candidates : where to look (default :func:`sample_candidates`); the first file found wins.

    Raises
    ------
    InputError
        None of the candidates exists.
    """
    cands = sample_candidates() if candidates is None else candidates
    for path in cands:
        if path.is_file():
            return path
    msg = (f"bundled sample not found (looked for {', '.join(map(str, cands))}); "
           "give a RECORDING")  # fmt: skip
    raise InputError(msg)


def default_output_dir(recording: Path, suffix: str, base: Path | None = None) -> Path:
    """A new folder in ``base`` (default: the current one) named after the recording.

    ``<stem>-<suffix>``; a generic stem (``recording``) takes its folder's name instead
    (``sample_data/sheet-bend/recording.mcap`` → ``sheet-bend-map``); ``-2``, ``-3``, … when taken.
    """
    recording = Path(recording)
    stem = recording.stem if recording.is_file() else recording.name
    if stem in ("recording", "") and recording.parent.name:
        stem = recording.resolve().parent.name
    base = Path.cwd() if base is None else base
    cand = base / f"{stem}-{suffix}"
    n = 2
    while cand.exists():
        cand = base / f"{stem}-{suffix}-{n}"
        n += 1
    return cand


def check_output_dir(out: Path, overwrite: bool) -> None:
    """Refuse a file in the way, or an existing non-empty folder without ``overwrite``.

    A quick check before any work; :func:`~tcmap_cli.io.output.claim_folder` checks again
    under the claim.
    """
    if out.exists() and not out.is_dir():
        msg = f"{out}: exists and is not a folder"
        raise OutputError(msg)
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        msg = f"{out}: output folder exists and is not empty (use --overwrite)"
        raise OutputError(msg)


#: What map/compare write in an output folder (removed by ``--overwrite`` before a new run).
_OUTPUTS = ("maps.npz", "frames.csv", "summary.json", "comparison.json", "ply", "tc", "ntc",
            "video.mp4", PARTS_DIR, *PLOTS)  # fmt: skip


def _claim_output(
    out: Path | None, rec: Path, inputs: Inputs, overwrite: bool, suffix: str
) -> OutputClaim:
    """Claim ``out`` (or a new folder named after the recording) under the output policy."""
    sources = [rec, inputs.target, inputs.groundtruth]
    if out is not None:
        claim = claim_folder(out, overwrite=overwrite, inputs=sources)
        claim.remove_previous(_OUTPUTS)
        return claim
    for _ in range(100):  # another run may take the same default name meanwhile: take the next
        cand = default_output_dir(rec, suffix)
        try:
            claim = claim_folder(cand, inputs=sources)
        except OutputError:
            if cand.exists():
                continue
            raise
        log.log(NOTE, "output: %s", cand)
        return claim
    msg = f"{rec}: no free default output folder name; give -o"
    raise OutputError(msg)


def _prepare(
    inputs: Inputs, out: Path | None, overwrite: bool, suffix: str, stack: contextlib.ExitStack
) -> tuple[Path, Path, GroundTruth | None]:
    rec = inputs.recording
    if rec is None:
        rec = bundled_sample()
        log.log(NOTE, "no RECORDING given: mapping the bundled sample %s", rec)
    if not Path(rec).exists():
        msg = f"{rec}: no such recording"
        raise InputError(msg)
    if out is not None:
        check_output_dir(out, overwrite)  # before loading anything
    gt = GroundTruth.load(inputs.groundtruth) if inputs.groundtruth is not None else None
    claim = stack.enter_context(_claim_output(out, Path(rec), inputs, overwrite, suffix))
    return Path(rec), claim.path, gt


@contextlib.contextmanager
def _io_errors() -> Iterator[None]:
    """An OS error writing outputs (permissions, full disk) becomes one line, exit 2."""
    try:
        yield
    except OSError as err:
        where = err.filename if err.filename is not None else "output"
        msg = f"{where}: {err.strerror or err}"
        raise InputError(msg) from err


def _open(inputs: Inputs, rec: Path) -> FrameSource:
    return open_frame_source(
        rec, inputs.rec_opts, inputs.seg_opts, inputs.mesh_opts, force=inputs.force
    )


def _require_mapped(rec: Path, out_dir: Path, summary: dict[str, Any]) -> None:
    """Raise when no frame was mapped (the outputs stay, the reasons are named)."""
    frames = summary.get("frames", {})
    if frames.get("mapped", 0) > 0 or summary.get("status") not in (None, "complete"):
        return
    kinds = frames.get("skipped_reasons", {})  # kind of reason -> count
    examples = frames.get("skipped_examples", {})  # kind -> "frame K: the whole reason"
    top = sorted(kinds.items(), key=lambda kv: -kv[1])[:2]
    # The whole reason of each kind's first frame: "mapping" alone does not say what failed.
    whole = {k: examples.get(k, k).split(": ", 1)[-1] for k, _ in top}
    why = "; ".join(f"{n} × {whole[kind]}" for kind, n in top) or "the recording has no frame"
    msg = (
        f"{rec}: none of the {frames.get('total', 0)} frames could be mapped ({why}); "
        f"details in {out_dir / 'frames.csv'}"
    )
    raise PerceptionError(msg)


def _target(inputs: Inputs, rec: Path) -> TargetChoice:
    return resolve_target(rec, inputs.target, inputs.target_frame, lambda p: _open(inputs, p))


def _fan_out(callbacks: list[Callable[[FrameRow], None]]) -> Callable[[FrameRow], None]:
    """One per-frame callback that calls each of ``callbacks``."""

    def call(row: FrameRow) -> None:
        for f in callbacks:
            f(row)

    return call


def map_recording(
    inputs: Inputs,
    out: str | os.PathLike[str] | None = None,
    *,
    method: str = "tc",
    ply: bool = False,
    mcap_out: str | os.PathLike[str] | None = None,
    overwrite: bool = False,
    progress: Progress | None = None,
    command: str = "",
    prefetch: int = RunOptions.prefetch,
    producer: str = RunOptions.producer,
    basis_ahead: bool = RunOptions.basis_ahead,
    extra_inputs: dict[str, Any] | None = None,
    on_frame: Callable[[FrameRow], None] | None = None,
) -> tuple[Path, RunResult]:
    """``tcmap map``: map a recording, write the export contract into ``out``.

    ``method`` "both" maps TC and NTC in one pass into ``out/tc`` and ``out/ntc``.
    ``prefetch`` frames are perceived ahead of the mapper by a ``producer`` ("process" or
    "thread"; 0 = none); a producer process also solves their bases with ``basis_ahead``.
    ``extra_inputs`` are added to summary.json's ``inputs``; ``on_frame`` is called after each
    recording frame (after ``progress``; raising KeyboardInterrupt there stops the run cleanly).

    Returns
    -------
    (the output folder, the run result with the summary).
    """
    if method not in ("tc", "ntc", "both"):
        msg = f"--method {method!r}: expected tc, ntc or both"
        raise InputError(msg)
    if method == "both" and mcap_out is not None:
        msg = "--mcap-out: one results MCAP per method; not with --method both"
        raise InputError(msg)
    callbacks = [f for f in (progress.update if progress else None, on_frame) if f is not None]
    with contextlib.ExitStack() as stack:
        rec, out_dir, gt = _prepare(
            inputs, Path(out) if out is not None else None, overwrite, "map", stack
        )
        if mcap_out is not None:
            sources = [rec, inputs.target, inputs.groundtruth]
            stack.enter_context(
                claim_file(mcap_out, overwrite=overwrite, inputs=sources, option="--mcap-out")
            )
        target = _target(inputs, rec)
        src = stack.enter_context(_open(inputs, rec))
        if gt is not None:
            gt.check_run(target.mesh, target.path, src.n_frames)
        stack.enter_context(_io_errors())
        if progress is not None:
            progress.start(src.n_frames)
        if method == "both":
            outputs = {m: MethodOutput(out_dir / m, ply) for m in ("tc", "ntc")}
        else:
            outputs = {method: MethodOutput(out_dir, ply, Path(mcap_out) if mcap_out else None)}
        res = run_map(
            src,
            target,
            outputs,
            inputs.mapper,
            run_options=RunOptions(
                inputs={"command": command, "recording": str(rec), **(extra_inputs or {})},
                prefetch=prefetch,
                producer=producer,
                basis_ahead=basis_ahead,
            ),
            groundtruth=gt,
            on_frame=_fan_out(callbacks) if callbacks else None,
        )
    main_method = "tc" if method == "both" else method
    _require_mapped(rec, outputs[main_method].out_dir, res.summaries[main_method])
    return out_dir, res


def compare_recording(
    inputs: Inputs,
    out: str | os.PathLike[str] | None = None,
    *,
    overwrite: bool = False,
    progress: Progress | None = None,
    command: str = "",
    plot_format: str = "png",
) -> tuple[Path, dict[str, Any]]:
    """``tcmap compare --ntc``: TC and NTC in one pass, comparison.json and plots in ``out``.

    ``plot_format``: png (200 dpi), svg or pdf.
    """
    from tcmap_cli.render.plots import plot_names

    plot_names(plot_format)  # a bad format fails before the run, not after it
    with contextlib.ExitStack() as stack:
        rec, out_dir, gt = _prepare(
            inputs, Path(out) if out is not None else None, overwrite, "compare", stack
        )
        target = _target(inputs, rec)
        src = stack.enter_context(_open(inputs, rec))
        if gt is not None:
            gt.check_run(target.mesh, target.path, src.n_frames)
        stack.enter_context(_io_errors())
        if progress is not None:
            progress.start(src.n_frames)
        comparison = run_compare(
            src,
            target,
            out_dir,
            inputs.mapper,
            run_options=RunOptions(inputs={"command": command, "recording": str(rec)}),
            groundtruth=gt,
            on_frame=progress.update if progress is not None else None,
            plot_format=plot_format,
        )
    tc = json.loads((out_dir / "tc" / "summary.json").read_text())
    _require_mapped(rec, out_dir / "tc", tc)
    return out_dir, comparison
