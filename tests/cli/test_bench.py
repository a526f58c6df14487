import json

from click.testing import CliRunner

from tcmap_cli.cli.main import cli


def test_bench_small_json():
    res = CliRunner().invoke(
        cli, ["-q", "bench", "--nodes", "300", "--frames", "4", "--zoomout-nodes", "", "--json"]
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    row = out["mapper"][0]
    assert row["frames"] == 4
    assert set(row["tc_ms"]) == {"basis", "track", "map", "total"}
    assert row["tc_map_error_max"] < 0.05
    assert out["zoomout"] == []
    # The two-core run (bases solved ahead in a producer process) maps every frame the same.
    two = row["two_cores"]
    assert two["identical"] is True
    assert two["interval_ms"] > 0 and two["mapper_ms"] > 0  # times are reported, not judged


def test_bench_text_table():
    res = CliRunner().invoke(
        cli, ["-q", "bench", "--nodes", "300", "--frames", "3", "--zoomout-nodes", "300"]
    )
    assert res.exit_code == 0, res.output
    assert "TC step" in res.output
    assert "same as one core" in res.output
    assert "pyFM" in res.output


def test_bench_bad_nodes():
    res = CliRunner().invoke(cli, ["bench", "--nodes", "5x"])
    assert res.exit_code == 2
    assert "expected comma-separated integers" in res.output


def test_bench_bad_preset_combination():
    res = CliRunner().invoke(cli, ["bench", "--i-initial", "9", "--i-update", "5", "--quick"])
    assert res.exit_code == 2
    assert "i_initial ≤ i_update" in res.output
