from pathlib import Path

import numpy as np
import pytest

from tcmap_cli.errors import ConfigError, SimulationError
from tcmap_cli.io import save_mesh
from tcmap_cli.sim import SCENARIOS, load_scenario, min_jerk, parse_scenario, sheet


def test_min_jerk_profile():
    s = np.linspace(0, 1, 101)
    p = min_jerk(s)
    assert p[0] == 0 and p[-1] == 1
    assert np.all(np.diff(p) >= 0)
    v = np.gradient(p, s)
    assert abs(v[0]) < 1e-3 and abs(v[-1]) < 1e-3 and v.max() == pytest.approx(1.875, abs=1e-3)


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_builtin_scenarios_start_at_rest_and_end_at_their_waypoints(name):
    sc = load_scenario(name)
    assert sc.name == name
    assert len(sc.grippers) == 2
    np.testing.assert_allclose(sc.transforms(0.0), np.stack([np.eye(4)] * 2), atol=1e-12)
    end = sc.transforms(1.0)
    for g, spec in enumerate(sc.grippers):
        c = sc.rest.vertices[spec.vertex_ids].mean(axis=0)
        # The handle centroid moves by exactly the last waypoint's translation.
        np.testing.assert_allclose(
            end[g, :3, :3] @ c + end[g, :3, 3] - c, spec.waypoints[-1].translation, atol=1e-12
        )
    assert sc.rest.vertices[:, 2].min() > 0  # above the table
    # Camera optical axis points at the object and down at the table.
    assert sc.camera_pose[2, 2] < -0.5


_FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
_SCENARIO_FILES = sorted((_FIXTURES / "scenarios").glob("*.yaml")) + sorted(
    (_FIXTURES / "validation").glob("*.yaml")
)


