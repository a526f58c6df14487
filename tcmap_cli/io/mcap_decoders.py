"""MCAP decoder factories that the ``mcap`` support packages do not ship.

- JSON (``message_encoding == "json"``, e.g. Foxglove's JSON schemas): parsed with the standard
  library into attribute namespaces, so :mod:`tcmap_cli.io.decode` reads them like the others.
- ROS 2 CDR with ``ros2idl`` schemas, which ``mcap_ros2`` cannot parse: rosbags parses IDL and
  deserialises CDR, so we delegate to it.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

from mcap.decoder import DecoderFactory
from mcap.records import Schema

__all__ = ["JsonDecoderFactory", "Ros2IdlDecoderFactory", "all_decoder_factories"]


def _namespace(obj: Any) -> Any:
    if isinstance(obj, dict):
        return SimpleNamespace(**{k: _namespace(v) for k, v in obj.items()})
    if isinstance(obj, list):
        return [_namespace(v) for v in obj]
    return obj


class JsonDecoderFactory(DecoderFactory):
    """Decode ``json`` messages into nested :class:`types.SimpleNamespace` objects."""

    def decoder_for(
        self, message_encoding: str, schema: Schema | None
    ) -> Callable[[bytes], Any] | None:
        """Return a JSON decoder for ``json`` channels, else None."""
        if message_encoding != "json":
            return None

        def decode(data: bytes) -> Any:
            return _namespace(json.loads(data))

        return decode


class Ros2IdlDecoderFactory(DecoderFactory):
    """Decode CDR messages whose schema is ``ros2idl`` through rosbags' IDL parser."""

    def __init__(self) -> None:
        self._decoders: dict[int, Callable[[bytes], Any]] = {}

    def decoder_for(
        self, message_encoding: str, schema: Schema | None
    ) -> Callable[[bytes], Any] | None:
        """Return a rosbags-based decoder for ``cdr`` + ``ros2idl`` channels, else None."""
        if message_encoding != "cdr" or schema is None or schema.encoding != "ros2idl":
            return None
        if schema.id not in self._decoders:
            from rosbags.typesys import Stores, get_types_from_idl, get_typestore

            store = get_typestore(Stores.EMPTY)
            text = schema.data.decode()
            # MCAP ros2idl: definitions separated by a line of 80 '=' and an "IDL: pkg/msg/T"
            # line; rosbags' parser takes neither those nor '#include' lines (all types are here).
            for part in text.split("=" * 80):
                lines = [ln for ln in part.splitlines()
                         if not ln.startswith(("IDL:", "#include"))]  # fmt: skip
                if any(ln.strip() for ln in lines):
                    store.register(get_types_from_idl("\n".join(lines)))
            name = schema.name

            def decode(data: bytes, _store: Any = store, _name: str = name) -> Any:
                return _store.deserialize_cdr(data, _name)

            self._decoders[schema.id] = decode
        return self._decoders[schema.id]


def all_decoder_factories() -> list[DecoderFactory]:
    """Factories for every MCAP profile tcmap reads: ROS 2, ROS 1, protobuf, JSON, ros2idl."""
    from mcap_protobuf.decoder import DecoderFactory as ProtobufFactory
    from mcap_ros1.decoder import DecoderFactory as Ros1Factory
    from mcap_ros2.decoder import DecoderFactory as Ros2Factory

    return [Ros2IdlDecoderFactory(), Ros2Factory(), Ros1Factory(), ProtobufFactory(),
            JsonDecoderFactory()]  # fmt: skip
