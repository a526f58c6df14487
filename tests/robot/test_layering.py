"""The robot package knows nothing of shape control, and control's sources form no cycle."""

import ast
from pathlib import Path

import tcmap_cli

PKG = Path(tcmap_cli.__file__).parent


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_robot_never_imports_control():
    bad = {
        f"{p.name}: {m}"
        for p in (PKG / "robot").glob("*.py")
        for m in _imports(p)
        if m.startswith("tcmap_cli.control")
    }
    assert not bad


def test_sources_import_no_simulation_source():
    # the simulation sources build on sources' values; the factory lives in the session
    sources = _imports(PKG / "control" / "sources.py")
    assert not {m for m in sources if m.endswith(("sim_source", "oracle_source", "session"))}
    for name in ("sim_source.py", "oracle_source.py"):
        assert "tcmap_cli.control.sources" not in _imports(PKG / "control" / name)


def _defs(name: str) -> list[str]:
    return [
        f"{p.relative_to(PKG)}:{node.lineno}"
        for p in PKG.rglob("*.py")
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8")))
        if isinstance(node, ast.FunctionDef) and node.name.lstrip("_") == name
    ]


def test_one_scenario_target_and_one_to_camera():
    # the oracle, the closed-loop simulation and `tcmap simulate` aim at the same target
    assert len(_defs("scenario_target")) == 1, _defs("scenario_target")
    assert len(_defs("to_camera")) == 1, _defs("to_camera")


def test_replay_help_says_the_robots_must_be_listening():
    from click.testing import CliRunner

    from tcmap_cli.cli.control import control

    text = " ".join(CliRunner().invoke(control, ["--help"]).output.split())
    assert "must be listening" in text and "--stub" in text
