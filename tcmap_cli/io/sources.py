"""Message sources: one backend per container, all behind :class:`MessageSource`.

- MCAP files of any profile: the ``mcap`` reader with decoder factories (fastest, reads every
  profile; rosbags reads only ``ros2``-profile MCAP). A file without a readable summary (truncated,
  or never finished) is read sequentially with ``NonSeekingReader``, which recovers every message
  before the cut; a warning says so.
- ROS 1 ``.bag``, rosbag2 directories (sqlite3 or mcap storage) and bare ``.db3`` files: rosbags'
  ``AnyReader``, with a default ROS 2 typestore for bags that carry no message definitions.

Sources stream: they hold no more than one chunk / message at a time.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Collection, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, Protocol

from tcmap_cli.errors import RecordingError

__all__ = ["MessageSource", "TopicInfo", "detect_container", "open_source"]

log = logging.getLogger(__name__)

MCAP_MAGIC = b"\x89MCAP0\r\n"
BAG_MAGIC = b"#ROSBAG V2.0"
SQLITE_MAGIC = b"SQLite format 3\x00"


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a recording.

    Attributes
    ----------
    topic : str.
    msgtype : str, as the container names it (``sensor_msgs/msg/Image``, ``foxglove.RawImage``).
    count : int, number of messages.
    encoding : str, message serialisation (``cdr``, ``ros1``, ``protobuf``, ``json``).
    """

    topic: str
    msgtype: str
    count: int
    encoding: str


class MessageSource(Protocol):
    """A container opened for reading."""

    path: Path
    container: str
    topics: list[TopicInfo]
    start_ns: int
    end_ns: int

    def messages(
        self, topics: Collection[str], between: tuple[int, int] | None = None
    ) -> Iterator[tuple[str, Any]]:
        """Yield ``(topic, decoded message)`` for the given topics, in log-time order.

        ``between``: (start, end) log time, ns, end exclusive; None: the whole recording.
        """
        ...

    def close(self) -> None:
        """Release the file."""
        ...


def detect_container(path: Path) -> str:
    """Name the container of ``path``: ``mcap``, ``bag``, ``rosbag2`` or ``db3``.

    Raises
    ------
    RecordingError
        Missing path, empty file, or content that is none of the supported containers.
    """
    if not path.exists():
        msg = f"{path}: no such file or directory"
        raise RecordingError(msg)
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "rosbag2"
        msg = f"{path}: directory is not a rosbag2 recording (no metadata.yaml)"
        raise RecordingError(msg)
    try:
        with path.open("rb") as f:
            head = f.read(16)
    except OSError as err:
        msg = f"{path}: cannot read: {err.strerror or err}"
        raise RecordingError(msg) from err
    if not head:
        msg = f"{path}: empty file"
        raise RecordingError(msg)
    suffix = path.suffix.lower()
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if head.startswith(BAG_MAGIC[:9]):
        if not head.startswith(BAG_MAGIC):
            msg = f"{path}: ROS bag version {head[:13]!r} is not supported (only V2.0)"
            raise RecordingError(msg)
        if suffix != ".bag":
            msg = f"{path}: is a ROS 1 bag; rename it to end in .bag"
            raise RecordingError(msg)
        return "bag"
    if head.startswith(SQLITE_MAGIC):
        if suffix != ".db3":
            msg = f"{path}: is an SQLite file; rosbag2 storage files must end in .db3"
            raise RecordingError(msg)
        return "db3"
    expected = {
        ".bag": "not a ROS 1 bag (no '#ROSBAG V2.0' header)",
        ".mcap": "not an MCAP file (bad magic bytes)",
        ".db3": "not an SQLite rosbag2 file",
    }.get(suffix, "unrecognised format (expected MCAP, ROS 1 .bag, rosbag2 directory or .db3)")
    msg = f"{path}: {expected}"
    raise RecordingError(msg)


# --- MCAP --------------------------------------------------------------------------------------

_MCAP_ERRORS: tuple[type[Exception], ...] = (struct.error, ValueError, EOFError, OSError)


def _mcap_errors() -> tuple[type[Exception], ...]:
    from mcap.exceptions import McapError

    errors: tuple[type[Exception], ...] = (McapError, *_MCAP_ERRORS)
    try:  # a damaged zstd chunk (mcap's default compression)
        from zstandard import ZstdError
    except ImportError:  # pragma: no cover - mcap depends on it
        return errors
    return (*errors, ZstdError)


