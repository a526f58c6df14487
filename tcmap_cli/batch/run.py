"""The client side of a batch: submit one task per recording, collect rows, write the table.

``OUT/batch.csv`` and ``OUT/batch.json`` are rewritten (atomically) after every recording, so
they always list what is done; recordings not reached yet say ``pending``. On Ctrl-C the
running recordings are asked to stop (they keep their frames done), the rest are cancelled, and
the table marks them ``cancelled``; the same command run again resumes.
"""

from __future__ import annotations

import csv
import logging
import math
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

from tcmap_cli.batch.jobs import Job, method_dirs
from tcmap_cli.batch.tasks import BATCH_FIELDS, failed_rows, run_job
from tcmap_cli.io.atomic import atomic_path
from tcmap_cli.io.export import PARTS_DIR, write_json
from tcmap_cli.io.output import make_folder

__all__ = ["BatchProgress", "previous_rows", "run_batch", "write_table"]

log = logging.getLogger(__name__)

#: After Ctrl-C, how long the running recordings get to write their files and stop, s.
STOP_GRACE_S = 60.0


class BatchProgress(Protocol):
    """Progress over recordings: ``update(rows)`` once per finished recording."""

    def update(self, rows: list[dict[str, Any]]) -> None:
        """One recording done (its rows)."""


def write_table(out: Path, rows: Sequence[dict[str, Any]], meta: dict[str, Any]) -> None:
    """``OUT/batch.csv`` (one line per row, :data:`BATCH_FIELDS`) and ``OUT/batch.json``."""

    def cell(v: Any) -> str:
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            return ""
        return format(v, ".6g") if isinstance(v, float) else str(v)

    with atomic_path(out / "batch.csv") as tmp, tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(BATCH_FIELDS)
        w.writerows([cell(r.get(f)) for f in BATCH_FIELDS] for r in rows)
    write_json(out / "batch.json", {**meta, "rows": list(rows)})


def previous_rows(out: Path) -> list[dict[str, Any]]:
    """The rows of ``OUT/batch.json`` from an earlier run ([] if none or unreadable)."""
    import json

    try:
        rows = json.loads((out / "batch.json").read_text()).get("rows", [])
    except (OSError, ValueError, AttributeError):
        return []
    return [r for r in rows if isinstance(r, dict) and r.get("path") and r.get("name")]


def _unfinished_rows(job: Job) -> list[dict[str, Any]]:
    """Rows of a job that did not report back after Ctrl-C: started or not, by its files."""
    started = any((d / "summary.json").is_file() or (d / PARTS_DIR).is_dir()
                  for d in method_dirs(job).values())  # fmt: skip
    why = ("stopped while running (the frames done are kept)" if started
           else "not run: the batch was interrupted")  # fmt: skip
    return failed_rows(job, "cancelled", why)


def _rows_of(fut: Any, job: Job) -> list[dict[str, Any]]:
    """A finished future's rows; a task that died (worker lost, …) fails its recording."""
    try:
        return fut.result()
    except Exception as err:
        return failed_rows(
            job, "failed", f"task failed on the cluster: {type(err).__name__}: {err}"
        )


def run_batch(
    client: Any,
    jobs: Sequence[Job],
    out: Path,
    *,
    meta: dict[str, Any] | None = None,
    progress: BatchProgress | None = None,
    earlier: Sequence[dict[str, Any]] = (),
) -> list[dict[str, Any]]:
    """Map every job on ``client``'s cluster; write the table; return its rows (job order).

    ``earlier`` rows (of recordings an earlier run in OUT mapped, not part of this one) are
    kept at the end of the table, unchanged.

    Raises
    ------
    KeyboardInterrupt
        After the running jobs stopped (or :data:`STOP_GRACE_S` passed) and the table marks
        the unfinished ones ``cancelled``.
    """
    from distributed import Event, as_completed, wait

    meta = {**(meta or {}), "jobs": len(jobs)}
    make_folder(out)
    rows: dict[str, list[dict[str, Any]]] = {j.name: failed_rows(j, "pending", "") for j in jobs}

    mine = {str(j.recording) for j in jobs}
    kept = [r for r in earlier if r["path"] not in mine]

    def table() -> list[dict[str, Any]]:
        return [r for j in jobs for r in rows[j.name]] + kept

    write_table(out, table(), meta)
    cancel = f"tcmap-batch-cancel-{uuid.uuid4().hex}"
    futures = {}
    for j in jobs:
        key = f"tcmap-batch-{j.name}-{uuid.uuid4().hex[:8]}"
        futures[client.submit(run_job, j, cancel, key=key, pure=False, retries=0)] = j
    todo = dict(futures)
    try:
        for fut in as_completed(list(futures)):
            job = todo.pop(fut)
            rows[job.name] = _rows_of(fut, job)
            write_table(out, table(), meta)
            if progress is not None:
                progress.update(rows[job.name])
    except KeyboardInterrupt:
        log.warning("interrupted: stopping the running recordings (Ctrl-C again to leave now)")
        try:  # queued jobs see the flag and return at once; running ones after a frame
            Event(cancel, client=client).set()
            wait(list(todo), timeout=STOP_GRACE_S)
        except (KeyboardInterrupt, TimeoutError, OSError):
            pass
        for fut, job in todo.items():
            if fut.done():
                rows[job.name] = _rows_of(fut, job)
            else:
                fut.cancel()
                rows[job.name] = _unfinished_rows(job)
        write_table(out, table(), {**meta, "status": "interrupted"})
        raise
    write_table(out, table(), {**meta, "status": "complete"})
    return [r for j in jobs for r in rows[j.name]]
