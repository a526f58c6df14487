"""The bundled sample is found from a source checkout and from a built (non-editable) package."""

from __future__ import annotations

import shutil
import subprocess
import sys

import pytest

from tcmap_cli.errors import InputError
from tcmap_cli.pipeline.commands import SAMPLE_RECORDING, bundled_sample, sample_candidates


def test_package_data_first_then_the_checkout(tmp_path):
    pkg, repo = tmp_path / "pkg" / SAMPLE_RECORDING, tmp_path / "repo" / SAMPLE_RECORDING
    with pytest.raises(InputError, match=r"bundled sample not found .*give a RECORDING"):
        bundled_sample([pkg, repo])
    repo.parent.mkdir(parents=True)
    repo.write_bytes(b"mcap")
    assert bundled_sample([pkg, repo]) == repo
    pkg.parent.mkdir(parents=True)
    pkg.write_bytes(b"mcap")
    assert bundled_sample([pkg, repo]) == pkg


def test_checkout_finds_its_sample(repo_root):
    assert sample_candidates()[-1] == repo_root / SAMPLE_RECORDING
    assert bundled_sample() == repo_root / SAMPLE_RECORDING


@pytest.mark.slow
def test_built_package_ships_and_finds_the_sample(repo_root, tmp_path):
    """What a wheel holds is the ``build_py`` output: build it, then import tcmap from there."""
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md"):
        shutil.copy(repo_root / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in ("tcmap_cli", "sample_data"):
        shutil.copytree(repo_root / name, src / name, ignore=ignore)
    lib = tmp_path / "lib"
    subprocess.run([sys.executable, "setup.py", "-q", "build_py", "--build-lib", str(lib)],
                   cwd=src, check=True, capture_output=True)  # fmt: skip
    shipped = lib / "tcmap_cli" / SAMPLE_RECORDING
    assert shipped.read_bytes() == (repo_root / SAMPLE_RECORDING).read_bytes()
    assert (shipped.parent / "target.ply").is_file()
    found = subprocess.run(
        [sys.executable, "-c", "from tcmap_cli.pipeline.commands import bundled_sample as b; "
         "import tcmap_cli; print(tcmap_cli.__file__); print(b())"],
        cwd=tmp_path, env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(lib)},
        check=True, capture_output=True, text=True,
    ).stdout.split()  # fmt: skip
    assert found == [str(lib / "tcmap_cli" / "__init__.py"), str(shipped)]
