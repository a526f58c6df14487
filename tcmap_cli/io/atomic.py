"""Atomic writes: kept as an import path; the policy lives in :mod:`tcmap_cli.io.output`."""

from __future__ import annotations

from tcmap_cli.io.output import AtomicFile, atomic_path

__all__ = ["AtomicFile", "atomic_path"]
