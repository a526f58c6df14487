"""Scenarios: a rest shape on a table, grippers with trajectories, a camera and occluders.

A scenario is described by a plain mapping (the same schema for the built-in scenarios and for
YAML files, see :data:`SCENARIOS` and the README). World frame: the table is the plane z = 0,
z up; the object's rest shape is placed ``lift`` metres above the table. Gripper motions are
given as waypoints at normalised times ``t`` in (0, 1] (0 = first frame at rest, 1 = last frame =
target): a translation (metres, world) and a rotation (degrees, world axis·angle) of the
gripper about the centroid of the vertices it holds. Between waypoints poses follow a
minimum-jerk profile (zero velocity and acceleration at every waypoint), so the motion is smooth.

Schema (mapping, all keys optional except ``shape`` and ``grippers``)::

    name: str
    frames: int (default 40), fps: float (default 30)
    shape: {type: sheet|beam|hat|mesh, <keyword arguments of tcmap_cli.sim.shapes.<type>>}
           (type mesh: path — relative to the YAML file — and scale)
    lift: float, metres above the table (default 0.003)
    camera: {distance: m, elevation_deg, azimuth_deg, target: [x, y, z] m}
    grippers: list of {name, point: [x, y, z] m (object frame) + radius: m | vertices: [ids],
                       waypoints: list of {t, translate: [x, y, z] m, rotate_deg: [x, y, z]}}
    occluders: list of {center: [x, y, z] m, size: [x, y, z] m, attach: gripper name | null}
    object: {color: colour}                  (default the renderer's orange)
    table: {color: colour}                   (default the renderer's grey-blue)
    light: {direction: [x, y, z] world, towards the light, intensity: float ≥ 0 (default 1),
            ambient: float in [0, 1] (default 0.35)}
    distractors: list of static objects standing in the scene, world frame (table z = 0):
                 {type: box, center: [x, y, z] m, size: [x, y, z] m, color: colour} or
                 {type: cylinder, center: [x, y, z] m, radius: m, height: m, color: colour}
                 (cylinder axis along world z; ``center`` is the solid's centre)

A colour is ``"#rrggbb"`` or ``[r, g, b]`` with 8-bit integers.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import ConfigError, SimulationError, TcmapError
from tcmap_cli.mesh import Mesh
from tcmap_cli.sim import shapes
from tcmap_cli.sim.arap import rigid_transform
from tcmap_cli.sim.camera import look_at
from tcmap_cli.sim.render import RenderOptions

__all__ = [
    "SCENARIOS",
    "Distractor",
    "GripperSpec",
    "Occluder",
    "Scenario",
    "SceneLook",
    "Waypoint",
    "load_scenario",
    "min_jerk",
    "parse_scenario",
]


def min_jerk(s: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """Minimum-jerk scaling 10s³ − 15s⁴ + 6s⁵ of s in [0, 1] (zero end velocity, acceleration)."""
    s = np.clip(np.asarray(s, dtype=np.float64), 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


@dataclass(frozen=True)
class Waypoint:
    """A gripper pose at normalised time ``t``, relative to the grasp at rest.

    Attributes
    ----------
    t : float in (0, 1]
    translation : (3,) float64, metres, world frame
    rotvec : (3,) float64, radians (axis·angle), world frame, about the handle's rest centroid
    """

    t: float
    translation: NDArray[np.float64]
    rotvec: NDArray[np.float64]


@dataclass(frozen=True)
class GripperSpec:
    """A gripper: the vertices it holds and its waypoints (sorted by time)."""

    name: str
    vertex_ids: NDArray[np.int64]
    waypoints: tuple[Waypoint, ...]

    def transform(self, s: float, center: NDArray[np.float64]) -> NDArray[np.float64]:
        """(4, 4) rigid transform at normalised time ``s`` in [0, 1] (world, relative to rest).

        ``center`` (3,) metres: the handle's rest centroid, the centre of the rotations.
        """
        from scipy.spatial.transform import Rotation

        times = [0.0] + [w.t for w in self.waypoints]
        trans = [np.zeros(3)] + [w.translation for w in self.waypoints]
        rots = [np.zeros(3)] + [w.rotvec for w in self.waypoints]
        k = int(np.searchsorted(times, s, side="left"))
        if k == 0:
            return rigid_transform(center=center)
        if k >= len(times):
            return rigid_transform(rots[-1], trans[-1], center)
        a = float(min_jerk((s - times[k - 1]) / (times[k] - times[k - 1])))
        r0, r1 = Rotation.from_rotvec(rots[k - 1]), Rotation.from_rotvec(rots[k])
        rot = r0 * Rotation.from_rotvec(a * (r0.inv() * r1).as_rotvec())
        t = (1 - a) * trans[k - 1] + a * trans[k]
        return rigid_transform(rot.as_rotvec(), t, center)


@dataclass(frozen=True)
class Occluder:
    """A box in front of the object: ``center``/``size`` (3,) metres, world frame at rest.

    With ``attach`` set to a gripper name the box moves rigidly with that gripper.
    """

    center: NDArray[np.float64]
    size: NDArray[np.float64]
    attach: str | None = None

    def mesh(self, transform: NDArray[np.float64] | None = None) -> Mesh:
        """Build the box mesh (world frame), moved by ``transform`` (4, 4) if given."""
        import trimesh

        box = trimesh.creation.box(extents=self.size)
        v = np.asarray(box.vertices) + self.center
        if transform is not None:
            v = v @ transform[:3, :3].T + transform[:3, 3]
        return Mesh(v, np.asarray(box.faces))


@dataclass(frozen=True)
class Distractor:
    """A static object of its own colour standing in the scene (world frame, metres).

    Attributes
    ----------
    kind : "box" | "cylinder"
    center : (3,) float64, metres, world frame: centre of the solid
    size : (3,) float64, metres: box extents, or (2 radius, 2 radius, height) for a cylinder
    rgb : (3,) int, 8-bit RGB base colour
    """

    kind: str
    center: NDArray[np.float64]
    size: NDArray[np.float64]
    rgb: tuple[int, int, int]

    def mesh(self) -> Mesh:
        """Build the solid's triangle mesh (world frame, metres)."""
        import trimesh

        if self.kind == "box":
            solid = trimesh.creation.box(extents=self.size)
        else:
            solid = trimesh.creation.cylinder(
                radius=float(self.size[0]) / 2, height=float(self.size[2]), sections=48
            )
        return Mesh(np.asarray(solid.vertices) + self.center, np.asarray(solid.faces))


