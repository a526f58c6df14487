"""``tcmap control``: closed-loop shape control with ABB IRB120 robots (open_abb server)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click

from tcmap_cli.cli.info import seg_options, segment_options_from
from tcmap_cli.cli.options import output_option, overwrite_option

__all__ = ["control"]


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
    help="Replay a recording as the camera.",
)  # fmt: skip
@output_option(
    "Folder for trace.jsonl, iterations.jsonl, summary.json, error.png, actions.png "
    "(and sim.jsonl, ground truth, with --sim SCENARIO).",
    dest="out_dir", default=Path("control_run"), aliases=("--out",),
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
@seg_options
def control(
    robots_yaml: Path | None, target: Path | None, sim: str | None, camera: str | None,
    replay: Path | None, out_dir: Path, overwrite: bool, max_iterations: int | None,
    motion_time_scale: float, print_example_config: bool, **seg_kw: Any,
) -> None:  # fmt: skip
    """Deform the object into the target shape with the robots, closed loop.

    Each iteration one gripper moves by u = −α L̂⁺ e (paper eq. 25), grippers in turn, after B
    exploratory moves per gripper. Every target is checked (workspace box, step limits, tool
    distance) before it is sent. Prints a JSON summary on stdout; exits 1 if a fault, a
    refusal or divergence stopped the run (the robots get no further motion), 130 on Ctrl-C.

    `tcmap control --robots irb120.yaml` alone runs what the yaml names (camera:, scenario:).
    The object colour is chosen on the first frame and kept (or --color; --tolerance and
    --depth-range as in `tcmap ingest`); the options given here override the yaml's perception:.
    """
    from tcmap_cli.control.config import example_config_text, load_config
    from tcmap_cli.control.law import StopReason
    from tcmap_cli.control.session import resolve_source, run_session, with_max_iterations
    from tcmap_cli.errors import ControlError, InputError
    from tcmap_cli.io.output import claim_folder

    if print_example_config:
        click.echo(example_config_text(), nl=False)
        return
    if robots_yaml is None:
        msg = "--robots irb120.yaml is required (see --print-example-config)"
        raise InputError(msg)
    config = with_max_iterations(load_config(robots_yaml), max_iterations)
    source = resolve_source(config, sim=sim, camera=camera, replay=replay)
    seg = _segment_options(config.perception, seg_kw)
    inputs = [robots_yaml, target, replay, config.target]
    with claim_folder(out_dir, overwrite=overwrite, inputs=inputs):
        result = run_session(
            config, source, out_dir, target=target, motion_time_scale=motion_time_scale,
            segment_options=seg,
        )  # fmt: skip
    click.echo(json.dumps({**result.summary(), "out": str(out_dir)}, indent=2))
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
