"""Suite-wide fixtures and settings."""

from __future__ import annotations

import os
import signal

# The per-frame linear algebra is small; two BLAS threads make it much slower (docs/mapper.md).
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


def default_sigint() -> None:
    """``preexec_fn`` for a child process a test sends Ctrl-C (SIGINT) to.

    A shell starts a background job with SIGINT ignored, and a child inherits that: Python then
    installs no KeyboardInterrupt handler and the child runs on as if no Ctrl-C came. Restored
    to the default, the child's Python handles it as under a terminal.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture(scope="session")
def realdata_dir() -> Path:
    """Real RGB-D recordings shipped with the tests (``tests/data/realdata``, see its README)."""
    return REPO_ROOT / "tests" / "data" / "realdata"


def make_grid(nx: int, ny: int, width: float = 1.0, height: float = 0.7):
    """Regular triangulated grid on [0, width] × [0, height] at z = 0: (vertices, faces)."""
    import numpy as np

    x, y = np.meshgrid(np.linspace(0, width, nx), np.linspace(0, height, ny))
    v = np.column_stack([x.ravel(), y.ravel(), np.zeros(nx * ny)])
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    f = np.concatenate([np.column_stack([a, b, d]), np.column_stack([a, d, c])])
    return v, f


@pytest.fixture
def grid_mesh():
    from tcmap_cli.mesh import Mesh

    v, f = make_grid(21, 15)
    return Mesh(v, f)
