"""Configuration files (robots yaml, scenario yaml): one strict reader for all of them.

:func:`load_yaml` reads a file as UTF-8 YAML, with errors that give the file, the line and the
column. :class:`ConfigNode` then reads one mapping of it: it knows its file and key path (for
messages such as ``irb120.yaml: robots[1].speed.tcp_mm_s: must be > 0, got -1``) and which keys
were asked for, and :meth:`ConfigNode.done` refuses every other key, so a typo (``radus``) is an
error that suggests the right name instead of a silent fall-back to the default. Every parser
of a tcmap configuration reads every mapping through a node and calls ``done()`` on it: unknown
keys are refused at every level, by the same code.

Hand-written rather than a schema library: the messages must name the file and the key path
in tcmap's one-line format, and the two schemas are small.
"""

from __future__ import annotations

import difflib
import math
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import ConfigError, TcmapError

__all__ = ["ConfigNode", "load_yaml", "read_text_utf8"]


def read_text_utf8(path: str | os.PathLike[str], what: str) -> str:
    """The text of ``path``, strict UTF-8 (``what`` names the file's role in messages).

    Raises
    ------
    ConfigError
        Unreadable, or not UTF-8 text (with the offset of the first bad byte).
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        msg = f"{path}: cannot read {what}: {err.strerror or err}"
        raise ConfigError(msg) from err
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        msg = (
            f"{path}: {what} is not UTF-8 text (byte 0x{data[err.start]:02x} at offset {err.start})"
        )
        raise ConfigError(msg) from None


def load_yaml(path: str | os.PathLike[str], what: str) -> dict[str, Any]:
    """Read ``path`` as a UTF-8 YAML document whose top level is a mapping.

    Raises
    ------
    ConfigError
        Unreadable, not UTF-8, a YAML syntax error (with line and column), or a top level that
        is not a mapping.
    """
    import yaml

    path = Path(path)
    text = read_text_utf8(path, what)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        msg = f"{path}: {what} is not valid YAML: {where}{problem}"
        raise ConfigError(msg) from None
    except RecursionError:  # deeply nested flow collections
        msg = f"{path}: {what} is nested too deeply"
        raise ConfigError(msg) from None
    if not isinstance(data, dict):
        kind = "empty" if data is None else f"a {type(data).__name__}"
        msg = f"{path}: {what} must be a mapping at the top level, got {kind}"
        raise ConfigError(msg)
    return data


class ConfigNode:
    """One mapping of a config being read: its file, its key path, and the keys asked for.

    Parameters
    ----------
    file : the file it comes from (named in messages), or None for a mapping given in code.
    key : the key path of this mapping (``""`` at the top level, ``robots[1].speed`` …).
    data : the mapping.
    error : the exception class raised (a :class:`~tcmap_cli.errors.TcmapError`).
    """

    def __init__(
        self, file: Path | None, key: str, data: Any, error: type[TcmapError] = ConfigError
    ) -> None:
        self.file, self.key, self.data, self.error = file, key, data, error
        if not isinstance(data, dict):
            raise self._error(f"{key or 'top level'}: must be a mapping, got {_show(data)}")
        self.used: set[str] = set()

    def _error(self, text: str) -> TcmapError:
        return self.error(f"{self.file}: {text}" if self.file is not None else text)

    def err(self, name: str, why: str) -> TcmapError:
        """Return the error for key ``name`` (file and key path in the message)."""
        return self._error(f"{self._k(name)}: {why}")

    def fail(self, why: str) -> TcmapError:
        """Return an error about this mapping as a whole."""
        return self._error(f"{self.key}: {why}" if self.key else why)

    def _k(self, name: str) -> str:
        return f"{self.key}.{name}" if self.key else name

    def has(self, name: str) -> bool:
        """Whether key ``name`` is present and not null (marks it as known)."""
        self.used.add(name)
        return name in self.data and self.data[name] is not None

    def get(self, name: str, default: Any = ...) -> Any:
        """The raw value of ``name`` (``default`` if absent or null; required if no default)."""
        self.used.add(name)
        if name not in self.data or self.data[name] is None:
            if default is ...:
                raise self.err(name, "is required")
            return default
        return self.data[name]

    def child(self, name: str, default: Any = ...) -> ConfigNode:
        """The mapping under ``name``, as a node."""
        return ConfigNode(self.file, self._k(name), self.get(name, default), self.error)

    def children(
        self, name: str, default: Any = ..., *, nonempty: bool = False
    ) -> list[ConfigNode]:
        """The list of mappings under ``name``, one node each (``name[i]`` in messages)."""
        raw = self.get(name, default)
        if not isinstance(raw, list) or (nonempty and not raw):
            raise self.err(name, f"must be a {'non-empty ' if nonempty else ''}list")
        return [
            ConfigNode(self.file, f"{self._k(name)}[{i}]", r, self.error) for i, r in enumerate(raw)
        ]

    def num(
        self,
        name: str,
        default: Any = ...,
        *,
        gt: float | None = None,
        ge: float | None = None,
        le: float | None = None,
    ) -> float:
        """A finite number, optionally bounded (``gt`` / ``ge`` / ``le``)."""
        v = self.get(name, default)
        if isinstance(v, bool) or not isinstance(v, int | float) or not _finite(v):
            raise self.err(name, f"must be a finite number, got {_show(v)}")
        if gt is not None and not v > gt:
            raise self.err(name, f"must be > {gt:g}, got {v!r}")
        if ge is not None and not v >= ge:
            raise self.err(name, f"must be >= {ge:g}, got {v!r}")
        if le is not None and not v <= le:
            raise self.err(name, f"must be <= {le:g}, got {v!r}")
        return float(v)

    def integer(
        self, name: str, default: Any = ..., *, ge: int | None = None, le: int | None = None
    ) -> int:
        """An integer, optionally ``>= ge`` and ``<= le``."""
        v = self.get(name, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.err(name, f"must be an integer, got {_show(v)}")
        if ge is not None and v < ge:
            raise self.err(name, f"must be >= {ge}, got {v!r}")
        if le is not None and v > le:
            raise self.err(name, f"must be <= {le}, got {v!r}")
        return int(v)

    def string(self, name: str, default: Any = ...) -> str:
        """A non-empty string."""
        v = self.get(name, default)
        if not isinstance(v, str) or not v.strip():
            raise self.err(name, f"must be a non-empty string, got {_show(v)}")
        return v

    def vec(self, name: str, n: int, default: Any = ...) -> NDArray[np.float64]:
        """A list of ``n`` finite numbers, as a (n,) float64 array."""
        v = self.get(name, default)
        ok = isinstance(v, list | tuple) and len(v) == n
        ok = ok and all(not isinstance(x, bool) and isinstance(x, int | float) for x in v)
        if not ok or not all(_finite(x) for x in v):
            raise self.err(name, f"must be a list of {n} finite numbers, got {_show(v)}")
        return np.asarray(v, dtype=np.float64)

    def choice(self, name: str, options: list[str], default: Any = ...) -> str:
        """One of ``options``."""
        v = self.get(name, default)
        if not isinstance(v, str) or v not in options:
            raise self.err(name, f"must be one of {', '.join(options)}, got {_show(v)}")
        return v

    def __iter__(self) -> Iterator[str]:
        return iter(self.data)

    def done(self) -> None:
        """Refuse keys that were never asked for (typos must not fall back to defaults)."""
        extra = sorted((k for k in self.data if k not in self.used), key=str)
        if not extra:
            return
        hints = []
        for k in extra:
            close = difflib.get_close_matches(str(k), sorted(self.used), n=1, cutoff=0.6)
            name = k if isinstance(k, str) and k.isprintable() and k.strip() == k and k else repr(k)
            hints.append(f"{name} (did you mean {close[0]}?)" if close else name)
        known = f"; known: {', '.join(sorted(self.used))}" if self.used else ""
        raise self.fail(f"unknown key(s) {', '.join(hints)}{known}")


def _finite(x: float) -> bool:
    try:
        return math.isfinite(x)
    except OverflowError:  # an int beyond the float range
        return False


def _show(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."