@dataclass(frozen=True)
class SceneLook:
    """Scenario overrides of the renderer's appearance; None keeps the renderer's setting.

    Attributes
    ----------
    object_rgb, table_rgb : (3,) int 8-bit RGB | None
    light_dir : (3,) float | None, world frame, towards the light
    light_intensity : float | None, scales the diffuse term (1 = the renderer's default)
    ambient : float | None, ambient share of the shading in [0, 1]
    """

    object_rgb: tuple[int, int, int] | None = None
    table_rgb: tuple[int, int, int] | None = None
    light_dir: tuple[float, float, float] | None = None
    light_intensity: float | None = None
    ambient: float | None = None

    def apply(self, options: RenderOptions) -> RenderOptions:
        """``options`` with this scenario's settings in place of the renderer's."""
        changes = {k: v for k, v in vars(self).items() if v is not None}
        return replace(options, **changes)


@dataclass(frozen=True)
class Scenario:
    """Everything the simulator needs, world frame (table z = 0), metres.

    Attributes
    ----------
    name : str
    rest : Mesh, the rest shape placed on the table (world frame)
    grippers : tuple of GripperSpec (disjoint handles)
    camera_pose : (4, 4) float64, camera-to-world (optical frame)
    occluders : tuple of Occluder
    frames : int, number of frames K (frame 0 at rest, frame K-1 the target)
    fps : float, frames per second of the recording
    look : SceneLook, colours and light that override the renderer's defaults
    distractors : tuple of Distractor, static objects with their own colours
    """

    name: str
    rest: Mesh
    grippers: tuple[GripperSpec, ...]
    camera_pose: NDArray[np.float64]
    occluders: tuple[Occluder, ...] = ()
    frames: int = 40
    fps: float = 30.0
    look: SceneLook = SceneLook()
    distractors: tuple[Distractor, ...] = ()

    def transforms(self, s: float) -> NDArray[np.float64]:
        """(G, 4, 4) gripper transforms at normalised time ``s`` (world frame, relative to rest)."""
        v = self.rest.vertices
        return np.stack([g.transform(s, v[g.vertex_ids].mean(axis=0)) for g in self.grippers])


