"""``tcmap bench``: per-frame mapper timings by stage, and ZoomOut against pyFM."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import click

from tcmap_cli.cli.options import mapper_options, parse_int_list

if TYPE_CHECKING:
    from tcmap_cli.mapping.options import MapperOptions

__all__ = ["bench"]


def _format(result: dict) -> str:
    lines = [
        "Time-consistent mapper on a bending synthetic sheet (one core, one BLAS thread,",
        "medians, ms; accuracy in units of √area of the target; ARPACK = frames whose warm",
        "eigensolver fell back to ARPACK)",
        f"{'nodes':>6} {'basis':>7} {'track':>7} {'map':>7} {'TC step':>8} {'p95':>7} {'Hz':>6}"
        f" {'NTC':>7} {'1st frame':>9}  {'TC err':>6} {'drift':>6} {'jumps':>6}  {'NTC err':>7}"
        f" {'jumps':>6} {'ARPACK':>6}",
    ]
    two = [r for r in result["mapper"] if r.get("two_cores")]
    for r in result["mapper"]:
        t = r["tc_ms"]
        lines.append(
            f"{r['nodes']:>6} {t['basis']:>7.2f} {t['track']:>7.2f} {t['map']:>7.2f}"
            f" {t['total']:>8.2f} {r['tc_total_p95_ms']:>7.2f} {r['tc_hz']:>6.1f}"
            f" {r['ntc_ms']:>7.2f} {r['first_frame_ms']:>9.1f}  {r['tc_map_error_mean']:>6.3f}"
            f" {r['tc_drift_last']:>6.3f} {r['tc_jump_frac_max']:>6.3f}"
            f"  {r['ntc_map_error_mean']:>7.3f} {r['ntc_jump_frac_max']:>6.3f}"
            f" {r['eig_fallbacks']:>6d}"
        )
    if two:
        lines += [
            "",
            "Two cores, as tcmap map runs: each frame's eigenbasis solved ahead in a producer",
            "process (median ms between mapped frames; mapper = its step without the basis)",
            f"{'nodes':>6} {'interval':>9} {'Hz':>6} {'mapper':>7}  maps",
        ]
        for r in two:
            t = r["two_cores"]
            same = "same as one core" if t["identical"] else "DIFFER from one core"
            lines.append(
                f"{r['nodes']:>6} {t['interval_ms']:>9.2f} {t['hz']:>6.1f} {t['mapper_ms']:>7.2f}"
                f"  {same}"
            )
    if result["zoomout"]:
        lines += ["", "Plain ZoomOut k 10 → 50 from the same noisy initial map (ms, accuracy)"]
        lines.append(
            f"{'nodes':>6} {'tcmap':>8} {'pyFM':>8} {'speedup':>8}  {'exact tcmap':>11}"
            f" {'exact pyFM':>10} {'err tcmap':>9} {'err pyFM':>9}"
        )
        for z in result["zoomout"]:
            if z.get("pyfm") is None:
                lines.append(f"{z['nodes']:>6} {z['ours_ms']:>8.1f}   (pyFM not installed)")
                continue
            lines.append(
                f"{z['nodes']:>6} {z['ours_ms']:>8.1f} {z['pyfm_ms']:>8.1f} {z['speedup']:>7.1f}×"
                f"  {z['ours']['exact']:>11.3f} {z['pyfm']['exact']:>10.3f}"
                f" {z['ours']['mean_error']:>9.4f} {z['pyfm']['mean_error']:>9.4f}"
            )
    return "\n".join(lines)


@click.command(short_help="Benchmark the mapper stages and ZoomOut against pyFM.")
@click.option(
    "--nodes",
    default="500,1000,2000,5000",
    show_default=True,
    callback=parse_int_list,
    help="Mesh sizes (vertices) for the mapper benchmark, comma-separated.",
)
@click.option("--frames", default=20, show_default=True, type=click.IntRange(3, 1000))
@click.option(
    "--zoomout-nodes",
    default="500,5000",
    show_default=True,
    callback=parse_int_list,
    help="Mesh sizes for ZoomOut against pyFM ('' to skip).",
)
@click.option("--quick", is_flag=True, help="Small run: 500 nodes, 10 frames, ZoomOut at 500.")
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON.")
@mapper_options
@click.pass_context
def bench(
    ctx: click.Context,
    nodes: list[int],
    frames: int,
    zoomout_nodes: list[int],
    quick: bool,
    as_json: bool,
    mapper: MapperOptions,
) -> None:
    """Benchmark the mapper stage by stage, and ZoomOut against pyFM.

    Times the time-consistent mapper (basis, tracking, map) and the NTC baseline at several
    mesh sizes on a synthetic bending sheet with exact ground truth, and plain ZoomOut against
    pyFM's (when installed) on the same meshes. Single BLAS thread, medians over the frames
    after the first; accuracy is reported beside every timing.
    """
    from tcmap_cli.bench.run import run_benchmarks

    if quick:
        nodes, frames, zoomout_nodes = [500], 10, [500]
    quiet = ctx.find_root().params.get("quiet", False)

    def progress(msg: str) -> None:
        if not quiet:
            click.echo(f"tcmap bench: {msg} …", err=True)

    result = run_benchmarks(
        nodes, n_frames=frames, options=mapper, zoomout_nodes=zoomout_nodes, progress=progress
    )
    click.echo(json.dumps(result, indent=2) if as_json else _format(result))
