"""A NOTE log level: information the user should see by default (hidden by ``-q``).

Between INFO and WARNING, so the default WARNING threshold shows notes while they are not
reported as warnings (``tcmap: output: sheet-bend-map`` rather than ``tcmap: WARNING: …``).
"""

from __future__ import annotations

import logging

__all__ = ["NOTE"]

NOTE = 25
logging.addLevelName(NOTE, "NOTE")