def _vec(value: Any, where: str, n: int = 3) -> NDArray[np.float64]:
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as err:
        msg = f"{where}: expected {n} numbers, got {value!r}"
        raise SimulationError(msg) from err
    if arr.shape != (n,) or not np.isfinite(arr).all():
        msg = f"{where}: expected {n} finite numbers, got {value!r}"
        raise SimulationError(msg)
    return arr


def _number(spec: Mapping[str, Any], key: str, default: float, where: str) -> float:
    value = spec.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        msg = f"{where}.{key}: expected a number, got {value!r}"
        raise SimulationError(msg)
    return float(value)


def _mapping(value: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        msg = f"{where}: expected a mapping, got {type(value).__name__}"
        raise SimulationError(msg)
    return value


def _color(value: Any, where: str) -> tuple[int, int, int]:
    if isinstance(value, str):
        text = value.strip().lstrip("#")
        if len(text) == 6 and all(c in "0123456789abcdefABCDEF" for c in text):
            return (int(text[0:2], 16), int(text[2:4], 16), int(text[4:6], 16))
    elif (
        isinstance(value, list | tuple)
        and len(value) == 3
        and all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 255 for c in value)
    ):
        return (int(value[0]), int(value[1]), int(value[2]))
    msg = f'{where}: expected a colour "#rrggbb" or [r, g, b] in 0..255, got {value!r}'
    raise SimulationError(msg)


def _keys(spec: Mapping[str, Any], known: set[str], where: str) -> None:
    unknown = set(spec) - known
    if unknown:
        msg = f"{where}: unknown keys {', '.join(sorted(unknown))} (known: {', '.join(sorted(known))})"
        raise SimulationError(msg)


def _look(spec: Mapping[str, Any]) -> SceneLook:
    obj = _mapping(spec.get("object", {}) or {}, "object")
    table = _mapping(spec.get("table", {}) or {}, "table")
    light = _mapping(spec.get("light", {}) or {}, "light")
    _keys(obj, {"color"}, "object")
    _keys(table, {"color"}, "table")
    _keys(light, {"direction", "intensity", "ambient"}, "light")
    direction = None
    if "direction" in light:
        d = _vec(light["direction"], "light.direction")
        if np.linalg.norm(d) < 1e-9:
            msg = f"light.direction: must not be zero, got {d.tolist()}"
            raise SimulationError(msg)
        direction = (float(d[0]), float(d[1]), float(d[2]))
    intensity = ambient = None
    if "intensity" in light:
        intensity = _number(light, "intensity", 1.0, "light")
        if intensity < 0:
            msg = f"light.intensity: must be ≥ 0, got {intensity}"
            raise SimulationError(msg)
    if "ambient" in light:
        ambient = _number(light, "ambient", 0.35, "light")
        if not 0 <= ambient <= 1:
            msg = f"light.ambient: must be in [0, 1], got {ambient}"
            raise SimulationError(msg)
    return SceneLook(
        object_rgb=_color(obj["color"], "object.color") if "color" in obj else None,
        table_rgb=_color(table["color"], "table.color") if "color" in table else None,
        light_dir=direction,
        light_intensity=intensity,
        ambient=ambient,
    )


