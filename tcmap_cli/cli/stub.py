"""``tcmap stub robots``: fake open_abb servers on localhost, one per robot of an irb120.yaml."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import click

if TYPE_CHECKING:
    from tcmap_cli.robot.config import CellConfig

__all__ = ["stub"]


@click.group("stub")
def stub() -> None:
    """Stand-ins for hardware, for trying tcmap without robots."""


@stub.command("robots")
@click.option(
    "--robots", "robots_yaml", required=True,
    type=click.Path(dir_okay=False, path_type=Path), help="The irb120.yaml to serve.",
)  # fmt: skip
@click.option(
    "--replay", type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="Answer from a recorded JSONL trace (trace.jsonl of a `tcmap control` run).",
)  # fmt: skip
@click.option(
    "--motion-time-scale", type=click.FloatRange(min=0), default=0.0, show_default=True,
    help="0: moves are instant; s: a move takes s × distance / speed.",
)  # fmt: skip
@click.option(
    "--duration", type=click.FloatRange(min=0), default=None,
    help="Stop after this many seconds (default: run until Ctrl-C).",
)  # fmt: skip
def robots(
    robots_yaml: Path, replay: Path | None, motion_time_scale: float, duration: float | None
) -> None:
    """Serve one fake open_abb RAPID server per robot, on 127.0.0.1 only.

    Each stub listens on the robot's port from the yaml, speaks open_abb's protocol byte for
    byte, and starts at the robot's `home` pose. Prints `NAME HOST:PORT` per robot when ready.
    """
    from tcmap_cli.control.config import load_config
    from tcmap_cli.robot.stub import serve_stubs

    config = load_config(robots_yaml)

    def ready(bound: CellConfig) -> None:
        for r in bound.robots:
            click.echo(f"{r.name} {r.host}:{r.port}")

    try:
        serve_stubs(
            config, duration_s=duration, motion_time_scale=motion_time_scale, replay=replay,
            on_ready=ready,
        )  # fmt: skip
    except KeyboardInterrupt:
        click.echo("tcmap: stubs stopped", err=True)
