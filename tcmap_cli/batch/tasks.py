"""What a Dask worker runs for one recording: :func:`run_job`, returning its table rows.

It never raises for a recording's own problem: a bad recording, a worker that cannot write OUT,
or an unexpected error becomes a ``failed`` row with the reason, so one recording fails alone.
A cancel flag (a :class:`distributed.Event`) set by the client stops a running job between
frames, after its files for the frames done are written (as Ctrl-C does for ``tcmap map``).
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import socket
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from tcmap_cli.batch.jobs import Job, default_groundtruth_path, job_key, method_dirs
from tcmap_cli.errors import TcmapError

__all__ = ["BATCH_FIELDS", "failed_rows", "run_job"]

log = logging.getLogger(__name__)

#: Columns of OUT/batch.csv (one row per recording and method), in order.
BATCH_FIELDS = (
    "name", "path", "method", "status", "reason", "frames", "mapped", "skipped",
    "tracked_points", "mapping_hz", "end_to_end_hz", "first_error_norm", "last_error_norm",
    "gt_map_error_mean", "gt_drift_median_max", "gt_jump_fraction", "wall_s", "worker", "output",
)  # fmt: skip

#: How often a running job asks whether the batch was cancelled, s.
CANCEL_POLL_S = 1.0


def _row(job: Job, method: str, status: str, reason: str = "", **figures: Any) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(BATCH_FIELDS)
    row.update(name=job.name, path=str(job.recording), method=method, status=status,
               reason=reason, output=str(method_dirs(job)[method]), **figures)  # fmt: skip
    return row


def failed_rows(job: Job, status: str, reason: str, **figures: Any) -> list[dict[str, Any]]:
    """One row per method of ``job`` with the same status and reason."""
    return [_row(job, m, status, reason, **figures) for m in method_dirs(job)]


def _figures(summary: dict[str, Any], out_dir: Path) -> dict[str, Any]:
    """The table's figures from a method's summary.json and maps.npz (memory-mapped)."""
    from tcmap_cli.io.export import load_maps

    fr, tm = summary.get("frames", {}), summary.get("timing", {})
    gt = summary.get("groundtruth") or {}
    first = last = math.nan
    if fr.get("mapped"):
        e = load_maps(out_dir / "maps.npz")["error_norm"]
        first, last = float(e[0]), float(e[-1])
    return {
        "frames": fr.get("total"),
        "mapped": fr.get("mapped"),
        "skipped": fr.get("skipped"),
        "tracked_points": fr.get("tracked_points"),
        "mapping_hz": (tm.get("mapping") or {}).get("hz_median"),
        "end_to_end_hz": (tm.get("end_to_end") or {}).get("hz_median"),
        "first_error_norm": first,
        "last_error_norm": last,
        "gt_map_error_mean": gt.get("map_error_mean"),
        "gt_drift_median_max": gt.get("drift_median_max"),
        "gt_jump_fraction": gt.get("jump_fraction"),
        "wall_s": tm.get("wall_s"),
    }


def _drop_if_empty(job: Job) -> None:
    """A job that wrote nothing leaves no empty folder behind."""
    with contextlib.suppress(OSError):
        job.out_dir.rmdir()


def _done_before(job: Job, key: str) -> list[dict[str, Any]] | None:
    """Rows ``skipped`` if every method's outputs are complete and made with ``key``."""
    rows = []
    for m, d in method_dirs(job).items():
        try:
            s = json.loads((d / "summary.json").read_text())
        except (OSError, ValueError):
            return None
        same = (s.get("inputs") or {}).get("batch", {}).get("key") == key
        files = (d / "maps.npz").is_file() and (d / "frames.csv").is_file()
        mapped = (s.get("frames") or {}).get("mapped", 0)  # none mapped: that run failed
        if s.get("status") != "complete" or not same or not files or not mapped:
            return None
        rows.append(_row(job, m, "skipped", "complete from an earlier run with the same options",
                         **_figures(s, d)))  # fmt: skip
    return rows


def _check_writable(job: Job, host: str) -> str:
    """'' if this worker can create files in ``OUT/<name>``, else why not."""
    from tcmap_cli.io.output import make_folder

    hint = "every worker must reach OUT, e.g. on a shared file system"
    try:
        make_folder(job.out_dir)
        with tempfile.TemporaryFile(dir=job.out_dir):
            pass
    except TcmapError as err:
        return f"worker {host} cannot write {job.out_dir}: {err} ({hint})"
    except OSError as err:
        return f"worker {host} cannot write {job.out_dir}: {err.strerror or err} ({hint})"
    return ""


def _cancel_check(event_name: str | None) -> Callable[[Any], None] | None:
    """A per-frame callback raising KeyboardInterrupt once the batch's cancel event is set.

    Raises
    ------
    KeyboardInterrupt
        The event is set already (the batch was interrupted before this job started).
    """
    if event_name is None:
        return None
    from distributed import Event

    event = Event(event_name)
    if event.is_set():
        raise KeyboardInterrupt
    last = [time.monotonic()]

    def check(_row: Any) -> None:
        now = time.monotonic()
        if now - last[0] >= CANCEL_POLL_S:
            last[0] = now
            try:
                stop = event.is_set()
            except Exception:  # the scheduler is gone: nobody will collect the result
                stop = True
            if stop:
                raise KeyboardInterrupt

    return check


def run_job(job: Job, cancel_event: str | None = None) -> list[dict[str, Any]]:
    """Map one recording into ``job.out_dir`` (or skip it when already done); its rows.

    Parameters
    ----------
    job : the recording and options.
    cancel_event : name of a :class:`distributed.Event`; once set, the job stops after the
        current frame (files of the frames done written) with status ``cancelled``.
    """
    from tcmap_cli.pipeline.commands import map_recording

    host = socket.gethostname()
    t0 = time.perf_counter()
    if not job.inputs.groundtruth:
        job = replace(job, inputs=replace(job.inputs,
                                          groundtruth=default_groundtruth_path(job.recording)))  # fmt: skip
    try:
        on_frame = _cancel_check(cancel_event)
    except KeyboardInterrupt:
        return failed_rows(job, "cancelled", "not run: the batch was interrupted", worker=host)
    try:
        key = job_key(job)
        done = None if job.redo else _done_before(job, key)
        if done is not None:
            return [{**r, "worker": host} for r in done]
        why = _check_writable(job, host)
        if why:
            return failed_rows(job, "failed", why, worker=host)
        _, res = map_recording(job.inputs, job.out_dir, method=job.method, ply=job.ply,
                               overwrite=True, command=job.command,
                               extra_inputs={"batch": {"key": key, "name": job.name}},
                               on_frame=on_frame)  # fmt: skip
    except KeyboardInterrupt:
        _drop_if_empty(job)
        return failed_rows(job, "cancelled", "cancelled while running (the frames done are kept)",
                           worker=host, wall_s=time.perf_counter() - t0)  # fmt: skip
    except TcmapError as err:
        _drop_if_empty(job)
        return failed_rows(job, "failed", str(err), worker=host, wall_s=time.perf_counter() - t0)
    except Exception as err:  # one recording's bug must not end the batch
        log.exception("%s: unexpected error", job.recording)
        _drop_if_empty(job)
        return failed_rows(job, "failed", f"{type(err).__name__}: {err}", worker=host,
                           wall_s=time.perf_counter() - t0)  # fmt: skip
    return [
        _row(job, m, "ok", **{**_figures(res.summaries[m], d), "worker": host})
        for m, d in method_dirs(job).items()
    ]