def _distractor(spec: Any, k: int) -> Distractor:
    where = f"distractors[{k}]"
    d = _mapping(spec, where)
    kind = d.get("type")
    if kind == "box":
        _keys(d, {"type", "center", "size", "color"}, where)
        size = _vec(d.get("size"), f"{where}.size")
    elif kind == "cylinder":
        _keys(d, {"type", "center", "radius", "height", "color"}, where)
        r, h = _number(d, "radius", 0.0, where), _number(d, "height", 0.0, where)
        size = np.array([2 * r, 2 * r, h])
    else:
        msg = f"{where}.type: expected box or cylinder, got {kind!r}"
        raise SimulationError(msg)
    if np.any(size <= 0):
        msg = f"{where}: sizes must be positive, got {size.tolist()}"
        raise SimulationError(msg)
    if "color" not in d:
        msg = f"{where}: needs a 'color'"
        raise SimulationError(msg)
    return Distractor(
        str(kind),
        _vec(d.get("center"), f"{where}.center"),
        size,
        _color(d["color"], f"{where}.color"),
    )


_SHAPES = {"sheet": shapes.sheet, "beam": shapes.beam, "hat": shapes.hat}


def _shape(spec: Mapping[str, Any], base_dir: Path | None) -> Mesh:
    params = dict(_mapping(spec, "shape"))
    kind = params.pop("type", None)
    if kind == "mesh":
        if "path" not in params:
            msg = "shape: type mesh needs a 'path'"
            raise SimulationError(msg)
        p = Path(str(params.pop("path")))
        p = p if p.is_absolute() or base_dir is None else base_dir / p
        scale = params.pop("scale", 1.0)
        if params:
            msg = f"shape: unknown keys for type mesh: {', '.join(sorted(params))}"
            raise SimulationError(msg)
        return shapes.mesh_file(p, scale=float(scale))
    if kind not in _SHAPES:
        msg = f"shape.type: expected one of sheet, beam, hat, mesh, got {kind!r}"
        raise SimulationError(msg)
    if "resolution" in params:
        params["resolution"] = tuple(int(x) for x in params["resolution"])
    try:
        return _SHAPES[kind](**params)
    except TypeError as err:
        msg = f"shape: bad parameters for {kind}: {err}"
        raise SimulationError(msg) from err


def _gripper(spec: Any, k: int, rest_obj: Mesh) -> GripperSpec:
    where = f"grippers[{k}]"
    g = _mapping(spec, where)
    name = str(g.get("name", f"gripper{k}"))
    if "vertices" in g:
        ids = shapes.grip_by_ids(rest_obj, g["vertices"])
    elif "point" in g:
        ids = shapes.grip_by_point(
            rest_obj, _vec(g["point"], f"{where}.point"), _number(g, "radius", 0.03, where)
        )
    else:
        msg = f"{where}: give either 'point' (+ 'radius') or 'vertices'"
        raise SimulationError(msg)
    wps = []
    raw = g.get("waypoints", [])
    if not isinstance(raw, list) or not raw:
        msg = f"{where}.waypoints: expected a non-empty list"
        raise SimulationError(msg)
    for j, w in enumerate(raw):
        ww = _mapping(w, f"{where}.waypoints[{j}]")
        t = _number(ww, "t", 1.0, f"{where}.waypoints[{j}]")
        tr = _vec(ww.get("translate", [0, 0, 0]), f"{where}.waypoints[{j}].translate")
        rot = np.deg2rad(
            _vec(ww.get("rotate_deg", [0, 0, 0]), f"{where}.waypoints[{j}].rotate_deg")
        )
        wps.append(Waypoint(t, tr, rot))
    times = [w.t for w in wps]
    if times[0] <= 0 or times[-1] > 1 or np.any(np.diff(times) <= 0):
        msg = f"{where}.waypoints: times t must increase within (0, 1], got {times}"
        raise SimulationError(msg)
    return GripperSpec(name, ids, tuple(wps))


