"""A NOTE log level: information the user should see by default (hidden by ``-q``).

Between INFO and WARNING, so the default WARNING threshold shows notes while they are not
reported as warnings (``tcmap: output: sheet-bend-map`` rather than ``tcmap: WARNING: …``).
"""

from __future__ import annotations

import logging

__all__ = ["NOTE", "listed", "quiet_level"]

NOTE = 25
logging.addLevelName(NOTE, "NOTE")


def quiet_level(quiet: int) -> int:
    """The log threshold for ``quiet`` × ``-q``: WARNING for one, ERROR for two or more.

    One ``-q`` keeps the warnings: a quiet script must not get a likely wrong result silently.
    """
    return logging.ERROR if quiet >= 2 else logging.WARNING


def listed(items: list[int], shown: int = 5) -> str:
    """The first ``shown`` items for a message line: "3, 4, 7" or "3, 4, 7, 8, 9 and 12 more"."""
    more = f" and {len(items) - shown} more" if len(items) > shown else ""
    return ", ".join(str(k) for k in items[:shown]) + more
