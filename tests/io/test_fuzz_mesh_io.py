"""Fuzzed mesh files (PLY, OBJ, OFF, STL): a valid Mesh, or a MeshError naming the file."""

from __future__ import annotations

import numpy as np
import trimesh
from hypothesis import given
from hypothesis import strategies as st

from tcmap_cli.io import load_mesh
from tests.conftest import make_grid
from tests.fuzzing import fuzz, parse_or_tcmap_error

_V, _F = make_grid(4, 3)


def _valid(fmt: str) -> bytes:
    out = trimesh.Trimesh(_V, _F, process=False).export(file_type=fmt)
    return out if isinstance(out, bytes) else out.encode()


SEEDS = {fmt: _valid(fmt) for fmt in ("ply", "obj", "off", "stl")}


def _mutate(data: bytes, flips: list[tuple[int, int]], cut: int | None, junk: bytes) -> bytes:
    buf = bytearray(data)
    for pos, val in flips:
        buf[pos % len(buf)] = val
    return bytes(buf[:cut] if cut is not None else buf) + junk


contents = st.one_of(
    st.binary(max_size=400),
    st.text(max_size=300).map(str.encode),
    st.builds(
        _mutate,
        st.sampled_from(sorted(SEEDS.values(), key=len)),
        st.lists(st.tuples(st.integers(0, 4000), st.integers(0, 255)), max_size=6),
        st.one_of(st.none(), st.integers(0, 800)),
        st.binary(max_size=20),
    ),
)


@fuzz(120)
@given(suffix=st.sampled_from([".ply", ".obj", ".off", ".stl", ".PLY"]), data=contents)
def test_mesh_files(tmp_path_factory, suffix, data):
    path = tmp_path_factory.mktemp("mesh") / f"m{suffix}"
    path.write_bytes(data)
    mesh = parse_or_tcmap_error(load_mesh, path)
    if mesh is not None:
        assert mesh.vertices.ndim == 2 and mesh.vertices.shape[1] == 3
        assert np.isfinite(mesh.vertices).all()
        assert mesh.faces.min() >= 0 and mesh.faces.max() < mesh.n_vertices


def test_the_seeds_are_valid(tmp_path):
    for fmt, data in SEEDS.items():
        (tmp_path / f"m.{fmt}").write_bytes(data)
        mesh = load_mesh(tmp_path / f"m.{fmt}")
        assert (mesh.n_vertices, mesh.n_components) == (len(_V), 1), fmt  # STL merged