@pytest.mark.parametrize("path", _SCENARIO_FILES, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_accuracy_scenarios_load_with_grippers_on_the_object(path):
    # The accuracy bench's scenario files (stress and held-out): a broken file would only show
    # when someone runs the bench.
    sc = load_scenario(path)
    assert len(sc.grippers) == 2 and sc.frames >= 16
    assert all(len(g.vertex_ids) > 0 for g in sc.grippers)
    assert sc.rest.vertices[:, 2].min() > 0
    assert sc.camera_pose[2, 2] < -0.5


def test_waypoints_interpolate_smoothly():
    sc = load_scenario("hat-lift")
    ts = np.stack([sc.transforms(s) for s in np.linspace(0, 1, 201)])
    step = np.abs(np.diff(ts, axis=0)).max()
    assert step < 0.01  # no jumps between waypoints
    # At the intermediate waypoint t = 0.5 the first gripper has its first waypoint's pose.
    g = sc.grippers[0]
    c = sc.rest.vertices[g.vertex_ids].mean(axis=0)
    t = sc.transforms(0.5)[0]
    np.testing.assert_allclose(t[:3, :3] @ c + t[:3, 3] - c, g.waypoints[0].translation, atol=1e-12)


def test_yaml_scenario_with_mesh_file_vertex_ids_and_occluder(tmp_path):
    save_mesh(tmp_path / "obj.ply", sheet(0.2, 0.1, resolution=(11, 6)))
    (tmp_path / "s.yaml").write_text(
        """
frames: 12
fps: 15
shape: {type: mesh, path: obj.ply}
camera: {distance: 0.4, elevation_deg: 70}
grippers:
  - name: a
    vertices: [0, 11, 22]
    waypoints: [{t: 1.0, translate: [0.02, 0, 0.03]}]
  - name: b
    point: [0.1, 0, 0]
    radius: 0.025
    waypoints:
      - {t: 0.5, rotate_deg: [0, 20, 0]}
      - {t: 1.0, translate: [-0.02, 0, 0.03], rotate_deg: [0, 30, 0]}
occluders:
  - {center: [0.1, 0, 0.1], size: [0.02, 0.02, 0.05], attach: b}
""",
        encoding="utf-8",
    )
    sc = load_scenario(tmp_path / "s.yaml")
    assert sc.name == "s" and sc.frames == 12 and sc.fps == 15
    assert sc.rest.n_vertices == 66
    np.testing.assert_array_equal(sc.grippers[0].vertex_ids, [0, 11, 22])
    assert sc.occluders[0].attach == "b"
    box = sc.occluders[0].mesh(sc.transforms(1.0)[1])
    assert box.n_faces == 12


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("shape: {type: sheet}\n", "needs 'shape' and 'grippers'"),
        ("shape: {type: cube}\ngrippers: [{point: [0,0,0]}]\n", "shape.type: expected one of"),
        (
            "shape: {type: sheet}\ngrippers: [{point: [0,0,0], waypoints: [{t: 1}]}]\nfoo: 1\n",
            r"unknown key\(s\) foo; known: camera,",
        ),
        (
            "shape: {type: sheet}\ngrippers: [{waypoints: [{t: 1}]}]\n",
            r"grippers\[0\]: give either",
        ),
        (
            "shape: {type: sheet}\ngrippers: [{point: [0,0], waypoints: [{t: 1}]}]\n",
            r"grippers\[0\].point",
        ),
        (
            "shape: {type: sheet}\n"
            "grippers: [{point: [-0.15,0,0], radius: 0.03, waypoints: [{t: 1.5}]}]\n",
            "times t must increase",
        ),
        (
            "shape: {type: sheet, size: 3}\n"
            "grippers: [{point: [-0.15,0,0], waypoints: [{t: 1}]}]\n",
            "bad parameters for sheet",
        ),
        ("- a\n- b\n", "scenario must be a mapping at the top level, got a list"),
        ("shape: [\n", "scenario is not valid YAML: line 2, column 1: expected the node content"),
        (
            "shape: {type: sheet}\ngrippers: [{point: [-0.15,0,0], radus: 0.03, "
            "waypoints: [{t: 1}]}]\n",
            r"grippers\[0\]: unknown key\(s\) radus \(did you mean radius\?\)",
        ),
        (
            "shape: {type: sheet}\ngrippers: [{point: [-0.15,0,0], waypoints: [{t: 1}]}]\n"
            "camera: {elevaton_deg: 30}\n",
            r"camera: unknown key\(s\) elevaton_deg \(did you mean elevation_deg\?\)",
        ),
        (
            "shape: {type: sheet}\ngrippers: [{point: [-0.15,0,0], waypoints: [{t: 1, "
            "translat: [0, 0, 1]}]}]\n",
            r"grippers\[0\]\.waypoints\[0\]: unknown key\(s\) translat \(did you mean translate\?\)",
        ),
        (
            "shape: {type: sheet}\ngrippers: [{point: [-0.15,0,0], waypoints: [{t: 1}]}]\n"
            "occluders: [{center: [0, 0, 0], size: [1, 1, 1], atach: a}]\n",
            r"occluders\[0\]: unknown key\(s\) atach",
        ),
        (
            "shape: {type: sheet, spacing: 0.0001}\ngrippers: []\n",
            r"shape\.spacing: must be >= 0\.002",
        ),
        (
            "shape: {type: sheet}\nlift: -0.01\n"
            "grippers: [{point: [-0.15,0,0], waypoints: [{t: 1}]}]\n",
            r"lift: must be >= 0, got -0\.01",
        ),
    ],
)
def test_bad_yaml_scenarios_name_the_file_and_key(tmp_path, text, match):
    path = tmp_path / "bad.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError, match=match) as info:
        load_scenario(path)
    assert str(path) in str(info.value)


def test_non_utf8_scenario_is_one_line(tmp_path):
    path = tmp_path / "latin.yaml"
    path.write_bytes("name: Gerät\n".encode("latin-1"))
    with pytest.raises(ConfigError, match=r"latin.yaml: scenario is not UTF-8 text \(byte 0xe4"):
        load_scenario(path)


def test_unknown_scenario_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="not a built-in scenario"):
        load_scenario("sheet-fold")
    with pytest.raises(ConfigError, match="no such scenario file"):
        load_scenario(tmp_path / "nope.yaml")


def test_parse_scenario_checks_occluders_and_names():
    base = {
        "shape": {"type": "sheet"},
        "grippers": [
            {"name": "a", "point": [-0.15, 0, 0], "radius": 0.03, "waypoints": [{"t": 1}]},
            {"name": "a", "point": [0.15, 0, 0], "radius": 0.03, "waypoints": [{"t": 1}]},
        ],
    }
    with pytest.raises(SimulationError, match="names must be unique"):
        parse_scenario(base)
    base["grippers"][1]["name"] = "b"
    bad = {**base, "occluders": [{"center": [0, 0, 0.1], "size": [0.1, 0.1, 0.1], "attach": "c"}]}
    with pytest.raises(SimulationError, match="no gripper named 'c'"):
        parse_scenario(bad)
    with pytest.raises(SimulationError, match="frames must be"):
        parse_scenario({**base, "frames": 1})


