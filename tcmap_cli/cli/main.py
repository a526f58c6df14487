"""The ``tcmap`` command group: global options, lazy sub-commands, and error reporting.

Sub-commands live one per module in this package and are imported only when invoked, so that
``tcmap --help`` stays fast and a broken optional dependency only affects its command. Every
:class:`~tcmap_cli.errors.TcmapError` reaches the user here, once, as one line on stderr with the
error's exit code (2 for bad input or usage); ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import os

# The per-frame linear algebra is small: two BLAS/OpenMP threads make it 17–100× slower on this
# kind of machine (measured; docs/mapper.md). Set before numpy is first imported; an explicit value wins.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import importlib  # noqa: E402
import logging  # noqa: E402
import sys  # noqa: E402
from typing import Any  # noqa: E402

import click  # noqa: E402

from tcmap_cli import __version__  # noqa: E402
from tcmap_cli._log import NOTE, quiet_level  # noqa: E402
from tcmap_cli.errors import TcmapError  # noqa: E402

__all__ = ["cli", "main"]

#: command name -> (module in tcmap_cli.cli, attribute, one-line help)
COMMANDS: dict[str, tuple[str, str, str]] = {
    "bench": ("bench", "bench", "Benchmark the mapper stages and ZoomOut against pyFM."),
    "simulate": ("simulate", "simulate", "Simulate a deforming object: ROS 2 MCAP + ground truth."),
    "info": ("info", "info", "Describe a recording: topics, streams and object colour used."),
    "ingest": ("ingest", "ingest", "Segment and mesh every frame of a recording."),
    "map": ("map", "map_cmd", "Time-consistent maps of a recording to a target, exported."),
    "compare": ("compare", "compare", "Time-consistent maps against plain ZoomOut, with plots."),
    "batch": ("batch", "batch", "Map many recordings at once on Dask distributed."),
    "render": ("render", "render", "Draw a map, compare or control output: video or frames."),
    "control": ("control", "control", "Drive robots to deform the object into the target shape."),
    "stub": ("stub", "stub", "Fake open_abb robot servers on localhost (stub robots)."),
}

CONTEXT_SETTINGS = {"help_option_names": ["-h", "--help"], "max_content_width": 100}


class LazyGroup(click.Group):
    """A click group whose commands are imported on first use."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in COMMANDS:
            return None
        module, attr, _ = COMMANDS[cmd_name]
        mod = importlib.import_module(f"tcmap_cli.cli.{module}")
        return getattr(mod, attr)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        # List commands from the registry without importing them.
        rows = [(name, COMMANDS[name][2]) for name in self.list_commands(ctx)]
        with formatter.section("Commands"):
            formatter.write_dl(rows)

    def invoke(self, ctx: click.Context) -> Any:
        debug = bool(ctx.params.get("debug"))
        try:
            return super().invoke(ctx)
        except TcmapError as err:
            if debug:
                raise
            click.echo(f"tcmap: error: {err}", err=True)
            ctx.exit(err.exit_code)
        except KeyboardInterrupt:
            if debug:
                raise
            click.echo("tcmap: interrupted", err=True)
            ctx.exit(130)


class _Formatter(logging.Formatter):
    """``tcmap: message`` for notes, ``tcmap: warning: message`` for the other levels."""

    def format(self, record: logging.LogRecord) -> str:
        msg = record.getMessage()
        if record.levelno == NOTE:
            return f"tcmap: {msg}"
        text = f"tcmap: {record.levelname.lower()}: {msg}"
        if record.exc_info:
            text += "\n" + self.formatException(record.exc_info)
        return text


def configure_logging(verbose: int, quiet: int) -> None:
    """Logs go to stderr: notes and warnings by default, INFO with -v, DEBUG with -vv.

    ``quiet`` counts ``-q``: one drops the notes, two the warnings too (:func:`quiet_level`).
    """
    level = quiet_level(quiet) if quiet else max(logging.DEBUG, NOTE - 15 * verbose)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_Formatter())
    pkg = logging.getLogger("tcmap_cli")
    pkg.handlers[:] = [handler]  # one handler per invocation, on the current stderr
    pkg.setLevel(level)


@click.group(cls=LazyGroup, context_settings=CONTEXT_SETTINGS)
@click.version_option(__version__, "-V", "--version", prog_name="tcmap")
@click.option("-v", "--verbose", count=True, help="More log output on stderr (-vv for debug).")
@click.option("-q", "--quiet", count=True,
              help="No progress bars or notes; warnings and errors still print (-qq: errors only).")  # fmt: skip
@click.option("--debug", is_flag=True, help="Show tracebacks for errors.")
@click.pass_context
def cli(ctx: click.Context, verbose: int, quiet: int, debug: bool) -> None:
    """tcmap: time-consistent surface maps from RGB-D recordings, for robot shape control.

    Run `tcmap COMMAND --help` for each command's options.
    """
    configure_logging(verbose, quiet)
    ctx.ensure_object(dict)
    ctx.obj.update(verbose=verbose, quiet=quiet, debug=debug)


def main() -> None:
    """Console-script entry point."""
    cli(prog_name="tcmap")
