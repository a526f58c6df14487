"""``tcmap info REC``: what a recording holds and which streams and colour tcmap would use.

Also home of the recording and segmentation options shared with ``tcmap ingest``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

__all__ = [
    "force_option",
    "info",
    "open_from_options",
    "recording_options",
    "seg_options",
    "segment_options_from",
]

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
            help="Object colour (default: chosen on the first frame; see `tcmap info`).",
        ),
        click.option(
            "--tolerance",
            type=float,
            default=30.0,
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


def force_option(fn: F) -> F:
    """``--force``: go on when the object mask looks like background."""
    return click.option(
        "--force",
        is_flag=True,
        help="Go on even if the object mask looks like background (table, floor, wall) or "
        "nothing object-like is visible.",
    )(fn)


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
    lines.extend(_format_segmentation(d["segmentation"]))
    return "\n".join(lines)


def _format_segmentation(seg: dict[str, Any]) -> list[str]:
    if "error" in seg:
        return [f"object colour: not available: {seg['error']}"]
    lines = []
    choice = seg["choice"]
    if "color_hex" in seg:
        lab = ",".join(f"{x:g}" for x in seg["color_lab"])
        lines.append(
            f"object colour: {seg['color_hex']} (L,a,b = {lab}; {seg['source']}), "
            f"ΔE <= {seg['tolerance']:g} (L* weight {seg['lightness_weight']:g}): "
            f"{seg['first_frame_mask_pixels']} pixels in frame 0"
        )
    else:
        lines.append("object colour: none chosen")
    if "warning" in seg:
        lines.append(f"WARNING: {seg['warning']}")
    cands = choice["candidates"]
    if cands:
        chosen = choice["chosen"] or {}
        key = ("color_hex", "tolerance", "lightness_weight")
        lines.append(
            f"candidates ({choice['dominant_planes']} dominant plane(s)):\n"
            "      hex       L*     a*     b*  share  borders  on-plane  solidity    score  note"
        )
        for c in cands:
            mark = "->" if chosen and all(c.get(k) == chosen.get(k) for k in key) else "  "
            note = "; ".join(c["background"]) or ("object-like" if c["score"] > 0 else "small")
            if c.get("tolerance") is not None:
                note += (
                    f" (fitted test: ΔE <= {c['tolerance']:g}, L* weight {c['lightness_weight']:g})"
                )
            if c.get("motion") is not None:
                note += f"; {100 * c['motion']:.0f} % of it changed in later frames"
            lab = c["color_lab"]
            lines.append(
                f"  {mark} {c['color_hex']}  {lab[0]:5.1f} {lab[1]:6.1f} {lab[2]:6.1f} "
                f"{100 * c['share']:5.1f}%  {c['borders']:7d}  {100 * c['on_plane']:7.0f}%  "
                f"{c['solidity']:8.2f}  {c['score']:7.0f}  {note}"
            )
    k = seg["intrinsics"]
    lines.append(
        f"camera: {k['width']}x{k['height']}, fx {k['fx']:g}, fy {k['fy']:g}, "
        f"cx {k['cx']:g}, cy {k['cy']:g}"
    )
    return lines


def _write_preview(recording: Any, seg: Any, path: Path) -> None:
    """Draw the first frame with the candidates outlined and the chosen mask filled."""
    from tcmap_cli.errors import InputError
    from tcmap_cli.perception.ingest import first_frame_choice
    from tcmap_cli.render.preview import draw_candidates, write_preview

    frame, choice, error = first_frame_choice(recording, seg)
    if frame is None:
        msg = f"{recording.path}: no preview: {error}"
        raise InputError(msg)
    masks, labels, chosen = [], [], None
    if choice is not None:
        for k, c in enumerate(choice.candidates):
            if c.mask is not None:
                masks.append(c.mask)
                labels.append(f"{k + 1} {c.color_hex} {100 * c.share:.0f}%")
        chosen = choice.chosen.mask if choice.chosen is not None else None
    try:
        write_preview(path, draw_candidates(frame.color, masks, labels, chosen))
    except OSError as err:
        msg = f"{path}: cannot write the preview: {err.strerror or err}"
        raise InputError(msg) from err


@click.command("info")
@click.argument("rec", type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the description as JSON.")
@click.option(
    "--preview",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Write the first frame as PNG with each colour candidate outlined and labelled and "
    "the chosen mask filled.",
)
@recording_options
@seg_options
def info(rec: Path, as_json: bool, preview: Path | None, **kw: Any) -> None:
    """Describe recording REC and the streams and object colour `tcmap ingest` would use.

    Lists topics, types, counts, rates, encodings and duration, then the chosen colour, depth
    and camera-info streams, and the object colour (automatic or --color) with the candidate
    table: hex, L*a*b*, share of the pixels with depth, image borders touched, fraction on a
    dominant plane, solidity, score, and why a candidate looks like background (a WARNING when
    the chosen or given colour does: ingest/map would stop).

    REC is an .mcap file (any profile), a ROS 1 .bag, a rosbag2 directory or a .db3 file.
    """
    from tcmap_cli.perception import describe_recording

    seg = segment_options_from(kw)
    with open_from_options(rec, kw) as recording:
        desc = describe_recording(recording, seg)
        if preview is not None:
            _write_preview(recording, seg, preview)
    click.echo(json.dumps(desc, indent=2) if as_json else _format_text(desc))