def parse_scenario(spec: Mapping[str, Any], base_dir: Path | None = None) -> Scenario:
    """Build a :class:`Scenario` from its mapping description (see the module docstring).

    Raises
    ------
    SimulationError
        Naming the offending key, on any malformed or inconsistent entry.
    """
    spec = _mapping(spec, "scenario")
    known = {"name", "frames", "fps", "shape", "lift", "camera", "grippers", "occluders"}
    known |= {"object", "table", "light", "distractors"}
    unknown = set(spec) - known
    if unknown:
        msg = f"unknown scenario keys: {', '.join(sorted(unknown))}"
        raise SimulationError(msg)
    if "shape" not in spec or "grippers" not in spec:
        msg = "a scenario needs 'shape' and 'grippers'"
        raise SimulationError(msg)
    obj = _shape(spec["shape"], base_dir)
    lift = _number(spec, "lift", 0.003, "scenario")
    rest = obj.transformed(np.eye(3), (0.0, 0.0, lift))
    if not isinstance(spec["grippers"], list) or not spec["grippers"]:
        msg = "grippers: expected a non-empty list"
        raise SimulationError(msg)
    grippers = tuple(_gripper(g, k, obj) for k, g in enumerate(spec["grippers"]))
    names = [g.name for g in grippers]
    if len(set(names)) != len(names):
        msg = f"grippers: names must be unique, got {names}"
        raise SimulationError(msg)
    cam = _mapping(spec.get("camera", {}), "camera")
    dist = _number(cam, "distance", 0.55, "camera")
    elev = np.deg2rad(_number(cam, "elevation_deg", 55.0, "camera"))
    azim = np.deg2rad(_number(cam, "azimuth_deg", 0.0, "camera"))
    target = _vec(cam.get("target", [0.0, 0.0, 0.02]), "camera.target")
    if dist <= 0.1 or not 0 < elev < np.pi / 2:
        msg = (
            f"camera: distance must be > 0.1 m and elevation in (0, 90) degrees, got {dist}, {elev}"
        )
        raise SimulationError(msg)
    eye = target + dist * np.array(
        [np.sin(azim) * np.cos(elev), -np.cos(azim) * np.cos(elev), np.sin(elev)]
    )
    occluders = []
    for k, o in enumerate(spec.get("occluders", []) or []):
        oo = _mapping(o, f"occluders[{k}]")
        attach = oo.get("attach")
        if attach is not None and attach not in names:
            msg = f"occluders[{k}].attach: no gripper named {attach!r} (have {names})"
            raise SimulationError(msg)
        size = _vec(oo.get("size"), f"occluders[{k}].size")
        if np.any(size <= 0):
            msg = f"occluders[{k}].size: must be positive, got {size.tolist()}"
            raise SimulationError(msg)
        occluders.append(Occluder(_vec(oo.get("center"), f"occluders[{k}].center"), size, attach))
    raw_distractors = spec.get("distractors", []) or []
    if not isinstance(raw_distractors, list):
        msg = "distractors: expected a list"
        raise SimulationError(msg)
    distractors = tuple(_distractor(d, k) for k, d in enumerate(raw_distractors))
    frames = int(_number(spec, "frames", 40, "scenario"))
    fps = _number(spec, "fps", 30.0, "scenario")
    if frames < 2 or fps <= 0:
        msg = f"frames must be ≥ 2 and fps > 0, got {frames}, {fps}"
        raise SimulationError(msg)
    return Scenario(
        name=str(spec.get("name", "custom")),
        rest=rest,
        grippers=grippers,
        camera_pose=look_at(eye, target),
        occluders=tuple(occluders),
        frames=frames,
        fps=fps,
        look=_look(spec),
        distractors=distractors,
    )


def load_scenario(name_or_path: str | os.PathLike[str]) -> Scenario:
    """Load a built-in scenario by name (:data:`SCENARIOS`) or a scenario YAML file.

    Raises
    ------
    ConfigError
        If the name is unknown, the file is missing or not YAML, or its content is invalid;
        the message names the file (and the key).
    """
    import yaml

    key = str(name_or_path)
    if key in SCENARIOS:
        return parse_scenario({"name": key, **SCENARIOS[key]})
    path = Path(key)
    if path.suffix.lower() not in (".yaml", ".yml"):
        msg = f"{key}: not a built-in scenario ({', '.join(SCENARIOS)}) nor a .yaml file"
        raise ConfigError(msg)
    if not path.is_file():
        msg = f"{path}: no such scenario file"
        raise ConfigError(msg)
    try:
        spec = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        msg = f"{path}: cannot read scenario YAML: {str(err).splitlines()[0]}"
        raise ConfigError(msg) from err
    try:
        if not isinstance(spec, Mapping):
            msg = "expected a mapping at the top level"
            raise SimulationError(msg)
        return parse_scenario({"name": path.stem, **spec}, base_dir=path.parent)
    except TcmapError as err:
        msg = f"{path}: {err}"
        raise ConfigError(msg) from err


