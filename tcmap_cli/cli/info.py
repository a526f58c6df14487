"""``tcmap info REC``: what a recording holds and which streams and colour tcmap would use.

Also home of the recording and segmentation options shared with ``tcmap ingest``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

__all__ = ["info", "open_from_options", "recording_options", "seg_options", "segment_options_from"]

F = Callable[..., Any]


def recording_options(fn: F) -> F:
    """Stream-choice and decoding options (``--color-topic`` … ``--pair-tolerance``)."""
    opts = [
        click.option("--color-topic", metavar="TOPIC", help="Colour image topic (default: auto)."),
        click.option(
            "--depth-topic",
            metavar="TOPIC",
            help="Depth image topic (default: auto, preferring aligned_depth_to_color).",
        ),
        click.option("--info-topic", metavar="TOPIC", help="CameraInfo topic (default: auto)."),
        click.option(
            "--intrinsics",
            metavar="FX,FY,CX,CY",
            help="Pinhole intrinsics in pixels, instead of the camera info.",
        ),
        click.option(
            "--depth-scale",
            type=float,
            metavar="M",
            help="Metres per 16-bit depth unit [default: 0.001, mm].",
        ),
        click.option(
            "--pair-tolerance",
            type=float,
            default=0.02,
            show_default=True,
            metavar="S",
            help="Largest colour/depth stamp difference paired.",
        ),
    ]
    for opt in reversed(opts):
        fn = opt(fn)
    return fn


def seg_options(fn: F) -> F:
    """Segmentation options (``--color``, ``--tolerance``, ``--depth-range``)."""
    opts = [
        click.option(
            "--color",
            "color",
            metavar="'#RRGGBB'|L,a,b",
            help="Object colour (default: the dominant saturated colour of the first frame).",
        ),
        click.option(
            "--tolerance",
            type=float,
            default=25.0,
            show_default=True,
            metavar="DE",
            help="Largest CIELAB distance ΔE from the object colour.",
        ),
        click.option(
            "--depth-range",
            metavar="NEAR,FAR",
            help="Keep object pixels with depth in this range (m).",
        ),
    ]
    for opt in reversed(opts):
        fn = opt(fn)
    return fn


def open_from_options(rec: Path, kw: dict[str, Any]) -> Any:
    """Open the recording with the options of :func:`recording_options`."""
    from tcmap_cli.io import open_recording

    return open_recording(
        rec,
        color_topic=kw.pop("color_topic"),
        depth_topic=kw.pop("depth_topic"),
        info_topic=kw.pop("info_topic"),
        intrinsics=kw.pop("intrinsics"),
        depth_scale=kw.pop("depth_scale"),
        pair_tolerance=kw.pop("pair_tolerance"),
    )


def segment_options_from(kw: dict[str, Any]) -> Any:
    """Build SegmentOptions from the options of :func:`seg_options`."""
    from tcmap_cli.errors import InputError
    from tcmap_cli.perception import SegmentOptions, parse_color

    color, rng = kw.pop("color"), kw.pop("depth_range")
    depth_range = None
    if rng is not None:
        try:
            near, far = (float(x) for x in rng.split(","))
        except ValueError as err:
            msg = f"--depth-range {rng!r}: expected NEAR,FAR in metres"
            raise InputError(msg) from err
        depth_range = (near, far)
    return SegmentOptions(
        color_lab=parse_color(color) if color is not None else None,
        tolerance=kw.pop("tolerance"),
        depth_range=depth_range,
    )


def _format_text(d: dict[str, Any]) -> str:
    lines = [
        f"{d['path']}: {d['container']}"
        + (f" (profile {d['profile']!r})" if d["profile"] else "")
        + f", {d['duration_s']:.3f} s, {len(d['topics'])} topics"
        + (", TRUNCATED" if d["truncated"] else "")
    ]
    w = max(len(t["topic"]) for t in d["topics"])
    wt = max(len(t["type"]) for t in d["topics"])
    lines.append(f"  {'topic':<{w}}  {'type':<{wt}}  {'count':>6}  {'rate_hz':>8}  encoding")
    for t in d["topics"]:
        rate = f"{t['rate_hz']:.2f}" if t["rate_hz"] is not None else "-"
        lines.append(
            f"  {t['topic']:<{w}}  {t['type']:<{wt}}  {t['count']:>6}  {rate:>8}  "
            f"{t['encoding'] or ''}"
        )
    s = d["streams"]
    lines.append(f"colour:     {s['color']} ({s['color_encoding']})")
    lines.append(f"depth:      {s['depth']} ({s['depth_encoding']})")
    lines.append(f"intrinsics: {s['intrinsics']}")
    seg = d["segmentation"]
    if "error" in seg:
        lines.append(f"object colour: not available: {seg['error']}")
    else:
        k = seg["intrinsics"]
        lab = ",".join(f"{x:g}" for x in seg["color_lab"])
        lines.append(
            f"object colour: {seg['color_hex']} (L,a,b = {lab}; {seg['source']}), "
            f"ΔE <= {seg['tolerance']:g}: {seg['first_frame_mask_pixels']} pixels in frame 0"
        )
        lines.append(
            f"camera: {k['width']}x{k['height']}, fx {k['fx']:g}, fy {k['fy']:g}, "
            f"cx {k['cx']:g}, cy {k['cy']:g}"
        )
    return "\n".join(lines)


@click.command("info")
@click.argument("rec", type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the description as JSON.")
@recording_options
@seg_options
def info(rec: Path, as_json: bool, **kw: Any) -> None:
    """Describe recording REC and the streams and object colour `tcmap ingest` would use.

    Lists topics, types, counts, rates, encodings and duration, then the chosen colour, depth
    and camera-info streams and the object colour (automatic or --color).

    REC is an .mcap file (any profile), a ROS 1 .bag, a rosbag2 directory or a .db3 file.
    """
    from tcmap_cli.perception import describe_recording

    seg = segment_options_from(kw)
    with open_from_options(rec, kw) as recording:
        desc = describe_recording(recording, seg)
    click.echo(json.dumps(desc, indent=2) if as_json else _format_text(desc))
