"""What a batch maps: one :class:`Job` per recording, its output name, key and defaults.

A job is a plain frozen value, pickled to a Dask worker. Its **key** fingerprints everything
that decides its outputs (the options, the tcmap version, and the size and modification time of
the recording, target and ground-truth files), so a rerun of the same batch recognises outputs
that are complete and made the same way, and redoes the rest.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from tcmap_cli import __version__
from tcmap_cli.errors import InputError
from tcmap_cli.pipeline.commands import Inputs
from tcmap_cli.pipeline.target import default_target_path

__all__ = [
    "BATCH_METHODS",
    "Job",
    "default_groundtruth_path",
    "job_key",
    "make_jobs",
    "method_dirs",
    "read_list",
    "unique_names",
]

#: ``--method`` values: one method, or both in one pass (into ``OUT/<name>/tc`` and ``/ntc``).
BATCH_METHODS = ("tc", "ntc", "both")


@dataclass(frozen=True)
class Job:
    """One recording of a batch.

    Attributes
    ----------
    recording : the recording (absolute path, as every worker must see it).
    name : its output folder's name, unique in the batch.
    out_dir : ``OUT/<name>`` (absolute).
    method : "tc", "ntc" or "both".
    inputs : the map inputs (``inputs.recording`` is ``recording``; ``groundtruth`` None: the
        ``groundtruth.npz`` beside the recording is used when there is one).
    ply : also write the coloured PLY meshes.
    command : the batch's command line, for the summaries.
    redo : map even if complete outputs with the same options exist (``--overwrite``).
    """

    recording: Path
    name: str
    out_dir: Path
    method: str
    inputs: Inputs
    ply: bool = False
    command: str = ""
    redo: bool = False


def method_dirs(job: Job) -> dict[str, Path]:
    """Method -> the folder holding its ``maps.npz``, ``frames.csv``, ``summary.json``."""
    if job.method == "both":
        return {m: job.out_dir / m for m in ("tc", "ntc")}
    return {job.method: job.out_dir}


def read_list(path: Path) -> list[Path]:
    """Recordings listed in a text file, one per line; ``#`` comments and blank lines ignored.

    Relative paths are relative to the list's folder.

    Raises
    ------
    InputError
        The file cannot be read.
    """
    try:
        lines = Path(path).read_text().splitlines()
    except (OSError, UnicodeDecodeError) as err:
        msg = f"{path}: cannot read the recording list: {err}"
        raise InputError(msg) from err
    out = []
    for line in lines:
        line = line.split("#", 1)[0].strip()
        if line:
            p = Path(line).expanduser()
            out.append(p if p.is_absolute() else Path(path).parent / p)
    return out


def _stem(path: Path) -> str:
    stem = path.stem if path.suffix else path.name
    return path.parent.name if stem in ("recording", "") and path.parent.name else stem


def _name_levels(path: Path) -> list[str]:
    """Ever more specific names for a recording; the last (its whole path) is unique."""
    stem = _stem(path)
    levels = [stem]
    prefix = stem
    for up in path.parents[1 if stem == path.parent.name else 0 :]:
        if not up.name:
            break
        prefix = f"{up.name}-{prefix}"
        levels.append(prefix)
    levels.append("-".join(path.parts[1:]).replace(".", "_"))
    return levels


def unique_names(paths: Sequence[Path]) -> list[str]:
    """Output folder names, unique within the batch; ``paths`` must be distinct.

    The recording's stem (its folder's name for a generic ``recording.*``), with as many
    parent folders prepended as it takes to tell apart recordings of the same name
    (``a/rec.mcap``, ``b/rec.mcap`` → ``a-rec``, ``b-rec``).
    """
    levels = [_name_levels(Path(p).resolve()) for p in paths]
    at = [0] * len(levels)
    while True:
        names = [lv[i] for lv, i in zip(levels, at, strict=True)]
        seen: dict[str, list[int]] = {}
        for i, n in enumerate(names):
            seen.setdefault(n, []).append(i)
        clashing = [i for ix in seen.values() if len(ix) > 1 for i in ix]
        bump = [i for i in clashing if at[i] < len(levels[i]) - 1]
        if not bump:
            return names
        for i in bump:
            at[i] += 1


def make_jobs(
    recordings: Sequence[Path],
    out: Path,
    method: str,
    inputs: Inputs,
    *,
    ply: bool = False,
    command: str = "",
    known_names: dict[Path, str] | None = None,
    redo: bool = False,
) -> list[Job]:
    """One job per distinct recording (given twice = once), in the order given.

    ``known_names`` (recording → name, from an earlier run in the same OUT) are kept, so a
    recording keeps its folder when the batch is rerun with more or fewer recordings.

    Raises
    ------
    InputError
        No recordings, a missing recording, or an unknown method.
    """
    if method not in BATCH_METHODS:
        msg = f"--method {method!r}: expected one of {', '.join(BATCH_METHODS)}"
        raise InputError(msg)
    paths: list[Path] = []
    for rec in recordings:
        p = Path(rec).expanduser().resolve()
        if not p.exists():
            msg = f"{rec}: no such recording"
            raise InputError(msg)
        if p not in paths:
            paths.append(p)
    if not paths:
        msg = "no recordings given (RECORDING... or --from LIST)"
        raise InputError(msg)
    out = Path(out).resolve()
    known = {Path(k).resolve(): v for k, v in (known_names or {}).items()}
    every = paths + [k for k in known if k not in paths]
    fresh = dict(zip(every, unique_names(every), strict=True))
    taken = set(known.values())
    names = []
    for p in paths:
        name = known.get(p)
        if name is None:
            name, n = fresh[p], 2
            while name in taken:
                name, n = f"{fresh[p]}-{n}", n + 1
            taken.add(name)
        names.append(name)
    return [
        Job(p, n, out / n, method, replace(inputs, recording=p), ply, command, redo)
        for p, n in zip(paths, names, strict=True)
    ]


def default_groundtruth_path(recording: Path) -> Path | None:
    """``<stem>.groundtruth.npz`` or ``groundtruth.npz`` beside (or inside) the recording."""
    recording = Path(recording)
    cands = [recording.parent / f"{recording.stem}.groundtruth.npz",
             recording.parent / "groundtruth.npz"]  # fmt: skip
    if recording.is_dir():
        cands.insert(0, recording / "groundtruth.npz")
    return next((c for c in cands if c.is_file()), None)


def _stat(path: Path | None) -> Any:
    """(size, mtime ns) of a file; of every file under a folder, summed / latest."""
    if path is None:
        return None
    p = Path(path)
    try:
        if p.is_dir():
            st = [f.stat() for f in sorted(p.rglob("*")) if f.is_file()]
            return [str(p), sum(s.st_size for s in st), max((s.st_mtime_ns for s in st), default=0)]
        s = p.stat()
    except OSError:
        return [str(p), None]
    return [str(p), s.st_size, s.st_mtime_ns]


def job_key(job: Job) -> str:
    """The fingerprint of a job's outputs (hex): options, version, input files' size and time."""
    inp = job.inputs
    target = inp.target if inp.target is not None else default_target_path(job.recording)
    facts = {
        "version": __version__,
        "method": job.method,
        "ply": job.ply,
        "recording": _stat(job.recording),
        "target": _stat(target),
        "target_frame": inp.target_frame,
        "groundtruth": _stat(inp.groundtruth),
        "options": {k: asdict(v) if v is not None else None
                    for k, v in (("rec", inp.rec_opts), ("seg", inp.seg_opts),
                                 ("mesh", inp.mesh_opts), ("mapper", inp.mapper))},
    }  # fmt: skip
    text = json.dumps(facts, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]
