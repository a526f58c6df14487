"""Batch jobs: output names, recording lists, job keys, defaults beside a recording."""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import pytest

from tcmap_cli.batch.jobs import (
    default_groundtruth_path,
    job_key,
    make_jobs,
    method_dirs,
    read_list,
    unique_names,
)
from tcmap_cli.errors import InputError
from tcmap_cli.mapping import MapperOptions
from tcmap_cli.pipeline.commands import Inputs


def test_names_unique_when_recordings_share_a_file_name():
    paths = [Path("/d/a/rec.mcap"), Path("/d/b/rec.mcap"), Path("/d/x.mcap")]
    assert unique_names(paths) == ["a-rec", "b-rec", "x"]
    # a generic name takes its folder's; same folder and stem: the suffix tells them apart
    same = [Path("/d/a/recording.mcap"), Path("/e/a/recording.mcap"), Path("/d/a/r.bag"),
            Path("/d/a/r.mcap")]  # fmt: skip
    names = unique_names(same)
    assert names[:2] == ["d-a", "e-a"]
    assert len(set(names)) == 4 and names[2].endswith("r_bag")


def test_read_list_comments_and_relative_paths(tmp_path):
    (tmp_path / "l.txt").write_text("# runs\nx/a.mcap  # first\n\n/abs/b.bag\n")
    assert read_list(tmp_path / "l.txt") == [tmp_path / "x" / "a.mcap", Path("/abs/b.bag")]
    with pytest.raises(InputError, match=r"nope\.txt: cannot read the recording list"):
        read_list(tmp_path / "nope.txt")


def _recs(tmp_path, *names):
    out = []
    for n in names:
        p = tmp_path / n
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(b"x")
        out.append(p)
    return out


def test_make_jobs_dedups_and_keeps_earlier_names(tmp_path):
    a, b = _recs(tmp_path, "a/rec.mcap", "b/rec.mcap")
    jobs = make_jobs([a, b, a], tmp_path / "out", "both", Inputs())
    assert [j.name for j in jobs] == ["a-rec", "b-rec"]
    assert jobs[0].inputs.recording == a.resolve()
    assert method_dirs(jobs[0]) == {"tc": jobs[0].out_dir / "tc", "ntc": jobs[0].out_dir / "ntc"}
    # rerun with only b, after an earlier run named a/rec "rec": names stay, new ones avoid them
    (c,) = _recs(tmp_path, "c/rec.mcap")
    jobs = make_jobs([b, c], tmp_path / "out", "tc", Inputs(), known_names={a: "b-rec"})
    assert [j.name for j in jobs] == ["b-rec-2", "c-rec"]


@pytest.mark.parametrize(
    ("recs", "method", "match"),
    [([], "tc", "no recordings given"), (["missing.mcap"], "tc", r"missing\.mcap: no such"),
     (["a/rec.mcap"], "all", "--method 'all'")],
)  # fmt: skip
def test_make_jobs_bad_input(tmp_path, recs, method, match):
    _recs(tmp_path, "a/rec.mcap")
    with pytest.raises(InputError, match=match):
        make_jobs([tmp_path / r for r in recs], tmp_path / "out", method, Inputs())


def test_job_key_follows_options_and_files(tmp_path):
    (a,) = _recs(tmp_path, "a/rec.mcap")
    (job,) = make_jobs([a], tmp_path / "out", "tc", Inputs())
    key = job_key(job)
    assert job_key(job) == key
    other = replace(job, inputs=replace(job.inputs, mapper=MapperOptions(i_max=20)))
    assert job_key(other) != key
    assert job_key(replace(job, method="ntc")) != key
    (tmp_path / "a" / "target.ply").write_text("ply")  # a default target appears
    assert job_key(job) != key
    key = job_key(job)
    st = a.stat()
    os.utime(a, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # the recording changed
    assert job_key(job) != key


def test_groundtruth_beside_prefers_the_stem(tmp_path):
    (a,) = _recs(tmp_path, "rec.mcap")
    assert default_groundtruth_path(a) is None
    (tmp_path / "groundtruth.npz").write_bytes(b"")
    assert default_groundtruth_path(a) == tmp_path / "groundtruth.npz"
    (tmp_path / "rec.groundtruth.npz").write_bytes(b"")
    assert default_groundtruth_path(a) == tmp_path / "rec.groundtruth.npz"
