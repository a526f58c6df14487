"""Build hook: ship ``sample_data/`` inside the package, so ``tcmap map`` finds it from a wheel.

Everything else is in ``pyproject.toml``. The sample stays at the repository root (the README,
the tests and ``tcmap control`` use it there); the wheel gets a copy as package data
``tcmap_cli/sample_data/``, which :func:`tcmap_cli.pipeline.commands.bundled_sample` looks for
first. A hook is needed because setuptools' ``package-data`` only takes files inside a package.
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

SAMPLE = Path(__file__).resolve().parent / "sample_data"


class BuildPyWithSample(build_py):
    """``build_py`` that also copies ``sample_data/`` to ``<build>/tcmap_cli/sample_data/``."""

    def run(self):
        """Build the package, then add the sample (not for editable installs: not needed)."""
        super().run()
        if SAMPLE.is_dir() and not getattr(self, "editable_mode", False):
            shutil.copytree(SAMPLE, Path(self.build_lib) / "tcmap_cli" / "sample_data",
                            dirs_exist_ok=True)  # fmt: skip


setup(cmdclass={"build_py": BuildPyWithSample})
