"""``tcmap simulate``: synthetic RGB-D recordings with exact ground truth."""

from __future__ import annotations

import json
import re
from pathlib import Path

import click

from tcmap_cli.cli.options import output_option, overwrite_option

OUTPUT_FILES = ("recording.mcap", "groundtruth.npz", "target.ply")


def _resolution(ctx: click.Context, param: click.Parameter, value: str) -> tuple[int, int]:
    m = re.fullmatch(r"(\d+)[xX](\d+)", value.strip())
    if not m or not (16 <= int(m[1]) <= 4096 and 16 <= int(m[2]) <= 4096):
        msg = f"{value!r}: expected WIDTHxHEIGHT in pixels, e.g. 640x480 or 424x240"
        raise click.BadParameter(msg)
    return int(m[1]), int(m[2])


@click.command(
    "simulate",
    short_help="Simulate an ARAP-deformed object as a RealSense-like ROS 2 MCAP with ground truth.",
)
@click.argument("scenario", metavar="SCENARIO")
@output_option("Output folder for recording.mcap, groundtruth.npz and target.ply.",
               dest="output", required=True)  # fmt: skip
@click.option(
    "--frames",
    type=click.IntRange(min=2),
    default=None,
    help="Number of frames (default: the scenario's, 40).",
)
@click.option(
    "--resolution",
    default="640x480",
    show_default=True,
    callback=_resolution,
    help="Image size WIDTHxHEIGHT (D415-like intrinsics for that mode).",
)
@click.option(
    "--noise",
    type=click.FloatRange(min=0),
    default=1.0,
    show_default=True,
    help="Sensor noise scale: depth noise, dropouts, colour noise (0 = ideal).",
)
@click.option(
    "--color-noise",
    type=click.FloatRange(min=0),
    default=2.0,
    show_default=True,
    help="Colour noise std in 8-bit levels at --noise 1.",
)
@click.option(
    "--seed",
    type=int,
    default=0,
    show_default=True,
    help="Random seed; the output is identical for the same seed and options.",
)
@click.option(
    "--compression",
    type=click.Choice(["zstd", "lz4", "none"]),
    default="zstd",
    show_default=True,
    help="MCAP chunk compression.",
)
@overwrite_option
def simulate(
    scenario: str,
    output: Path,
    frames: int | None,
    resolution: tuple[int, int],
    noise: float,
    color_noise: float,
    seed: int,
    compression: str,
    overwrite: bool,
) -> None:
    """Simulate SCENARIO and write OUTPUT/{recording.mcap, groundtruth.npz, target.ply}.

    SCENARIO is a built-in name (sheet-bend, hat-lift, beam-stretch) or a scenario YAML file
    (shape, grippers with waypoints, camera, occluders). The object deforms by ARAP under rigid
    grippers; frame 0 is the rest shape and the last frame is the target (target.ply, camera
    frame, metres). Prints a JSON summary on stdout.
    """
    from tcmap_cli.io.output import claim_folder
    from tcmap_cli.sim import RenderOptions, d415_camera, load_scenario, write_simulation

    scen = load_scenario(scenario)
    scenario_file = Path(scenario) if Path(scenario).is_file() else None
    claim = claim_folder(output, overwrite=overwrite, inputs=[scenario_file], outputs=OUTPUT_FILES)
    with claim:
        summary = write_simulation(
            output,
            scen,
            d415_camera(*resolution),
            RenderOptions(noise=noise, color_noise=color_noise),
            seed=seed,
            frames=frames,
            compression=compression,
        )
    report = {
        "scenario": scen.name,
        "recording": str(summary.recording),
        "groundtruth": str(summary.groundtruth),
        "target": str(summary.target),
        "frames": summary.frames,
        "vertices": summary.n_vertices,
        "faces": summary.n_faces,
        "resolution": f"{summary.width}x{summary.height}",
        "mean_object_pixels": round(summary.mean_object_pixels, 1),
        "max_edge_strain": round(summary.max_edge_strain, 4),
        "final_mean_edge_strain": round(summary.final_mean_edge_strain, 4),
        "max_vertex_step_mm": round(1000 * summary.max_step_m, 2),
        "bytes": {
            p.name: p.stat().st_size
            for p in (summary.recording, summary.groundtruth, summary.target)
        },
    }
    click.echo(json.dumps(report, indent=2))
