"""Shared set-up of the property-based parser tests (hypothesis).

Every parser of outside data is fuzzed with the same contract: it returns a valid result or
raises a :class:`~tcmap_cli.errors.TcmapError`; any other exception is a bug. In the suite
the example counts are small and fixed (``derandomize``: the same examples on every run, so CI
is reproducible). ``TCMAP_FUZZ_SCALE=N`` multiplies every count by N and draws fresh random
examples: ``python tests/bench/fuzz.py`` does that for long runs.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

from hypothesis import HealthCheck, settings

from tcmap_cli.errors import TcmapError

SCALE = float(os.environ.get("TCMAP_FUZZ_SCALE", "1"))

T = TypeVar("T")


def fuzz(examples: int) -> Callable[[T], T]:
    """Hypothesis settings for a parser test: ``examples`` in the suite, × SCALE in long runs."""
    return settings(
        max_examples=max(1, round(examples * SCALE)),
        deadline=None,  # a loaded machine must not fail a test by timing
        derandomize=SCALE == 1,
        database=None,
        suppress_health_check=list(HealthCheck),
        print_blob=True,
    )


def parse_or_tcmap_error(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """``fn(*args)``; a TcmapError gives None (allowed), anything else propagates (a bug)."""
    try:
        return fn(*args, **kwargs)
    except TcmapError as err:
        assert str(err).strip(), "an error must say something"
        assert "\n" not in str(err).strip(), f"one line: {err!r}"
        return None


def yaml_values() -> Any:
    """Strategy: values a YAML document can hold (scalars, lists, mappings), small."""
    from hypothesis import strategies as st

    scalars = (
        st.none()
        | st.booleans()
        | st.integers(-(10**12), 10**12)
        | st.floats(allow_nan=True, allow_infinity=True)
        | st.text(max_size=12)
    )
    return st.recursive(
        scalars,
        lambda inner: (
            st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=10), inner, max_size=4)
        ),
        max_leaves=10,
    )


def mutated(base: dict[str, Any]) -> Any:
    """Strategy: ``base`` (a parsed config) with a few keys deleted, replaced, added or renamed.

    Mutations near a valid document reach deep into a schema, where random documents stop at
    the first missing key.
    """
    import copy

    from hypothesis import strategies as st

    @st.composite
    def build(draw: Any) -> Any:
        doc = copy.deepcopy(base)
        for _ in range(draw(st.integers(1, 4))):
            node: Any = doc
            # walk down a random path of mappings and lists
            for _depth in range(draw(st.integers(0, 4))):
                if isinstance(node, dict) and node:
                    key = draw(st.sampled_from(sorted(node, key=str)))
                    if isinstance(node[key], dict | list) and node[key]:
                        node = node[key]
                        continue
                elif isinstance(node, list) and node:
                    i = draw(st.integers(0, len(node) - 1))
                    if isinstance(node[i], dict | list) and node[i]:
                        node = node[i]
                        continue
                break
            op = draw(st.sampled_from(["delete", "replace", "add", "typo"]))
            if isinstance(node, dict) and node:
                key = draw(st.sampled_from(sorted(node, key=str)))
                if op == "delete":
                    del node[key]
                elif op == "replace":
                    node[key] = draw(yaml_values())
                elif op == "add":
                    node[draw(st.text(max_size=10))] = draw(yaml_values())
                else:
                    node[str(key)[:-1] + draw(st.sampled_from(["", "x", "_"]))] = node.pop(key)
            elif isinstance(node, list) and node:
                i = draw(st.integers(0, len(node) - 1))
                if op == "delete":
                    del node[i]
                else:
                    node[i] = draw(yaml_values())
        return doc

    return build()