class McapSource:
    """An MCAP file read with the ``mcap`` package and every decoder factory."""

    container = "mcap"

    def __init__(self, path: Path) -> None:
        from mcap.reader import SeekingReader

        from tcmap_cli.io.mcap_decoders import all_decoder_factories

        self.path = path
        self._factories = all_decoder_factories()
        self._file: BinaryIO = path.open("rb")
        self.truncated = False
        self.profile = ""
        summary = None
        try:
            reader = SeekingReader(self._file, decoder_factories=self._factories)
            self.profile = reader.get_header().profile
            summary = reader.get_summary()
        except _mcap_errors() as err:
            # Said once messages are read (how many before the cut); an empty file gets an error.
            log.info(
                "%s: no MCAP summary at the end (truncated or unfinished recording); reading it "
                "sequentially, up to the cut", path,
            )  # fmt: skip
            log.debug("%s: summary error: %r", path, err)
            self.truncated = True
        if summary is not None and summary.statistics is not None:
            self._indexed = True
            stats = summary.statistics
            self.start_ns, self.end_ns = stats.message_start_time, stats.message_end_time
            self.topics = [
                TopicInfo(
                    ch.topic,
                    summary.schemas[ch.schema_id].name if ch.schema_id in summary.schemas else "",
                    int(stats.channel_message_counts.get(cid, 0)),
                    ch.message_encoding,
                )
                for cid, ch in sorted(summary.channels.items())
            ]
        else:
            self._indexed = False
            self._scan()

    def _sequential(self) -> Any:
        from mcap.reader import NonSeekingReader

        self._file.seek(0)
        return NonSeekingReader(self._file, decoder_factories=self._factories)

    def _scan(self) -> None:
        """Count messages per channel by reading the file once (no index / truncated)."""
        from mcap.exceptions import EndOfFile

        counts: dict[int, int] = {}
        chans: dict[int, Any] = {}
        schemas: dict[int, str] = {}
        start, end = None, None
        try:
            self.profile = self._sequential().get_header().profile
            reader = self._sequential()  # a non-seeking reader answers one query only
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                counts[channel.id] = counts.get(channel.id, 0) + 1
                chans[channel.id] = channel
                schemas[channel.id] = schema.name if schema is not None else ""
                t = message.log_time
                start = t if start is None else min(start, t)
                end = t if end is None else max(end, t)
        except EndOfFile:
            self.truncated = True
        except _mcap_errors() as err:
            msg = f"{self.path}: corrupt MCAP: {err or type(err).__name__}"
            raise RecordingError(msg) from err
        self.start_ns, self.end_ns = start or 0, end or 0
        self.topics = [
            TopicInfo(chans[c].topic, schemas[c], counts[c], chans[c].message_encoding)
            for c in sorted(chans)
        ]

    def messages(
        self, topics: Collection[str], between: tuple[int, int] | None = None
    ) -> Iterator[tuple[str, Any]]:
        """Yield ``(topic, decoded message)``; a truncated file stops at the cut with a warning.

        ``between``: (start, end) log time, ns, end exclusive; an indexed file seeks there.
        """
        from mcap.exceptions import DecoderNotFoundError, EndOfFile

        wanted = set(topics)
        window = {} if between is None else {"starting_at": between[0], "ending_before": between[1]}
        n = 0
        try:
            if self._indexed:
                from mcap.reader import SeekingReader

                self._file.seek(0)
                reader: Any = SeekingReader(self._file, decoder_factories=self._factories)
                it = reader.iter_decoded_messages(
                    topics=list(wanted), log_time_order=True, **window
                )
            else:
                reader = self._sequential()
                it = reader.iter_decoded_messages(
                    topics=list(wanted), log_time_order=False, **window
                )
            for _schema, channel, _message, decoded in it:
                n += 1
                yield channel.topic, decoded
        except EndOfFile:
            if n:
                log.warning("%s: truncated: read %d messages before the cut", self.path, n)
        except DecoderNotFoundError as err:
            msg = f"{self.path}: cannot decode messages: {err}"
            raise RecordingError(msg) from err
        except _mcap_errors() as err:
            msg = f"{self.path}: corrupt MCAP after {n} messages: {err or type(err).__name__}"
            raise RecordingError(msg) from err

    def close(self) -> None:
        """Close the file."""
        self._file.close()


# --- rosbags -----------------------------------------------------------------------------------


class RosbagsSource:
    """A ROS 1 bag, rosbag2 directory or .db3 file read with rosbags' AnyReader."""

    def __init__(self, path: Path, container: str) -> None:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        self.path = path
        self.container = container
        self.truncated = False
        self.profile = ""
        try:
            self._reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
            self._reader.open()
        except Exception as err:  # rosbags raises several unrelated error classes here
            msg = f"{path}: cannot open {container}: {err}"
            raise RecordingError(msg) from err
        self.start_ns = int(self._reader.start_time) if self._reader.connections else 0
        self.end_ns = int(self._reader.end_time) if self._reader.connections else 0
        by_topic: dict[str, TopicInfo] = {}
        for c in self._reader.connections:
            old = by_topic.get(c.topic)
            count = int(c.msgcount) + (old.count if old else 0)
            enc = "ros1" if container == "bag" else "cdr"
            by_topic[c.topic] = TopicInfo(c.topic, c.msgtype, count, enc)
        self.topics = list(by_topic.values())

    def messages(
        self, topics: Collection[str], between: tuple[int, int] | None = None
    ) -> Iterator[tuple[str, Any]]:
        """Yield ``(topic, decoded message)`` in time order (``between``: as the protocol's)."""
        wanted = set(topics)
        start, stop = between if between is not None else (None, None)
        conns = [c for c in self._reader.connections if c.topic in wanted]
        if not conns:
            return
        n = 0
        try:
            for conn, _t, raw in self._reader.messages(connections=conns, start=start, stop=stop):
                msg_obj = self._reader.deserialize(raw, conn.msgtype)
                n += 1
                yield conn.topic, msg_obj
        except Exception as err:  # rosbags' reader/deserialiser errors have no common base
            msg = f"{self.path}: cannot read message {n + 1}: {err}"
            raise RecordingError(msg) from err

    def close(self) -> None:
        """Close the reader."""
        self._reader.close()


def open_source(path: Path) -> McapSource | RosbagsSource:
    """Open a recording with the backend its content calls for (see :func:`detect_container`)."""
    container = detect_container(path)
    if container == "mcap":
        try:
            return McapSource(path)
        except RecordingError:
            raise
        except Exception as err:  # anything else the mcap reader raises on a bad file
            msg = f"{path}: cannot read MCAP: {err or type(err).__name__}"
            raise RecordingError(msg) from err
    return RosbagsSource(path, container)
