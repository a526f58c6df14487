"""Long fuzzing runs of every parser (not collected by pytest: no ``test_`` prefix).

    python tests/bench/fuzz.py [--scale 50] [-k decode]

Runs the property-based parser tests (``tests/**/test_fuzz_*.py``) with every example count
multiplied by ``--scale`` and fresh random examples (the suite runs them ×1, derandomised),
and prints hypothesis' statistics: examples run per test, how many were invalid, time. A
failure prints the falsifying example and a ``@reproduce_failure`` blob to replay it.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def main() -> int:
    """Run the fuzz tests at the given scale; returns pytest's exit code."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=50.0, help="multiply every example count")
    ap.add_argument("-k", default=None, help="pytest -k expression (one parser)")
    args = ap.parse_args()
    files = sorted(str(p.relative_to(ROOT)) for p in ROOT.glob("tests/**/test_fuzz_*.py"))
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
           "--hypothesis-show-statistics", *files]  # fmt: skip
    if args.k:
        cmd += ["-k", args.k]
    env = {**os.environ, "TCMAP_FUZZ_SCALE": str(args.scale), "OMP_NUM_THREADS": "1"}
    return subprocess.call(cmd, cwd=ROOT, env=env)


if __name__ == "__main__":
    sys.exit(main())