#: Built-in scenarios (same schema as the YAML files).
SCENARIOS: dict[str, dict[str, Any]] = {
    # A 30 × 20 cm sheet (3 mm camber) held at the middle of its short edges, which move 3.5 cm
    # towards each other, rise 2.5 cm and roll upwards by 40°: the sheet arches into an 11 cm
    # bridge. Edge strain: mean 0.3 %, max 1.5 % at the end (≤ 4 % while it buckles).
    "sheet-bend": {
        "shape": {"type": "sheet", "width": 0.3, "height": 0.2, "spacing": 0.011, "camber": 0.003},
        "camera": {"distance": 0.5, "elevation_deg": 55.0, "target": [0.0, 0.0, 0.03]},
        "grippers": [
            {
                "name": "left",
                "point": [-0.15, 0.0, 0.0],
                "radius": 0.035,
                "waypoints": [
                    {"t": 1.0, "translate": [0.035, 0.0, 0.025], "rotate_deg": [0, -40, 0]},
                ],
            },
            {
                "name": "right",
                "point": [0.15, 0.0, 0.0],
                "radius": 0.035,
                "waypoints": [
                    {"t": 1.0, "translate": [-0.035, 0.0, 0.025], "rotate_deg": [0, 40, 0]},
                ],
            },
        ],
    },
    # A 28 cm disk with a 4 cm central bump, lifted at two opposite points of the brim, which
    # come inwards and tilt up: the brim folds like a taco around the crown.
    "hat-lift": {
        "shape": {"type": "hat", "radius": 0.14, "bump_height": 0.04, "bump_radius": 0.06},
        "camera": {"distance": 0.5, "elevation_deg": 60.0, "target": [0.0, 0.0, 0.04]},
        "grippers": [
            {
                "name": "left",
                "point": [-0.14, 0.0, 0.0],
                "radius": 0.03,
                "waypoints": [
                    {"t": 0.5, "translate": [0.01, 0.0, 0.04], "rotate_deg": [0, -15, 0]},
                    {"t": 1.0, "translate": [0.035, 0.0, 0.06], "rotate_deg": [0, -45, 0]},
                ],
            },
            {
                "name": "right",
                "point": [0.14, 0.0, 0.0],
                "radius": 0.03,
                "waypoints": [
                    {"t": 0.5, "translate": [-0.01, 0.0, 0.02], "rotate_deg": [0, 10, 0]},
                    {"t": 1.0, "translate": [-0.035, 0.0, 0.05], "rotate_deg": [0, 40, 0]},
                ],
            },
        ],
    },
    # A 36 × 6 × 5 cm foam beam held at both ends (3 cm of each end), which move apart by
    # 3.15 cm each (17.5 % longer overall) while rising 2 cm and twisting 10° in opposite senses.
    # The handles are rigid, so the 30 cm between them takes all the stretch: its axial edges end
    # 17–21 % longer (mean 20.8 %), with an unchanged cross-section (ARAP has no Poisson effect).
    "beam-stretch": {
        "shape": {"type": "beam", "length": 0.36, "width": 0.06, "height": 0.05, "spacing": 0.015},
        "camera": {"distance": 0.45, "elevation_deg": 50.0, "target": [0.0, 0.0, 0.04]},
        "grippers": [
            {
                "name": "left",
                "point": [-0.18, 0.0, 0.025],
                "radius": 0.045,
                "waypoints": [
                    {"t": 1.0, "translate": [-0.0315, 0.0, 0.02], "rotate_deg": [-10, 0, 0]}
                ],
            },
            {
                "name": "right",
                "point": [0.18, 0.0, 0.025],
                "radius": 0.045,
                "waypoints": [
                    {"t": 1.0, "translate": [0.0315, 0.0, 0.02], "rotate_deg": [10, 0, 0]}
                ],
            },
        ],
    },
}
