import yaml
from click.testing import CliRunner

from tcmap_cli.cli.main import cli
from tcmap_cli.control.config import example_config_text


def write(tmp_path, mutate=None):
    data = yaml.safe_load(example_config_text())
    for r in data["robots"]:
        r["port"] = 0
    if mutate:
        mutate(data)
    path = tmp_path / "irb120.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_stub_robots_serves_and_stops(tmp_path):
    res = CliRunner().invoke(
        cli, ["stub", "robots", "--robots", str(write(tmp_path)), "--duration", "0.2"]
    )
    assert res.exit_code == 0, res.output
    lines = res.stdout.splitlines()
    assert [ln.split()[0] for ln in lines] == ["left", "right"]
    assert all(ln.split()[1].startswith("127.0.0.1:") for ln in lines)
    assert all(int(ln.split(":")[1]) > 0 for ln in lines)


def test_stub_refuses_non_loopback_host(tmp_path):
    def remote(data):
        data["robots"][0]["host"] = "192.168.125.1"
        data["camera"] = "realsense"

    res = CliRunner().invoke(
        cli, ["stub", "robots", "--robots", str(write(tmp_path, remote)), "--duration", "0.1"]
    )
    assert res.exit_code == 2
    assert "stub robot left: refusing to listen on 192.168.125.1" in res.output


def test_stub_bad_replay_trace(tmp_path):
    trace = tmp_path / "trace.jsonl"
    trace.write_text("not json\n")
    res = CliRunner().invoke(
        cli, ["stub", "robots", "--robots", str(write(tmp_path)), "--replay", str(trace),
              "--duration", "0.1"]
    )  # fmt: skip
    assert res.exit_code == 2 and "trace.jsonl:1: not a JSON line" in res.output