SCENE_YAML = """
frames: 3
shape: {type: sheet, width: 0.2, height: 0.14, spacing: 0.02}
camera: {distance: 0.6, elevation_deg: 60}
object: {color: "#eb5014"}
table: {color: [69, 109, 80]}
light: {direction: [1, 0, 1], intensity: 0.8, ambient: 0.25}
distractors:
  - {type: box, center: [0.2, 0.1, 0.03], size: [0.05, 0.05, 0.06], color: "#2050c0"}
  - {type: cylinder, center: [-0.15, 0.1, 0.04], radius: 0.025, height: 0.08, color: [200, 40, 140]}
grippers:
  - {name: a, point: [-0.1, 0, 0], radius: 0.03, waypoints: [{t: 1, translate: [0.02, 0, 0.02]}]}
"""


def test_yaml_scene_colours_light_and_distractors(tmp_path):
    from tcmap_cli.sim import RenderOptions

    (tmp_path / "s.yaml").write_text(SCENE_YAML, encoding="utf-8")
    sc = load_scenario(tmp_path / "s.yaml")
    opts = sc.look.apply(RenderOptions(noise=0.5))
    assert opts.object_rgb == (235, 80, 20) and opts.table_rgb == (69, 109, 80)
    assert opts.light_dir == (1.0, 0.0, 1.0) and opts.light_intensity == 0.8
    assert opts.ambient == 0.25 and opts.noise == 0.5  # unrelated settings kept
    box, cyl = sc.distractors
    assert (box.kind, box.rgb) == ("box", (32, 80, 192))
    np.testing.assert_allclose(box.mesh().vertices.min(axis=0), [0.175, 0.075, 0.0])
    assert (cyl.kind, cyl.rgb) == ("cylinder", (200, 40, 140))
    lo, hi = cyl.mesh().vertices.min(axis=0), cyl.mesh().vertices.max(axis=0)
    np.testing.assert_allclose(hi - lo, [0.05, 0.05, 0.08], atol=1e-4)  # 2 r, 2 r, height
    np.testing.assert_allclose((hi + lo) / 2, [-0.15, 0.1, 0.04], atol=1e-4)
    # Without these keys the renderer's defaults are untouched.
    plain = load_scenario("sheet-bend")
    assert plain.look.apply(RenderOptions()) == RenderOptions() and plain.distractors == ()


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        ("table: {color: '#12345'}\n", r"table\.color: expected a colour"),
        ("object: {color: [300, 0, 0]}\n", r"object\.color: expected a colour"),
        ("table: {colour: red}\n", r"table: unknown key\(s\) colour \(did you mean color\?\)"),
        ("light: {direction: [0, 0, 0]}\n", r"light\.direction: must not be zero"),
        ("light: {intensity: -1}\n", r"light\.intensity: must be ≥ 0"),
        ("light: {ambient: 2}\n", r"light\.ambient: must be in \[0, 1\]"),
        ("distractors: {a: 1}\n", "distractors: must be a list"),
        ("distractors: [{type: cone, color: red}]\n", r"distractors\[0\]\.type: expected box"),
        (
            "distractors: [{type: box, center: [0, 0, 0], size: [0.1, 0.1, 0.1]}]\n",
            r"distractors\[0\]: needs a 'color'",
        ),
        (
            "distractors: [{type: cylinder, center: [0, 0, 0], radius: 0, height: 1, "
            "color: '#ffffff'}]\n",
            r"distractors\[0\]: sizes must be positive",
        ),
    ],
)
def test_bad_scene_options_name_the_key(tmp_path, extra, match):
    path = tmp_path / "bad.yaml"
    path.write_text(
        "shape: {type: sheet}\ngrippers: [{point: [-0.15, 0, 0], waypoints: [{t: 1}]}]\n" + extra,
        encoding="utf-8",
    )
    with pytest.raises(ConfigError, match=match) as info:
        load_scenario(path)
    assert str(path) in str(info.value)
