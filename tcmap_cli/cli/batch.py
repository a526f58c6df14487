"""``tcmap batch REC... -o OUT``: map many recordings at once on Dask distributed."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from tcmap_cli.cli.map import command_line, inputs_from, is_quiet, map_settings_options
from tcmap_cli.cli.options import output_option

if TYPE_CHECKING:
    from tcmap_cli.io.output import OutputClaim

__all__ = ["batch"]


class _Bar:
    """A tqdm bar over recordings on stderr (terminals only; ``-q`` silences it)."""

    def __init__(self, total: int, quiet: bool) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, unit="rec", file=sys.stderr, desc="batch",
                        disable=True if quiet else None, leave=False, dynamic_ncols=True)  # fmt: skip
        self.failed = 0

    def update(self, rows: list[dict[str, Any]]) -> None:
        self.failed += any(r["status"] == "failed" for r in rows)
        if self.failed:
            self.bar.set_postfix(failed=self.failed, refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def _claim_out(out: Path, overwrite: bool, recordings: list[Path]) -> OutputClaim:
    """Claim OUT: new, empty, an earlier batch's folder (resumed), or any with ``--overwrite``."""
    from tcmap_cli.io.output import claim_folder

    resume = (out / "batch.json").is_file()
    return claim_folder(out, overwrite=overwrite or resume, inputs=recordings)


@click.command("batch")
@click.argument("recordings", nargs=-1, type=click.Path(path_type=Path))
@click.option("--from", "from_list", type=click.Path(dir_okay=False, path_type=Path),
              help="Also map the recordings listed in this file (one per line, # comments).")  # fmt: skip
@output_option("Batch folder: OUT/<name>/ per recording, OUT/batch.csv and batch.json.",
               required=True)  # fmt: skip
@click.option("--method", type=click.Choice(["tc", "ntc", "both"]), default="tc",
              show_default=True,
              help="tc, ntc, or both in one pass (into OUT/<name>/tc and OUT/<name>/ntc).")  # fmt: skip
@click.option("--ply", is_flag=True, help="Also write each frame's coloured mesh (ply/).")
@click.option("--workers", type=click.IntRange(min=1),
              help="Local worker processes, one thread each [the machine's cores].")  # fmt: skip
@click.option("--scheduler", metavar="ADDRESS|FILE",
              help="Use an existing Dask cluster: scheduler address (tcp://host:8786) or "
              "scheduler file. Its workers must reach the recordings and OUT at the same paths.")  # fmt: skip
@map_settings_options
@click.pass_context
def batch(ctx: click.Context, recordings: tuple[Path, ...], from_list: Path | None, out: Path,
          method: str, ply: bool, workers: int | None, scheduler: str | None,
          **kw: Any) -> None:  # fmt: skip
    """Map each RECORDING as `tcmap map` does, many at once on Dask distributed.

    Each recording's target is --target, else target.ply (or <stem>.target.ply) beside it,
    else its last frame; a <stem>.groundtruth.npz or groundtruth.npz beside it is scored.
    OUT/<name>/ holds what `tcmap map -o` writes; OUT/batch.csv and OUT/batch.json one row per
    recording (and method). A failing recording fails alone. Run the same command again to
    resume: recordings complete with the same options are skipped, the others redone. Ctrl-C
    stops cleanly (exit 130); exit 1 if any recording failed.
    """
    from tcmap_cli.batch import make_jobs, open_client, read_list, run_batch
    from tcmap_cli.batch.run import previous_rows

    overwrite = kw.pop("overwrite")
    quiet = is_quiet(ctx, kw)
    if workers is not None and scheduler is not None:
        msg = "--workers starts a local cluster; with --scheduler the cluster has its workers"
        raise click.UsageError(msg)
    if kw.get("groundtruth") is not None:
        msg = "--groundtruth: batch scores the groundtruth.npz beside each recording"
        raise click.UsageError(msg)
    recs = list(recordings) + (read_list(from_list) if from_list is not None else [])
    inputs = inputs_from(kw)
    earlier = [] if overwrite else previous_rows(out)
    known = {Path(r["path"]): r["name"] for r in earlier}
    jobs = make_jobs(recs, out, method, inputs, ply=ply, command=command_line(),
                     known_names=known, redo=overwrite)  # fmt: skip
    meta = {"command": command_line(), "method": method, "out": str(out.resolve())}
    with (
        _claim_out(out, overwrite, [j.recording for j in jobs]),
        open_client(workers, scheduler) as client,
    ):
        bar = _Bar(len(jobs), quiet)
        try:
            rows = run_batch(client, jobs, out, meta=meta, progress=bar, earlier=earlier)
        finally:
            bar.close()
    counts: dict[str, int] = {}
    for r in rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    for r in rows:
        if r["status"] == "failed":
            click.echo(f"tcmap: {r['name']} ({r['method']}) failed: {r['reason']}", err=True)
    click.echo(f"{out}: {len(jobs)} recordings, rows "
               + ", ".join(f"{n} {s}" for s, n in sorted(counts.items()))
               + f" (see {out / 'batch.csv'})")  # fmt: skip
    if counts.get("failed"):
        ctx.exit(1)
