"""The one output policy of every tcmap command: claim, never clobber, write atomically.

Every command that writes results (``map``, ``compare``, ``ingest``, ``simulate``, ``control``,
``batch``, ``render``) goes through this module, so the same rules hold everywhere:

1. **Claimed.** :func:`claim_folder` / :func:`claim_file` take an exclusive claim on the output
   before anything is read or written. The claim is a hidden lock file beside the output
   (``.NAME.tcmap-lock``, holding the owner's pid) locked with ``flock``; a second run on the
   same output fails at once with "… is in use by another tcmap run (pid N)". The kernel drops
   the lock when its process dies, so the claim of a crashed or killed run is taken over
   without any clean-up by hand.
2. **Never clobbered.** An existing non-empty folder, or an existing file, is refused unless
   ``overwrite`` is given (``--overwrite``).
3. **Never onto an input.** The output (real path, symlinks resolved) may not be an input,
   contain one, or lie inside one.
4. **Atomic.** Files are written under a temporary name beside the destination and renamed
   onto it when complete (:func:`atomic_path`, :class:`AtomicFile`), so a crash or Ctrl-C never
   leaves a half-written file; errors name the destination, not the temporary file.
5. **Readable by others.** Files get ``0666 & ~umask`` and folders ``0777 & ~umask`` (0644 and
   0755 under the usual umask 022), as ``open``/``mkdir`` would give them.

Typical use::

    with claim_folder(out, overwrite=overwrite, inputs=[recording]) as claim:
        claim.remove_previous(["maps.npz", "ply"])  # only with overwrite; the names we write
        with atomic_path(claim.path / "summary.json") as tmp:
            tmp.write_text(...)

Violations raise :class:`~tcmap_cli.errors.OutputError` (exit 2), with a one-line message
naming the output and the problem.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import shutil
import tempfile
import threading
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from types import TracebackType
from typing import Literal

from tcmap_cli.errors import OutputError

__all__ = [
    "AtomicFile",
    "OutputClaim",
    "atomic_path",
    "check_not_input",
    "claim_file",
    "claim_folder",
    "file_mode",
    "folder_mode",
    "lock_path",
    "make_folder",
    "publish_folder",
]

_UMASK_LOCK = threading.Lock()


def _umask() -> int:
    # os.umask can only be read by setting it; the lock keeps two threads from racing.
    with _UMASK_LOCK:
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def file_mode() -> int:
    """Permission bits a new file gets under the process umask (0o644 under umask 022)."""
    return 0o666 & ~_umask()


def folder_mode() -> int:
    """Permission bits a new folder gets under the process umask (0o755 under umask 022)."""
    return 0o777 & ~_umask()


def _why(err: OSError) -> str:
    return err.strerror or str(err)


def make_folder(path: str | os.PathLike[str]) -> Path:
    """Create ``path`` and its parents (umask permissions); an OS error becomes one line.

    Raises
    ------
    OutputError
        A file is in the way, or the folder cannot be created (permissions, read-only disk).
    """
    path = Path(path)
    for p in (path, *path.parents):  # the nearest existing one must be a folder
        if p.exists():
            if not p.is_dir():
                msg = f"{p}: exists and is not a folder"
                if p != path:
                    msg += f" (needed for {path})"
                raise OutputError(msg)
            break
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        where = err.filename or path
        msg = f"{path}: cannot create the output folder ({where}: {_why(err)})"
        raise OutputError(msg) from err
    return path


# ---------------------------------------------------------------------------- inputs


def _real(path: str | os.PathLike[str]) -> Path:
    return Path(os.path.realpath(path))


def check_not_input(
    output: str | os.PathLike[str],
    inputs: Iterable[str | os.PathLike[str] | None],
    *,
    what: str = "output",
    names: Iterable[str] | None = None,
) -> None:
    """Refuse an output that is, contains or lies inside one of ``inputs`` (real paths).

    ``None`` entries are ignored (options not given). With ``names`` (the entries a command
    writes in the output folder), an input inside the folder conflicts only when it is, or
    lies inside, one of them.

    Raises
    ------
    OutputError
        Naming the output and the input it would overwrite.
    """
    out = _real(output)
    written = None if names is None else [out / n for n in names]
    for given in inputs:
        if given is None:
            continue
        inp = _real(given)
        inside = inp.is_relative_to(out)
        if inside and written is not None:
            inside = any(inp.is_relative_to(w) for w in written)
        if out == inp or inside or out.is_relative_to(inp):
            msg = f"{output}: {what} would overwrite the input {given}; choose another path"
            raise OutputError(msg)


# ---------------------------------------------------------------------------- the claim


def lock_path(output: str | os.PathLike[str]) -> Path:
    """The claim (lock) file of ``output``: ``.NAME.tcmap-lock`` in the same folder."""
    output = Path(output)
    name = output.name or _real(output).name
    return output.parent / f".{name}.tcmap-lock"


def _owner_pid(fd: int) -> str:
    """The pid written in a lock file another run holds ("?" if it never appears).

    The owner writes its pid just after it takes the lock, so a run that finds the lock taken
    may read the file in between, empty: it reads again for up to 0.2 s.
    """
    for _ in range(40):
        text = os.pread(fd, 64, 0).decode("ascii", "replace").strip()
        if text:
            return text
        time.sleep(0.005)
    return "?"


class OutputClaim:
    """An exclusive claim on one output folder or file, held until :meth:`release`.

    Use as a context manager. Create with :func:`claim_folder` or :func:`claim_file`.

    Attributes
    ----------
    path : Path, the claimed output (as given, not resolved).
    kind : ``"folder"`` or ``"file"``.
    overwrite : bool, whether an existing output may be replaced.
    """

    def __init__(self, path: Path, kind: Literal["folder", "file"], overwrite: bool) -> None:
        self.path = path
        self.kind = kind
        self.overwrite = overwrite
        self._lock = lock_path(path)
        self._fd: int | None = None
        self._created = False

    def _acquire(self) -> None:
        """Lock ``.NAME.tcmap-lock`` (flock), retrying if another run removed it meanwhile."""
        make_folder(self._lock.parent)
        for _ in range(100):
            try:
                fd = os.open(self._lock, os.O_RDWR | os.O_CREAT, file_mode())
            except OSError as err:
                msg = f"{self.path}: cannot claim the output ({_why(err)})"
                raise OutputError(msg) from err
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as err:
                owner = _owner_pid(fd)
                os.close(fd)
                if err.errno in (errno.EAGAIN, errno.EACCES):
                    msg = f"{self.path}: is in use by another tcmap run (pid {owner})"
                    raise OutputError(msg) from None
                msg = f"{self.path}: cannot claim the output ({_why(err)})"
                raise OutputError(msg) from err
            # The previous owner may have unlinked the file between our open and our lock:
            # then we hold a lock on a file nobody else sees; start again on the new one.
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self._lock))
            except FileNotFoundError:
                same = False
            if same:
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
                self._fd = fd
                return
            os.close(fd)
        msg = f"{self.path}: cannot claim the output (its lock file keeps changing)"
        raise OutputError(msg)

    def release(self) -> None:
        """Give the output up (idempotent); a folder the claim created and left empty is removed."""
        if self._fd is None:
            return
        if self._created and self.path.is_dir() and not any(self.path.iterdir()):
            with contextlib.suppress(OSError):
                self.path.rmdir()
        with contextlib.suppress(OSError):
            self._lock.unlink()  # before unlocking: a waiting run then re-opens a fresh file
        os.close(self._fd)
        self._fd = None

    @property
    def held(self) -> bool:
        """True until :meth:`release`."""
        return self._fd is not None

    def remove_previous(self, names: Iterable[str]) -> None:
        """With ``overwrite``: delete these entries of a previous run from the claimed folder.

        Only the names this command writes are removed, never the whole folder, so a mistyped
        ``-o`` with ``--overwrite`` cannot delete unrelated files. Without ``overwrite`` the
        folder is empty (the claim checked it) and nothing is done.
        """
        if self.kind != "folder" or not self.overwrite:
            return
        for name in names:
            p = self.path / name
            try:
                if p.is_dir() and not p.is_symlink():
                    shutil.rmtree(p)
                elif p.exists() or p.is_symlink():
                    p.unlink()
            except OSError as err:
                msg = f"{p}: cannot remove the previous run's output ({_why(err)})"
                raise OutputError(msg) from err

    def __enter__(self) -> OutputClaim:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.release()

    def __del__(self) -> None:  # a claim dropped without release must not keep the lock
        if getattr(self, "_fd", None) is not None:
            with contextlib.suppress(OSError):
                os.close(self._fd)  # type: ignore[arg-type]


def claim_folder(
    path: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    inputs: Iterable[str | os.PathLike[str] | None] = (),
    create: bool = True,
    outputs: Iterable[str] | None = None,
) -> OutputClaim:
    """Claim an output folder for this process (see the module docstring for the rules).

    Parameters
    ----------
    path : the output folder.
    overwrite : allow an existing non-empty folder (``--overwrite``).
    inputs : the run's inputs (files or folders; None ignored); the folder may not overlap one.
    create : create the folder now (umask permissions). Commands that build the folder under a
        temporary name and :func:`publish_folder` it at the end pass False.
    outputs : the names the command writes in the folder, when it shares the folder with other
        files (``simulate``): then only these count as existing outputs. None: the folder
        must be empty (or ``overwrite``).

    Returns
    -------
    The held :class:`OutputClaim`; release it (or use ``with``) when the run ends.

    Raises
    ------
    OutputError
        A file is in the way, the folder is not empty without ``overwrite``, it overlaps an
        input, another tcmap run holds it, or it cannot be created.
    """
    path = Path(path)
    outputs = None if outputs is None else list(outputs)
    check_not_input(path, inputs, what="output folder", names=outputs)
    if path.exists() and not path.is_dir():
        msg = f"{path}: exists and is not a folder"
        raise OutputError(msg)
    claim = OutputClaim(path, "folder", overwrite)
    claim._acquire()
    try:
        # checked again under the claim: another run may have finished in the meantime
        if path.is_dir() and not overwrite:
            if outputs is None and any(path.iterdir()):
                msg = f"{path}: output folder exists and is not empty (use --overwrite)"
                raise OutputError(msg)
            taken = [name for name in outputs or () if (path / name).exists()]
            if taken:
                msg = f"{path}: {', '.join(taken)} already exist(s) (use --overwrite to replace)"
                raise OutputError(msg)
        if create and not path.is_dir():
            make_folder(path)
            claim._created = True
    except BaseException:
        claim.release()
        raise
    return claim


def claim_file(
    path: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    inputs: Iterable[str | os.PathLike[str] | None] = (),
    option: str = "",
) -> OutputClaim:
    """Claim one output file (e.g. ``--mcap-out``): same rules as :func:`claim_folder`.

    ``option`` (e.g. ``"--mcap-out"``) is named in the messages. The file itself is not created;
    write it with :func:`atomic_path` or :class:`AtomicFile`.

    Raises
    ------
    OutputError
        A folder is in the way, the file exists without ``overwrite``, it is an input (or lies
        inside an input folder), another tcmap run holds it, or its folder cannot be created.
    """
    path = Path(path)
    what = f"{option} file" if option else "output file"
    check_not_input(path, inputs, what=what)
    if path.is_dir():
        msg = f"{path}: {what} is a folder"
        raise OutputError(msg)
    claim = OutputClaim(path, "file", overwrite)
    claim._acquire()
    if path.exists() and not overwrite:
        claim.release()
        msg = f"{path}: {what} exists (use --overwrite to replace it)"
        raise OutputError(msg)
    return claim


# ---------------------------------------------------------------------------- atomic writes


class AtomicFile:
    """A file written under a temporary name beside ``dest``, renamed onto it by :meth:`commit`.

    For writers that stay open across many calls (a streaming MCAP); for a block of code use
    :func:`atomic_path`. The temporary name keeps ``dest``'s suffix (some writers choose the
    format from it) and is hidden (``.NAME.XXXX.tmp.SUFFIX``). :meth:`commit` gives the file the
    umask permissions; :meth:`discard` removes it. Errors name ``dest``, never the temporary.

    Attributes
    ----------
    dest : Path, the final name. tmp : Path, where to write meanwhile.
    """

    def __init__(self, dest: str | os.PathLike[str]) -> None:
        self.dest = Path(dest)
        make_folder(self.dest.parent)
        try:
            fd, tmp = tempfile.mkstemp(
                prefix=f".{self.dest.name}.", suffix=f".tmp{self.dest.suffix}", dir=self.dest.parent
            )
        except OSError as err:
            msg = f"{self.dest}: cannot write ({_why(err)})"
            raise OutputError(msg) from err
        os.close(fd)
        self.tmp = Path(tmp)

    def commit(self) -> Path:
        """Give the file its umask permissions and rename it onto ``dest``; returns ``dest``."""
        try:
            os.chmod(self.tmp, file_mode())
            self.tmp.replace(self.dest)
        except OSError as err:
            self.discard()
            msg = f"{self.dest}: cannot write ({_why(err)})"
            raise OutputError(msg) from err
        return self.dest

    def discard(self) -> None:
        """Remove the temporary file (idempotent); ``dest`` stays as it was."""
        with contextlib.suppress(FileNotFoundError):
            self.tmp.unlink()


@contextlib.contextmanager
def atomic_path(dest: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``dest``; rename it onto ``dest`` if the block succeeds.

    On an exception the temporary file is removed and ``dest`` is left as it was; an OS error
    about the temporary file is reported as an :class:`OutputError` naming ``dest``.
    """
    f = AtomicFile(dest)
    try:
        yield f.tmp
    except OSError as err:
        f.discard()
        if err.filename is not None and Path(err.filename) == f.tmp:
            msg = f"{f.dest}: cannot write ({_why(err)})"
            raise OutputError(msg) from err
        raise
    except BaseException:
        f.discard()
        raise
    f.commit()


def publish_folder(tmp: str | os.PathLike[str], dest: str | os.PathLike[str]) -> Path:
    """Move a completed folder ``tmp`` onto ``dest`` (umask permissions), replacing ``dest``.

    The old ``dest`` (if any) is moved aside first and deleted only after the rename, so a
    failure leaves either the old or the new folder in place, never a mix. The caller holds
    the claim of ``dest`` and has checked ``overwrite``.
    """
    tmp, dest = Path(tmp), Path(dest)
    old: Path | None = None
    try:
        os.chmod(tmp, folder_mode())
        if dest.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{dest.name}.old-", dir=dest.parent))
            dest.replace(old / dest.name)
        tmp.replace(dest)
    except OSError as err:
        if old is not None and not dest.exists():
            with contextlib.suppress(OSError):
                (old / dest.name).replace(dest)  # put the previous run back
        msg = f"{dest}: cannot write the output folder ({_why(err)})"
        raise OutputError(msg) from err
    finally:
        if old is not None and dest.exists():
            shutil.rmtree(old, ignore_errors=True)
    return dest
