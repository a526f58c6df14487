"""The command group: help, version, and how errors reach the user."""

import click
import pytest
from click.testing import CliRunner

from tcmap_cli import __version__
from tcmap_cli.cli import main as main_mod
from tcmap_cli.errors import MeshError


@pytest.fixture
def runner():
    return CliRunner()


def test_help_lists_every_command(runner):
    res = runner.invoke(main_mod.cli, ["--help"])
    assert res.exit_code == 0
    for name in main_mod.COMMANDS:
        assert name in res.output


def test_every_command_has_help(runner):
    for name in main_mod.COMMANDS:
        res = runner.invoke(main_mod.cli, [name, "--help"])
        assert res.exit_code == 0, (name, res.output)
        assert "Usage:" in res.output


def _commands(group):
    ctx = click.Context(group)
    for name in group.list_commands(ctx):
        cmd = group.get_command(ctx, name)
        assert cmd is not None, name
        if isinstance(cmd, click.Group):
            yield from ((f"{name} {n}", c) for n, c in _commands(cmd))
        else:
            yield name, cmd


def test_every_output_option_is_spelled_the_same():
    """-o, --output and --out name the same option on every command that writes a folder."""
    seen = 0
    for name, cmd in _commands(main_mod.cli):
        for p in cmd.params:
            if "--output" in p.opts:
                assert {"-o", "--output", "--out"} <= set(p.opts), (name, p.opts)
                seen += 1
            else:
                assert "--out" not in p.opts, (name, p.opts)
    assert seen >= 7


def test_version(runner):
    res = runner.invoke(main_mod.cli, ["--version"])
    assert res.exit_code == 0
    assert __version__ in res.output


def test_unknown_command_is_usage_error(runner):
    res = runner.invoke(main_mod.cli, ["frobnicate"])
    assert res.exit_code == 2
    assert "No such command" in res.output


@pytest.fixture
def failing_command(monkeypatch):
    @click.command()
    def boom() -> None:
        raise MeshError("target.ply: 3 of 10 vertices are NaN or infinite")

    monkeypatch.setitem(main_mod.COMMANDS, "boom", ("main", "_boom", "fails"))
    monkeypatch.setattr(main_mod, "_boom", boom, raising=False)
    return boom


def test_library_error_is_one_line_exit_2(runner, failing_command):
    res = runner.invoke(main_mod.cli, ["boom"])
    assert res.exit_code == 2
    assert res.output.strip() == "tcmap: error: target.ply: 3 of 10 vertices are NaN or infinite"
    assert "Traceback" not in res.output


def test_debug_shows_the_exception(runner, failing_command):
    res = runner.invoke(main_mod.cli, ["--debug", "boom"])
    assert isinstance(res.exception, MeshError)


@pytest.mark.parametrize(("flags", "lines"), [
    ([], ["tcmap: output: out/", "tcmap: warning: map likely wrong"]),
    (["-q"], ["tcmap: warning: map likely wrong"]),
    (["-qq"], []),
])  # fmt: skip
def test_a_commands_own_quiet_keeps_warnings_unless_doubled(runner, monkeypatch, flags, lines):
    import logging

    from tcmap_cli._log import NOTE
    from tcmap_cli.cli.options import is_quiet, quiet_option

    @click.command()
    @quiet_option
    @click.pass_context
    def talk(ctx: click.Context, **kw) -> None:
        is_quiet(ctx, kw)
        log = logging.getLogger("tcmap_cli.test")
        log.log(NOTE, "output: out/")
        log.warning("map likely wrong")

    monkeypatch.setitem(main_mod.COMMANDS, "talk", ("main", "_talk", "talks"))
    monkeypatch.setattr(main_mod, "_talk", talk, raising=False)
    res = runner.invoke(main_mod.cli, ["talk", *flags])
    assert res.exit_code == 0, res.output
    assert res.stderr.splitlines() == lines


def test_notes_and_warnings_on_stderr(runner, monkeypatch):
    import logging

    from tcmap_cli._log import NOTE

    @click.command()
    def talk() -> None:
        log = logging.getLogger("tcmap_cli.test")
        log.log(NOTE, "output: out/")
        log.warning("a.mcap: truncated")
        log.info("hidden by default")

    monkeypatch.setitem(main_mod.COMMANDS, "talk", ("main", "_talk", "talks"))
    monkeypatch.setattr(main_mod, "_talk", talk, raising=False)
    res = runner.invoke(main_mod.cli, ["talk"])
    assert res.exit_code == 0
    assert res.stderr.splitlines() == ["tcmap: output: out/", "tcmap: warning: a.mcap: truncated"]
    # -q drops the notes, not the warnings (a quiet script must still hear that a result is
    # likely wrong); -qq drops those too.
    res = runner.invoke(main_mod.cli, ["-q", "talk"])
    assert res.stderr.splitlines() == ["tcmap: warning: a.mcap: truncated"]
    res = runner.invoke(main_mod.cli, ["-qq", "talk"])
    assert res.stderr == ""
    res = runner.invoke(main_mod.cli, ["-v", "talk"])
    assert "tcmap: info: hidden by default" in res.stderr
