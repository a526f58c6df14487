"""The output policy: claims, no clobbering, never onto an input, atomic, umask permissions."""

from __future__ import annotations

import errno
import os
import stat
import subprocess
import sys
import textwrap

import pytest

from tcmap_cli.errors import OutputError
from tcmap_cli.io.output import (
    AtomicFile,
    atomic_path,
    claim_file,
    claim_folder,
    lock_path,
    publish_folder,
)


def mode(path):
    return stat.S_IMODE(path.stat().st_mode)


@pytest.fixture
def umask():
    """Set the process umask for one test, restore it after."""
    old = os.umask(0o022)
    yield lambda m: os.umask(m)
    os.umask(old)


def test_a_claim_met_before_its_owner_wrote_its_pid_still_names_the_owner(tmp_path):
    # The owner takes the lock, then writes its pid: a run in between reads an empty file.
    import fcntl
    import threading

    out = tmp_path / "out"
    lock = lock_path(out)
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    fcntl.flock(fd, fcntl.LOCK_EX)
    writer = threading.Timer(0.05, lambda: os.write(fd, b"4242\n"))
    writer.start()
    try:
        with pytest.raises(OutputError, match=r"out: is in use by another tcmap run \(pid 4242\)"):
            claim_folder(out)
    finally:
        writer.join()
        os.close(fd)


def test_claim_is_exclusive_and_names_the_owner(tmp_path):
    out = tmp_path / "out"
    with claim_folder(out) as claim:
        assert claim.held and out.is_dir()
        assert lock_path(out).read_text().strip() == str(os.getpid())
        with pytest.raises(
            OutputError, match=rf"out: is in use by another tcmap run \(pid {os.getpid()}\)"
        ):
            claim_folder(out, overwrite=True)
    assert not claim.held and not lock_path(out).exists()
    assert not out.exists()  # created by the claim, left empty: removed
    with claim_folder(out):  # free again
        (out / "x").write_text("x")
    assert (out / "x").exists()


def test_stale_claim_of_a_dead_process_is_taken_over(tmp_path):
    out = tmp_path / "out"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()  # fmt: skip
    lock_path(out).write_text(f"{dead}\n")  # left behind by a killed run: nobody holds it
    with claim_folder(out):
        assert lock_path(out).read_text().strip() == str(os.getpid())


def test_claim_held_by_another_process(tmp_path):
    """A real second process holds the claim: we are refused with its pid, then get it."""
    out = tmp_path / "out"
    code = textwrap.dedent(f"""
        import sys, time
        from tcmap_cli.io.output import claim_folder
        with claim_folder({str(out)!r}):
            print("held", flush=True)
            sys.stdin.readline()
    """)
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, env=env)  # fmt: skip
    try:
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(OutputError, match=rf"in use by another tcmap run \(pid {proc.pid}\)"):
            claim_folder(out)
    finally:
        proc.communicate("\n", timeout=30)
    with claim_folder(out):
        pass


def test_no_overwrite_without_permission(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("old")
    with pytest.raises(
        OutputError, match=r"out: output folder exists and is not empty \(use --overwrite\)"
    ):
        claim_folder(out)
    with claim_folder(out, overwrite=True) as claim:
        claim.remove_previous(["ply", "summary.json"])  # only our names: old.txt stays
    assert (out / "old.txt").read_text() == "old"
    # a shared folder: only the command's own names count
    with claim_folder(out, outputs=["recording.mcap"]):
        (out / "recording.mcap").write_text("r")
    with pytest.raises(OutputError, match=r"recording.mcap already exist\(s\)"):
        claim_folder(out, outputs=["recording.mcap"])
    f = tmp_path / "res.mcap"
    f.write_text("keep")
    with pytest.raises(OutputError, match="--mcap-out file exists"):
        claim_file(f, option="--mcap-out")
    with claim_file(f, overwrite=True):
        pass
    assert f.read_text() == "keep"  # the claim itself writes nothing
    with pytest.raises(OutputError, match="exists and is not a folder"):
        claim_folder(f)
    with pytest.raises(OutputError, match="is a folder"):
        claim_file(out)


def test_never_onto_an_input(tmp_path):
    rec = tmp_path / "rec.mcap"
    rec.write_text("data")
    link = tmp_path / "link.mcap"
    link.symlink_to(rec)
    for out in (rec, link):
        with pytest.raises(OutputError, match=r"would overwrite the input .*rec\.mcap"):
            claim_file(out, overwrite=True, inputs=[None, rec], option="--mcap-out")
    with pytest.raises(OutputError, match="would overwrite the input"):
        claim_folder(tmp_path, overwrite=True, inputs=[rec])  # contains the input
    bag = tmp_path / "bag"
    bag.mkdir()
    with pytest.raises(OutputError, match="would overwrite the input"):
        claim_folder(bag / "out", inputs=[bag])  # inside an input folder
    # a folder shared with other files: only the names written count
    with claim_folder(tmp_path, inputs=[rec], outputs=["target.ply"]):
        pass
    with pytest.raises(OutputError, match="would overwrite the input"):
        claim_folder(tmp_path, inputs=[rec], outputs=["rec.mcap"])
    assert rec.read_text() == "data"


def test_atomic_writes_get_the_umask(tmp_path, umask):
    for mask, file_bits, dir_bits in ((0o022, 0o644, 0o755), (0o077, 0o600, 0o700),
                                      (0o002, 0o664, 0o775)):  # fmt: skip
        umask(mask)
        d = tmp_path / f"m{mask:o}"
        with claim_folder(d):
            with atomic_path(d / "a.json") as tmp:
                tmp.write_text("{}")
            f = AtomicFile(d / "b.mcap")
            f.tmp.write_bytes(b"x")
            f.commit()
            built = tmp_path / f".tmp{mask:o}"
            built.mkdir(mode=0o700)
            publish_folder(built, d / "sub")
        assert mode(d) == dir_bits and mode(d / "sub") == dir_bits
        assert mode(d / "a.json") == file_bits and mode(d / "b.mcap") == file_bits


def test_atomic_path_keeps_the_old_file_and_names_the_destination(tmp_path):
    dest = tmp_path / "summary.json"
    dest.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(dest) as tmp:
        tmp.write_text("half")
        raise RuntimeError
    assert dest.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["summary.json"]
    with (
        pytest.raises(OutputError, match=r"summary\.json: cannot write") as info,
        atomic_path(dest) as tmp,
    ):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp))  # a full disk
    assert ".tmp" not in str(info.value) and "No space left" in str(info.value)
    assert dest.read_text() == "old"


def test_publish_folder_replaces_whole(tmp_path):
    dest = tmp_path / "out"
    dest.mkdir()
    (dest / "old").write_text("x")
    new = tmp_path / ".new"
    new.mkdir()
    (new / "frames.csv").write_text("k\n")
    publish_folder(new, dest)
    assert sorted(p.name for p in dest.iterdir()) == ["frames.csv"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_unwritable_parent_is_one_line(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="file: exists and is not a folder"):
        claim_folder(blocker / "sub" / "out")
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        with pytest.raises(OutputError, match="cannot"):
            claim_folder(ro / "out")


def test_release_is_idempotent(tmp_path):
    claim = claim_folder(tmp_path / "o")
    claim.release()
    claim.release()
    assert not claim.held and not lock_path(tmp_path / "o").exists()
