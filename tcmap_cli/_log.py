"""A NOTE log level: information the user should see by default (hidden by ``-q``).

Between INFO and WARNING, so the default WARNING threshold shows notes while they are not
reported as warnings (``tcmap: output: sheet-bend-map`` rather than ``tcmap: WARNING: …``).
"""

from __future__ import annotations

import logging

__all__ = ["NOTE", "quiet_level"]

NOTE = 25
logging.addLevelName(NOTE, "NOTE")


def quiet_level(quiet: int) -> int:
    """The log threshold for ``quiet`` × ``-q``: WARNING for one, ERROR for two or more.

    One ``-q`` keeps the warnings: a quiet script must not get a likely wrong result silently.
    """
    return logging.ERROR if quiet >= 2 else logging.WARNING
