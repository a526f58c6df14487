"""Suite-wide fixtures and settings."""

from __future__ import annotations

import os

# The per-frame linear algebra is small; two BLAS threads make it much slower (MEASURED.md).
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """The read-only ``shared/`` folder beside the clone (CI copies it there)."""
    for cand in (REPO_ROOT.parent / "shared", REPO_ROOT.parent.parent / "shared"):
        if (cand / "realdata").is_dir():
            return cand
    pytest.skip("../shared/realdata not found beside the repository")


@pytest.fixture(scope="session")
def realdata_dir(shared_dir: Path) -> Path:
    return shared_dir / "realdata"
