"""Uncompressed ``.npz`` files larger than memory: written in row blocks, read memory-mapped.

``numpy.savez`` needs each whole array in memory and ``numpy.load`` reads each whole array it
is asked for; the maps of a long recording need neither. The format is plain ``.npz`` (a zip of
``.npy`` members, stored), so ``numpy.load`` reads the files too.
"""

from __future__ import annotations

import math
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import InputError
from tcmap_cli.io.atomic import atomic_path

__all__ = ["load_maps", "write_npz_streamed"]


def write_npz_streamed(
    dest: Path, shapes: dict[str, tuple[tuple[int, ...], np.dtype]], pieces: Any
) -> None:
    """Write an uncompressed ``.npz`` whose arrays come in pieces along the first axis.

    ``pieces(name)`` yields the row blocks of array ``name``; only one is in memory at a time.
    Hand-written because ``numpy.savez`` needs each whole array in memory.
    """
    with (
        atomic_path(dest) as tmp,
        zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf,
    ):
        for name, (shape, dtype) in shapes.items():
            with zf.open(f"{name}.npy", "w", force_zip64=True) as fh:
                header = {"descr": np.lib.format.dtype_to_descr(dtype),
                          "fortran_order": False, "shape": shape}  # fmt: skip
                np.lib.format.write_array_header_1_0(fh, header)
                for block in pieces(name):
                    fh.write(np.ascontiguousarray(block, dtype=dtype).tobytes())


def _no_header(fh: Any) -> Any:
    msg = "unsupported .npy format version"
    raise ValueError(msg)


def load_maps(path: str | os.PathLike[str]) -> dict[str, NDArray[Any]]:
    """The arrays of a ``maps.npz``, memory-mapped read-only (nothing is read until used).

    ``numpy.load`` reads the whole of each array it is asked for; this maps the uncompressed
    members in place instead, for recordings whose maps do not fit in memory. Falls back to
    reading for compressed members.

    Raises
    ------
    InputError
        Not a readable ``.npz`` file.
    """
    path = Path(path)
    out: dict[str, NDArray[Any]] = {}
    try:
        with zipfile.ZipFile(path) as zf, path.open("rb") as raw:
            for info in zf.infolist():
                name = info.filename.removesuffix(".npy")
                if info.compress_type != zipfile.ZIP_STORED:
                    with zf.open(info) as fh:
                        out[name] = np.lib.format.read_array(fh)
                    continue
                raw.seek(info.header_offset)
                local = raw.read(30)  # the local header: its name and extra lengths at 26..30
                n_name = int.from_bytes(local[26:28], "little")
                n_extra = int.from_bytes(local[28:30], "little")
                raw.seek(info.header_offset + 30 + n_name + n_extra)
                version = np.lib.format.read_magic(raw)
                readers = {(1, 0): np.lib.format.read_array_header_1_0,
                           (2, 0): np.lib.format.read_array_header_2_0}  # fmt: skip
                shape, fortran, dtype = readers.get(version, _no_header)(raw)
                if math.prod(shape) == 0 or dtype.hasobject:
                    with zf.open(info) as fh:
                        out[name] = np.lib.format.read_array(fh)
                    continue
                out[name] = np.memmap(path, dtype=dtype, mode="r", offset=raw.tell(),
                                      shape=shape, order="F" if fortran else "C")  # fmt: skip
    except (OSError, ValueError, zipfile.BadZipFile) as err:
        msg = f"{path}: cannot read maps: {err}"
        raise InputError(msg) from err
    return out
