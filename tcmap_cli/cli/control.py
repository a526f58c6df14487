"""``tcmap control``: closed-loop shape control with ABB IRB120 robots (open_abb server)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from tcmap_cli.cli.info import seg_options, segment_options_from
from tcmap_cli.cli.options import output_option, overwrite_option

if TYPE_CHECKING:
    from tcmap_cli.control.loop import Progress

__all__ = ["control"]


class ProgressLine:
    """Live progress on stderr: one line rewritten on a terminal, a line every 10 moves else."""

    def __init__(self, every: int = 10) -> None:
        self.tty = sys.stderr.isatty()
        self.every = every
        self.shown = False

    def __call__(self, p: Progress) -> None:
        """Show where the loop is after a move."""
        what = (
            f"control {p.n_control}/{p.max_iterations}" if p.phase == "control"
            else f"explore {p.k}"
        )  # fmt: skip
        text = f"{what}  ‖e‖ {p.error_norm:.4g} m  {-100 * p.reduction:+.1f} %  {p.rate_hz:.1f} Hz"
        if self.tty:
            sys.stderr.write("\r\033[K" + text)
            sys.stderr.flush()
            self.shown = True
        elif p.k % self.every == 0:
            click.echo(text, err=True)

    def close(self) -> None:
        """End the rewritten line."""
        if self.shown:
            sys.stderr.write("\n")
            sys.stderr.flush()


@click.command("control")
@click.option(
    "--robots", "robots_yaml", type=click.Path(dir_okay=False, path_type=Path),
    help="The irb120.yaml (robots, limits, control options; see --print-example-config).",
)  # fmt: skip
@click.option(
    "--target", type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="Target shape mesh (default: target: in the yaml).",
)  # fmt: skip
@click.option("--sim", metavar="SCENARIO", help="Simulate object and robots (stubs started here).")
@click.option("--camera", type=click.Choice(["realsense"]), help="Live camera.")
@click.option(
    "--replay", type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help=(
        "Replay a recording as the camera. The robots of the yaml must be listening (real "
        "controllers, or `tcmap stub robots`), or give --stub."
    ),
)  # fmt: skip
@click.option(
    "--stub", is_flag=True,
    help="With --camera/--replay: start stub robots here instead of the yaml's (a dry run).",
)  # fmt: skip
@output_option(
    "Folder for trace.jsonl, iterations.jsonl, summary.json, error.png, actions.png "
    "(and sim.jsonl, ground truth, with --sim SCENARIO).",
    dest="out_dir", default=Path("control_run"),
)  # fmt: skip
@overwrite_option
@click.option(
    "--max-iterations", type=click.IntRange(min=1), help="Override control.max_iterations."
)
@click.option(
    "--motion-time-scale", type=click.FloatRange(min=0), default=0.0, show_default=True,
    help="Simulation only: 0 = stub moves are instant, 1 = real-speed moves.",
)  # fmt: skip
@click.option(
    "--print-example-config", is_flag=True,
    help="Print a documented example irb120.yaml and exit.",
)  # fmt: skip
@click.option("-q", "--quiet", count=True,
              help="No live progress or notes; warnings still print (-qq: errors only).")  # fmt: skip
@seg_options
@click.pass_context
def control(
    ctx: click.Context, robots_yaml: Path | None, target: Path | None, sim: str | None,
    camera: str | None, replay: Path | None, stub: bool, out_dir: Path, overwrite: bool,
    max_iterations: int | None, motion_time_scale: float, print_example_config: bool,
    quiet: int, **seg_kw: Any,
) -> None:  # fmt: skip
    """Deform the object into the target shape with the robots, closed loop.

    Each iteration one gripper moves by u = −α L̂⁺ e (paper eq. 25), grippers in turn, after B
    exploratory moves per gripper. Every target is checked (workspace box, step limits, tool
    distance) before it is sent. Shows progress on stderr (iteration, ‖e‖, reduction, Hz) and
    prints a JSON summary on stdout. Stops on converged, plateau or max_iterations (exit 0),
    or diverged, fault, refused (exit 1; the robots get no further motion, but for the way
    back to the best poses after diverged with control.return_to); 130 on Ctrl-C. After a
    plateau, control.return_to: mean (the sample yaml's) moves each robot to its mean pose
    over the plateau's window.

    `tcmap control --robots irb120.yaml` alone runs what the yaml names (camera:, scenario:).
    The object colour is chosen on the first frame and kept (or --color; --tolerance and
    --depth-range as in `tcmap ingest`); the options given here override the yaml's perception:.
    """
    from tcmap_cli.cli.map import is_quiet
    from tcmap_cli.control.config import example_config_text, load_config
    from tcmap_cli.control.law import StopReason
    from tcmap_cli.control.session import resolve_source, run_session, with_max_iterations
    from tcmap_cli.errors import ControlError, InputError
    from tcmap_cli.io.output import claim_folder

    quiet = is_quiet(ctx, {"quiet": quiet})

    if print_example_config:
        click.echo(example_config_text(), nl=False)
        return
    if robots_yaml is None:
        msg = "--robots irb120.yaml is required (see --print-example-config)"
        raise InputError(msg)
    config = with_max_iterations(load_config(robots_yaml), max_iterations)
    source = resolve_source(config, sim=sim, camera=camera, replay=replay)
    if stub and source.kind == "sim":
        msg = "--stub is for --camera/--replay: a simulation always starts its own stubs"
        raise InputError(msg)
    seg = _segment_options(config.perception, seg_kw)
    inputs = [robots_yaml, target, replay, config.target]
    progress = None if quiet else ProgressLine()
    with claim_folder(out_dir, overwrite=overwrite, inputs=inputs):
        try:
            result = run_session(
                config, source, out_dir, target=target, motion_time_scale=motion_time_scale,
                segment_options=seg, stubs=stub, progress=progress,
            )  # fmt: skip
        finally:
            if progress is not None:
                progress.close()
    # the checks' per-observation values stay in summary.json
    click.echo(json.dumps({**result.summary(per_frame=False), "out": str(out_dir)}, indent=2))
    if result.reason is StopReason.INTERRUPTED:
        click.echo("tcmap: interrupted; robots got no further motion, logs kept", err=True)
        click.get_current_context().exit(130)
    if result.reason in (StopReason.FAULT, StopReason.REFUSED, StopReason.DIVERGED):
        msg = f"control stopped ({result.reason.value}): {result.message or 'see ' + str(out_dir)}"
        raise ControlError(msg)


def _segment_options(from_yaml: Any, kw: dict[str, Any]) -> Any:
    """The yaml's ``perception:`` with the options given on the command line in its place."""
    import dataclasses

    ctx = click.get_current_context()
    given = {
        name: ctx.get_parameter_source(name) is not click.core.ParameterSource.DEFAULT
        for name in ("color", "tolerance", "depth_range")
    }
    cli = segment_options_from(dict(kw))
    changes: dict[str, Any] = {}
    if given["color"]:
        changes["color_lab"] = cli.color_lab
    if given["tolerance"]:
        changes["tolerance"] = cli.tolerance
    if given["depth_range"]:
        changes["depth_range"] = cli.depth_range
    return dataclasses.replace(from_yaml, **changes)
