"""Scenarios: a rest shape on a table, grippers with trajectories, a camera and occluders.

A scenario is described by a plain mapping (the same schema for the built-in scenarios and for
YAML files, see :data:`SCENARIOS` and the README). World frame: the table is the plane z = 0,
z up; the object's rest shape is placed ``lift`` metres above the table, and the table stops it:
no free vertex goes below :attr:`Scenario.floor` (frictionless contact,
:mod:`tcmap_cli.sim.contact`). Gripper motions are
given as waypoints at normalised times ``t`` in (0, 1] (0 = first frame at rest, 1 = last frame =
target): a translation (metres, world) and a rotation (degrees, world axis·angle) of the
gripper about the centroid of the vertices it holds. Between waypoints poses follow a
minimum-jerk profile (zero velocity and acceleration at every waypoint), so the motion is smooth.

Schema (mapping, all keys optional except ``shape`` and ``grippers``)::

    name: str
    frames: int (default 40), fps: float (default 30)
    shape: {type: sheet|beam|hat|mesh, <keyword arguments of tcmap_cli.sim.shapes.<type>>}
           (type mesh: path — relative to the YAML file — and scale)
    lift: float ≥ 0, metres above the table (default 0.003: the object lies on the table)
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
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.errors import ConfigError, SimulationError, TcmapError
from tcmap_cli.io.config import ConfigNode, load_yaml
from tcmap_cli.mesh import Mesh
from tcmap_cli.sim import shapes
from tcmap_cli.sim.arap import rigid_transform
from tcmap_cli.sim.builtin import SCENARIOS
from tcmap_cli.sim.camera import look_at
from tcmap_cli.sim.render import RenderOptions

__all__ = [
    "SCENARIOS",
    "TABLE_CLEARANCE",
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


#: Metres: the height above the table (z = 0) at which the object's vertices meet it, the default
#: ``lift``. A sheet's mesh is its mid-surface (3 mm is half the thickness of a 6 mm sheet), and
#: the renderer needs the gap to tell the object from the table: an object pressed flat on the
#: table at z = 0 would be coplanar with it. A closed surface (the beam) lies with its lowest
#: face at this height, as it rests.
TABLE_CLEARANCE = 0.003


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

    @property
    def floor(self) -> float:
        """World z (metres) below which no free vertex of the object goes: the table as it meets it.

        :data:`TABLE_CLEARANCE`, or the rest shape's lowest height if it is placed lower (a
        ``lift`` under 3 mm: the object lies on the table at rest), never below the table.
        """
        low = float(self.rest.vertices[:, 2].min())
        return min(max(low, 0.0), TABLE_CLEARANCE)

    def transforms(self, s: float) -> NDArray[np.float64]:
        """(G, 4, 4) gripper transforms at normalised time ``s`` (world frame, relative to rest)."""
        v = self.rest.vertices
        return np.stack([g.transform(s, v[g.vertex_ids].mean(axis=0)) for g in self.grippers])


def _color(node: ConfigNode, name: str) -> tuple[int, int, int]:
    value = node.get(name)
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
    raise node.err(name, f'expected a colour "#rrggbb" or [r, g, b] in 0..255, got {value!r}')


def _look(top: ConfigNode) -> SceneLook:
    obj, table, light = top.child("object", {}), top.child("table", {}), top.child("light", {})
    object_rgb = _color(obj, "color") if obj.has("color") else None
    table_rgb = _color(table, "color") if table.has("color") else None
    direction = intensity = ambient = None
    if light.has("direction"):
        d = light.vec("direction", 3)
        if np.linalg.norm(d) < 1e-9:
            raise light.err("direction", f"must not be zero, got {d.tolist()}")
        direction = (float(d[0]), float(d[1]), float(d[2]))
    if light.has("intensity"):
        intensity = light.num("intensity")
        if intensity < 0:
            raise light.err("intensity", f"must be ≥ 0, got {intensity}")
    if light.has("ambient"):
        ambient = light.num("ambient")
        if not 0 <= ambient <= 1:
            raise light.err("ambient", f"must be in [0, 1], got {ambient}")
    for node in (obj, table, light):
        node.done()
    return SceneLook(object_rgb, table_rgb, direction, intensity, ambient)


def _distractor(d: ConfigNode) -> Distractor:
    kind = d.get("type", None)
    if kind == "box":
        size = d.vec("size", 3)
    elif kind == "cylinder":
        r, h = d.num("radius"), d.num("height")
        size = np.array([2 * r, 2 * r, h])
    else:
        raise d.err("type", f"expected box or cylinder, got {kind!r}")
    if np.any(size <= 0):
        raise d.fail(f"sizes must be positive, got {size.tolist()}")
    if not d.has("color"):
        raise d.fail("needs a 'color'")
    out = Distractor(str(kind), d.vec("center", 3), size, _color(d, "color"))
    d.done()
    return out


_SHAPES: dict[str, Callable[..., Mesh]] = {
    "sheet": shapes.sheet,
    "beam": shapes.beam,
    "hat": shapes.hat,
}
#: Bounds that keep a scenario's mesh to a size the simulator handles (≈ 10⁵ vertices at most).
_MIN_SPACING_M = 0.002
_MAX_RESOLUTION = 400


def _shape(node: ConfigNode, base_dir: Path | None) -> Mesh:
    import inspect

    kind = node.get("type", None)
    if not isinstance(kind, str):
        raise node.err("type", f"expected one of sheet, beam, hat, mesh, got {kind!r}")
    if kind == "mesh":
        p = Path(node.string("path"))
        p = p if p.is_absolute() or base_dir is None else base_dir / p
        scale = node.num("scale", 1.0, gt=0)
        node.done()
        return shapes.mesh_file(p, scale=scale)
    if kind not in _SHAPES:
        raise node.err("type", f"expected one of sheet, beam, hat, mesh, got {kind!r}")
    params: dict[str, Any] = {}
    for name, param in inspect.signature(_SHAPES[kind]).parameters.items():
        if not node.has(name):
            continue
        if name == "resolution":
            res = node.get(name)
            ok = isinstance(res, list) and len(res) == 2
            if not ok or not all(
                isinstance(x, int) and not isinstance(x, bool) and 2 <= x <= _MAX_RESOLUTION
                for x in res
            ):
                raise node.err(name, f"must be two integers in 2..{_MAX_RESOLUTION}, got {res!r}")
            params[name] = (res[0], res[1])
        elif name == "spacing":
            params[name] = node.num(name, param.default, ge=_MIN_SPACING_M)
        else:
            params[name] = node.num(name, param.default)
    try:
        node.done()
    except SimulationError as err:
        raise SimulationError(f"{err} (bad parameters for {kind})") from None
    return _SHAPES[kind](**params)


def _gripper(g: ConfigNode, k: int, rest_obj: Mesh) -> GripperSpec:
    name = g.string("name", f"gripper{k}")
    try:
        if g.has("vertices"):
            ids = shapes.grip_by_ids(rest_obj, g.get("vertices"))
        elif g.has("point"):
            ids = shapes.grip_by_point(rest_obj, g.vec("point", 3), g.num("radius", 0.03))
        else:
            raise g.fail("give either 'point' (+ 'radius') or 'vertices'")
    except SimulationError as err:
        if str(err).startswith(g.key):
            raise
        raise g.fail(str(err)) from None
    wps = []
    for w in g.children("waypoints", nonempty=True):
        t = w.num("t", 1.0)
        tr = w.vec("translate", 3, [0, 0, 0])
        rot = np.deg2rad(w.vec("rotate_deg", 3, [0, 0, 0]))
        w.done()
        wps.append(Waypoint(t, tr, rot))
    times = [w.t for w in wps]
    if times[0] <= 0 or times[-1] > 1 or np.any(np.diff(times) <= 0):
        raise g.err("waypoints", f"times t must increase within (0, 1], got {times}")
    g.done()
    return GripperSpec(name, ids, tuple(wps))


def _camera_pose(cam: ConfigNode) -> NDArray[np.float64]:
    dist = cam.num("distance", 0.55)
    elev = np.deg2rad(cam.num("elevation_deg", 55.0))
    azim = np.deg2rad(cam.num("azimuth_deg", 0.0))
    target = cam.vec("target", 3, [0.0, 0.0, 0.02])
    cam.done()
    if dist <= 0.1 or not 0 < elev < np.pi / 2:
        raise cam.fail(
            f"distance must be > 0.1 m and elevation in (0, 90) degrees, got {dist}, {elev}"
        )
    eye = target + dist * np.array(
        [np.sin(azim) * np.cos(elev), -np.cos(azim) * np.cos(elev), np.sin(elev)]
    )
    return look_at(eye, target)


def parse_scenario(
    spec: Mapping[str, Any], base_dir: Path | None = None, *, file: Path | None = None
) -> Scenario:
    """Build a :class:`Scenario` from its mapping description (see the module docstring).

    Every mapping is read strictly (:class:`~tcmap_cli.io.config.ConfigNode`): an unknown key
    at any level is an error, with a suggestion for a near-miss (``radus`` → ``radius``).

    Raises
    ------
    SimulationError
        Naming the offending key (and ``file``, when given), on any malformed, unknown or
        inconsistent entry.
    """
    top = ConfigNode(file, "", dict(spec) if isinstance(spec, Mapping) else spec, SimulationError)
    if not top.has("shape") or not top.has("grippers"):
        raise top.fail("a scenario needs 'shape' and 'grippers'")
    obj = _shape(top.child("shape"), base_dir)
    lift = top.num("lift", TABLE_CLEARANCE, ge=0)
    rest = obj.transformed(np.eye(3), (0.0, 0.0, lift))
    grippers = tuple(
        _gripper(g, k, obj) for k, g in enumerate(top.children("grippers", nonempty=True))
    )
    names = [g.name for g in grippers]
    if len(set(names)) != len(names):
        raise top.err("grippers", f"names must be unique, got {names}")
    camera_pose = _camera_pose(top.child("camera", {}))
    occluders = []
    for o in top.children("occluders", []):
        attach = o.get("attach", None)
        if attach is not None and attach not in names:
            raise o.err("attach", f"no gripper named {attach!r} (have {names})")
        size = o.vec("size", 3)
        if np.any(size <= 0):
            raise o.err("size", f"must be positive, got {size.tolist()}")
        occluders.append(Occluder(o.vec("center", 3), size, attach))
        o.done()
    distractors = tuple(_distractor(d) for d in top.children("distractors", []))
    frames = top.integer("frames", 40)
    fps = top.num("fps", 30.0)
    if not 2 <= frames <= 100_000 or fps <= 0:
        raise top.fail(f"frames must be ≥ 2 (at most 100000) and fps > 0, got {frames}, {fps}")
    look = _look(top)
    name = top.string("name", "custom")
    top.done()
    return Scenario(
        name=name,
        rest=rest,
        grippers=grippers,
        camera_pose=camera_pose,
        occluders=tuple(occluders),
        frames=frames,
        fps=fps,
        look=look,
        distractors=distractors,
    )


def load_scenario(name_or_path: str | os.PathLike[str]) -> Scenario:
    """Load a built-in scenario by name (:data:`SCENARIOS`) or a scenario YAML file.

    Raises
    ------
    ConfigError
        If the name is unknown, the file is missing, not UTF-8 or not YAML (with the line and
        column), or its content is invalid; the message names the file and the key.
    """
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
    spec = load_yaml(path, "scenario")
    try:
        return parse_scenario({"name": path.stem, **spec}, base_dir=path.parent, file=path)
    except TcmapError as err:
        text = str(err)
        msg = text if text.startswith(f"{path}: ") else f"{path}: {text}"
        raise ConfigError(msg) from err
