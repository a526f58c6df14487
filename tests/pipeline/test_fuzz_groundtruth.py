"""Fuzzed groundtruth.npz files: a valid GroundTruth, or an InputError naming the file."""

from __future__ import annotations

import io
import zipfile

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from tcmap_cli.pipeline.groundtruth import GroundTruth
from tests.fuzzing import fuzz, parse_or_tcmap_error

NAMES = ["stamps", "vertices", "faces", "target_vertices", "other"]
arrays = hnp.arrays(
    dtype=st.sampled_from(
        [np.float64, np.float32, np.int64, np.int32, np.uint8, np.bool_, np.complex64, "U3"]
    ),
    shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4),
)


def _npz(members: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **members)
    return buf.getvalue()


def _zip(names: list[str], blobs: list[bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, blob in zip(names, blobs, strict=False):
            z.writestr(name, blob)
    return buf.getvalue()


def _valid() -> dict[str, np.ndarray]:
    v = np.random.default_rng(0).normal(size=(3, 5, 3))
    return {"stamps": np.arange(3.0), "vertices": v, "faces": np.array([[0, 1, 2], [1, 2, 3]]),
            "target_vertices": v[-1]}  # fmt: skip


def _cut(data: bytes, cut: int, flip: tuple[int, int] | None) -> bytes:
    buf = bytearray(data[:cut] if cut < len(data) else data)
    if flip and buf:
        buf[flip[0] % len(buf)] = flip[1]
    return bytes(buf)


contents = st.one_of(
    st.binary(max_size=300),
    st.binary(max_size=300).map(lambda b: b"PK\x03\x04" + b),
    st.dictionaries(st.sampled_from(NAMES), arrays, max_size=5).map(_npz),
    st.fixed_dictionaries({}, optional={n: arrays for n in NAMES}).map(
        lambda d: _npz({**_valid(), **d})
    ),
    st.builds(
        _zip,
        st.lists(st.sampled_from([f"{n}.npy" for n in NAMES]), max_size=4, unique=True),
        st.lists(st.binary(max_size=60), max_size=4),
    ),
    st.builds(
        _cut,
        st.just(_npz(_valid())),
        st.integers(0, 2000),
        st.none() | st.tuples(st.integers(0, 2000), st.integers(0, 255)),
    ),
)


@fuzz(200)
@given(data=contents)
def test_groundtruth_files(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("gt") / "groundtruth.npz"
    path.write_bytes(data)
    gt = parse_or_tcmap_error(GroundTruth.load, path)
    if gt is not None:
        k, n, _ = gt.vertices.shape
        assert gt.stamps.shape == (k,) and gt.target_vertices.shape == (n, 3)
        assert np.isfinite(gt.vertices).all() and np.isfinite(gt.stamps).all()
        assert gt.faces.size == 0 or 0 <= gt.faces.min() <= gt.faces.max() < n
