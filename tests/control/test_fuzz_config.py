"""Fuzzed irb120.yaml contents: a valid ControlConfig, or a ConfigError naming file and key."""

from __future__ import annotations

import yaml
from hypothesis import given

from tcmap_cli.control.config import ControlConfig, example_config_text, parse_config
from tests.fuzzing import fuzz, mutated, parse_or_tcmap_error

EXAMPLE = yaml.safe_load(example_config_text())


@fuzz(100)
@given(doc=mutated(EXAMPLE))
def test_robots_config(doc):
    cfg = parse_or_tcmap_error(parse_config, doc, "irb120.yaml")
    assert cfg is None or (isinstance(cfg, ControlConfig) and cfg.robots)
