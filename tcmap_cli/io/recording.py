"""One interface over every recording container: :func:`open_recording` → :class:`Recording`.

A :class:`Recording` knows its topics and the chosen streams; :meth:`Recording.frames` streams
synchronised :class:`~tcmap_cli.io.frames.RgbdFrame` values, decoding one pair at a time, so
memory stays flat in the recording length.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Generator, Sequence
from pathlib import Path
from typing import Any

from tcmap_cli.errors import InputError, RecordingError
from tcmap_cli.io.decode import (
    decode_color,
    decode_depth,
    frame_id_of,
    image_encoding,
    intrinsics_from_msg,
    stamp_ns,
)
from tcmap_cli.io.frames import CameraIntrinsics, RgbdFrame
from tcmap_cli.io.pairing import PairingStats, StampPairer
from tcmap_cli.io.sources import McapSource, RosbagsSource, TopicInfo, open_source
from tcmap_cli.io.streams import ImageTopic, Streams, choose_streams, classify, msg_kind

__all__ = ["DEFAULT_PAIR_TOLERANCE", "Recording", "open_recording", "parse_intrinsics"]

log = logging.getLogger(__name__)

#: seconds; RealSense framesets share one stamp, unsynchronised 30 Hz streams differ < 17 ms
DEFAULT_PAIR_TOLERANCE = 0.02


def parse_intrinsics(text: str | Sequence[float]) -> tuple[float, float, float, float]:
    """Parse ``"fx,fy,cx,cy"`` (pixels) into four floats; raises InputError."""
    parts = text.split(",") if isinstance(text, str) else list(text)
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError as err:
        msg = f"--intrinsics {text!r}: expected four numbers fx,fy,cx,cy"
        raise InputError(msg) from err
    if len(vals) != 4 or vals[0] <= 0 or vals[1] <= 0:
        msg = f"--intrinsics {text!r}: expected fx,fy,cx,cy with fx, fy > 0"
        raise InputError(msg)
    return vals[0], vals[1], vals[2], vals[3]


def _first_messages(source: McapSource | RosbagsSource, topics: list[TopicInfo]) -> dict[str, Any]:
    """Return the first message of each topic, in one pass that stops when all are seen."""
    wanted = {t.topic for t in topics if t.count}
    first: dict[str, Any] = {}
    if not wanted:
        return first
    for topic, msg in source.messages(wanted):
        first.setdefault(topic, msg)
        if len(first) == len(wanted):
            break
    return first


class Recording:
    """An opened recording with its chosen streams. Use :func:`open_recording`.

    Attributes
    ----------
    path : Path.
    container : str, ``mcap``, ``bag``, ``rosbag2`` or ``db3``.
    streams : Streams, the chosen colour, depth and camera-info topics.
    topics : list of TopicInfo, every topic.
    images : list of ImageTopic, the image topics with their first message's encoding and role.
    """

    def __init__(
        self,
        source: McapSource | RosbagsSource,
        streams: Streams,
        images: list[ImageTopic],
        first: dict[str, Any],
        *,
        depth_scale: float | None,
        intrinsics: tuple[float, float, float, float] | None,
        pair_tolerance: float,
    ) -> None:
        self._source = source
        self.path = source.path
        self.container = source.container
        self.streams = streams
        self.topics = source.topics
        self.images = images
        self.depth_scale = depth_scale
        self.user_intrinsics = intrinsics
        self.pair_tolerance = pair_tolerance
        self._first_info = first.get(streams.info) if streams.info else None

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Release the file."""
        self._source.close()

    @property
    def log_span(self) -> tuple[int, int]:
        """Log times of the first and the last message, ns."""
        return self._source.start_ns, self._source.end_ns

    @property
    def n_color(self) -> int:
        """Number of colour messages (an upper bound on the number of frames)."""
        return next(t.count for t in self.topics if t.topic == self.streams.color)

    def describe(self) -> dict[str, Any]:
        """Topics, types, counts, rates, encodings, duration and the chosen streams (JSON-able)."""
        duration = max(0.0, (self._source.end_ns - self._source.start_ns) / 1e9)
        enc = {t.topic: t.encoding for t in self.images}
        topics = [
            {
                "topic": t.topic,
                "type": t.msgtype,
                "count": t.count,
                "rate_hz": round((t.count - 1) / duration, 3) if duration and t.count > 1 else None,
                "encoding": enc.get(t.topic),
                "serialization": t.encoding,
            }
            for t in self.topics
        ]
        return {
            "path": str(self.path),
            "container": self.container,
            "profile": self._source.profile,
            "truncated": bool(self._source.truncated),
            "start_s": self._source.start_ns / 1e9,
            "duration_s": round(duration, 6),
            "topics": topics,
            "streams": {
                "color": self.streams.color,
                "depth": self.streams.depth,
                "info": self.streams.info,
                "color_encoding": enc.get(self.streams.color),
                "depth_encoding": enc.get(self.streams.depth),
                "intrinsics": "--intrinsics" if self.user_intrinsics else self.streams.info,
                "depth_scale_m": self.depth_scale,
            },
        }

    def _intrinsics_for(self, info: CameraIntrinsics | None, w: int, h: int) -> CameraIntrinsics:
        if self.user_intrinsics is not None:
            return CameraIntrinsics(*self.user_intrinsics, width=w, height=h)
        if info is None:
            msg = f"{self.path}: no camera info before the first frame on {self.streams.info}"
            raise RecordingError(msg)
        if info.width == 0 or info.height == 0:
            return info.with_size(w, h)
        if (info.width, info.height) != (w, h):
            msg = (
                f"{self.path}: camera info {self.streams.info} is for {info.width}x{info.height} "
                f"but {self.streams.color} images are {w}x{h}"
            )
            raise RecordingError(msg)
        return info

    def reopened(self) -> Recording:
        """The same recording opened again, with the same streams and options (to be closed).

        A second reader of its own: reading it ahead does not disturb this one's iteration.
        """
        return open_recording(
            self.path,
            color_topic=self.streams.color,
            depth_topic=self.streams.depth,
            info_topic=self.streams.info,
            depth_scale=self.depth_scale,
            intrinsics=self.user_intrinsics,
            pair_tolerance=self.pair_tolerance,
        )

    def frames(
        self,
        stats: PairingStats | None = None,
        *,
        between: tuple[int, int] | None = None,
    ) -> Generator[RgbdFrame, None, None]:
        """Stream the synchronised frames.

        Parameters
        ----------
        stats : PairingStats, optional; filled with message, pair and drop counts as frames are
            read (the caller owns it).
        between : (start, end) log time, ns (end exclusive), optional: only the messages
            logged then (an indexed MCAP seeks there; frame indices then count from 0 at
            ``start``).

        Yields
        ------
        RgbdFrame, one per colour/depth pair within the stamp tolerance, in stamp order.

        Raises
        ------
        RecordingError
            Undecodable image (unknown encoding, short buffer, bad compressed data), depth not
            aligned to colour, or missing camera info.
        """
        stats = stats if stats is not None else PairingStats()
        s = self.streams
        where_c, where_d = f"{self.path}: {s.color}", f"{self.path}: {s.depth}"
        info: CameraIntrinsics | None = None
        if self._first_info is not None:
            info = intrinsics_from_msg(self._first_info, f"{self.path}: {s.info}")
        pairer = StampPairer(int(self.pair_tolerance * 1e9), stats)
        topics = [s.color, s.depth] + ([s.info] if s.info and self.user_intrinsics is None else [])
        index = 0

        def build(pair: tuple[int, Any, int, Any]) -> RgbdFrame:
            c_stamp, c_msg, _d_stamp, d_msg = pair
            color = decode_color(c_msg, where_c)
            depth = decode_depth(d_msg, where_d, self.depth_scale)
            h, w = color.shape[:2]
            if depth.shape != (h, w):
                msg = (
                    f"{self.path}: depth {s.depth} is {depth.shape[1]}x{depth.shape[0]} but colour "
                    f"{s.color} is {w}x{h}; use a depth stream aligned to colour"
                )
                raise RecordingError(msg)
            return RgbdFrame(index, c_stamp / 1e9, color, depth, self._intrinsics_for(info, w, h),
                             frame_id_of(c_msg))  # fmt: skip

        for topic, msg in self._source.messages(topics, between):
            if topic == s.info:
                stats.info += 1
                info = intrinsics_from_msg(msg, f"{self.path}: {s.info}")
                continue
            add = pairer.add_color if topic == s.color else pairer.add_depth
            for pair in add(stamp_ns(msg), msg):
                yield build(pair)
                index += 1
        for pair in pairer.finish():
            yield build(pair)
            index += 1
        if stats.dropped_color or stats.dropped_depth:
            log.info(
                "%s: %d pairs; dropped %d colour and %d depth messages without a partner within "
                "%.3f s", self.path, stats.pairs, stats.dropped_color, stats.dropped_depth,
                self.pair_tolerance,
            )  # fmt: skip


