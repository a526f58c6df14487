"""Fuzzed YAML files: a mapping, or a ConfigError naming the file (with line and column)."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from tcmap_cli.io.config import load_yaml
from tests.fuzzing import fuzz, parse_or_tcmap_error

SNIPPETS = ["robots:", "\n", "  - ", "name: a", "{", "}", "[", "]", ": ", "'", '"', "&a ", "*a",
            "!!python/object:os.system", "\t", "---", "? ", "%YAML 1.1\n", "<<: *a", "#"]  # fmt: skip


@fuzz(200)
@given(
    data=st.one_of(
        st.binary(max_size=200),
        st.text(max_size=200).map(str.encode),
        st.lists(st.sampled_from(SNIPPETS), max_size=25).map(lambda t: "".join(t).encode()),
    )
)
def test_yaml_files(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("yaml") / "c.yaml"
    path.write_bytes(data)
    got = parse_or_tcmap_error(load_yaml, path, "config")
    assert got is None or isinstance(got, dict)