def open_recording(
    path: str | os.PathLike[str],
    *,
    color_topic: str | None = None,
    depth_topic: str | None = None,
    info_topic: str | None = None,
    depth_scale: float | None = None,
    intrinsics: str | Sequence[float] | None = None,
    pair_tolerance: float = DEFAULT_PAIR_TOLERANCE,
) -> Recording:
    """Open an RGB-D recording of any supported container and choose its streams.

    Parameters
    ----------
    path : an ``.mcap`` file (any profile), a ROS 1 ``.bag``, a rosbag2 directory or a ``.db3``.
    color_topic, depth_topic, info_topic : str, optional overrides of the automatic choice.
    depth_scale : float, metres per unit of 16-bit depth (default 0.001, millimetres).
    intrinsics : ``"fx,fy,cx,cy"`` or four numbers (pixels), replacing the camera info.
    pair_tolerance : float, seconds; the largest colour/depth header-stamp difference paired.

    Returns
    -------
    Recording, to be closed (it is a context manager).

    Raises
    ------
    RecordingError
        Unreadable or unrecognised file, no messages, missing or ambiguous streams.
    InputError
        Bad ``intrinsics``, ``depth_scale`` or ``pair_tolerance``.
    """
    path = Path(path)
    intr = parse_intrinsics(intrinsics) if intrinsics is not None else None
    if depth_scale is not None and not depth_scale > 0:
        msg = f"--depth-scale {depth_scale}: must be > 0 (metres per depth unit)"
        raise InputError(msg)
    if not pair_tolerance >= 0:
        msg = f"pair tolerance {pair_tolerance}: must be >= 0 s"
        raise InputError(msg)
    source = open_source(path)
    try:
        if not any(t.count for t in source.topics):
            what = "no messages" + (" (header-only or truncated MCAP)" if source.truncated else "")
            msg = f"{path}: {what}"
            raise RecordingError(msg)
        image_infos = [t for t in source.topics if msg_kind(t.msgtype) in ("raw", "compressed")]
        info_infos = [t for t in source.topics if msg_kind(t.msgtype) == "info"]
        if not image_infos:
            listing = ", ".join(f"{t.topic} ({t.msgtype})" for t in source.topics)
            msg = f"{path}: no image topics (topics: {listing})"
            raise RecordingError(msg)
        first = _first_messages(source, image_infos + info_infos)
        images = [classify(t, image_encoding(first[t.topic]) if t.topic in first else "")
                  for t in image_infos]  # fmt: skip
        streams = choose_streams(
            str(path), images, info_infos, color_topic=color_topic, depth_topic=depth_topic,
            info_topic=info_topic, need_info=intr is None,
        )  # fmt: skip
        return Recording(source, streams, images, first, depth_scale=depth_scale,
                         intrinsics=intr, pair_tolerance=pair_tolerance)  # fmt: skip
    except BaseException:
        source.close()
        raise
