"""Simulated 640×480 scenes unlike the defaults: saturated tables, distractors, shading.

Each scene is a scenario mapping for :func:`tcmap_cli.sim.parse_scenario`. The tables (green
felt, wood) have CIELAB chroma ≥ 20 and cover at least four times the object's pixels.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np

GREEN = "#456d50"  # green felt, chroma ≈ 24
WOOD = "#a57346"  # wood, chroma ≈ 36


def _box(center: list[float], size: list[float], color: str) -> dict[str, Any]:
    """A static box distractor (world frame, m; the table is z = 0)."""
    return {"type": "box", "center": center, "size": size, "color": color}


def _cylinder(center: list[float], radius: float, height: float, color: str) -> dict[str, Any]:
    """A static upright cylinder distractor (world frame, m; ``center`` is the solid's centre)."""
    return {"type": "cylinder", "center": center, "radius": radius, "height": height,
            "color": color}  # fmt: skip


def _camera(
    distance: float, elevation: float, azimuth: float, target: list[float]
) -> dict[str, Any]:
    """A camera looking at ``target`` (world frame, m) from ``distance`` m, angles in degrees."""
    return {"distance": distance, "elevation_deg": elevation, "azimuth_deg": azimuth,
            "target": target}  # fmt: skip


def _two_grippers(half: float, lift: float = 0.02) -> list[dict[str, Any]]:
    return [
        {
            "name": "left",
            "point": [-half, 0.0, 0.0],
            "radius": 0.03,
            "waypoints": [{"t": 1.0, "translate": [0.02, 0.0, lift], "rotate_deg": [0, -25, 0]}],
        },
        {
            "name": "right",
            "point": [half, 0.0, 0.0],
            "radius": 0.03,
            "waypoints": [{"t": 1.0, "translate": [-0.02, 0.0, lift], "rotate_deg": [0, 25, 0]}],
        },
    ]


def _held_still(name: str, x: float) -> dict[str, Any]:
    """A gripper at ``x`` (m) that holds the object where it lies for the whole recording."""
    return {"name": name, "point": [x, 0.0, 0.0], "radius": 0.03,
            "waypoints": [{"t": 1.0, "translate": [0.0, 0.0, 0.0]}]}  # fmt: skip


SCENES: dict[str, dict[str, Any]] = {
    # An orange sheet held 4 cm above green felt.
    "green-sheet": {
        "shape": {"type": "sheet", "width": 0.2, "height": 0.14, "spacing": 0.012},
        "lift": 0.04,
        "camera": {"distance": 0.6, "elevation_deg": 55.0, "target": [0.0, 0.0, 0.03]},
        "object": {"color": "#eb5014"},
        "table": {"color": GREEN},
        "grippers": _two_grippers(0.1),
    },
    # An orange hat on wood: hues only ~20° apart, told apart by chroma.
    "wood-hat": {
        "shape": {"type": "hat", "radius": 0.1, "bump_height": 0.03, "bump_radius": 0.045},
        "lift": 0.03,
        "camera": {"distance": 0.6, "elevation_deg": 60.0, "target": [0.0, 0.0, 0.03]},
        "object": {"color": "#e0501e"},
        "table": {"color": WOOD},
        "grippers": _two_grippers(0.1),
    },
    # A red beam with a static blue box beside it, on green felt.
    "green-beam-distractor": {
        "shape": {"type": "beam", "length": 0.26, "width": 0.05, "height": 0.04, "spacing": 0.015},
        "lift": 0.04,
        "camera": {"distance": 0.6, "elevation_deg": 55.0, "target": [0.0, 0.0, 0.03]},
        "object": {"color": "#c8283c"},
        "table": {"color": GREEN},
        "distractors": [
            _box([0.06, 0.12, 0.03], [0.06, 0.06, 0.06], "#2050c0"),
        ],
        "grippers": _two_grippers(0.13),
    },
    # A blue sheet in the lower-left corner of the image, on wood, with a yellow cylinder.
    "wood-offcentre": {
        "shape": {"type": "sheet", "width": 0.16, "height": 0.12, "spacing": 0.012},
        "lift": 0.03,
        "camera": {"distance": 0.6, "elevation_deg": 60.0, "target": [0.2, 0.12, 0.0]},
        "object": {"color": "#2864c8"},
        "table": {"color": WOOD},
        "distractors": [
            _cylinder([0.3, 0.2, 0.04], 0.025, 0.08, "#dcc81e"),
        ],
        "grippers": _two_grippers(0.08),
    },
    # A magenta hat lit from the side with little ambient light: its crown is strongly shaded.
    "green-shaded-hat": {
        "shape": {"type": "hat", "radius": 0.11, "bump_height": 0.05, "bump_radius": 0.05},
        "lift": 0.03,
        "camera": {"distance": 0.6, "elevation_deg": 60.0, "target": [0.0, 0.0, 0.03]},
        "object": {"color": "#c83c96"},
        "table": {"color": "#3c7850"},  # a brighter felt: chroma ≈ 28 under this light
        "light": {"direction": [1.0, 0.0, 0.8], "intensity": 1.25, "ambient": 0.1},
        "grippers": _two_grippers(0.11),
    },
    # An orange square cloth on wood, lit from the side, with a green box distractor.
    "wood-square-shaded": {
        "shape": {"type": "sheet", "width": 0.15, "height": 0.15, "spacing": 0.01},
        "lift": 0.05,
        "camera": {"distance": 0.55, "elevation_deg": 50.0, "target": [0.0, 0.0, 0.03]},
        "object": {"color": "#f06414"},
        "table": {"color": WOOD},
        "light": {"direction": [-1.0, -0.3, 0.4], "intensity": 1.8, "ambient": 0.2},
        "distractors": [
            _box([-0.14, 0.08, 0.025], [0.05, 0.05, 0.05], "#28a03c"),
        ],
        "grippers": _two_grippers(0.075),
    },
}


def _plain_scene(obj: str, table: str, **extra: Any) -> dict[str, Any]:
    """A 26 × 18 cm sheet lying on a table, seen at 55°; ``extra`` overrides or adds keys."""
    return {
        "shape": {"type": "sheet", "width": 0.26, "height": 0.18, "spacing": 0.011},
        "camera": {"distance": 0.55, "elevation_deg": 55.0, "target": [0.0, 0.0, 0.03]},
        "object": {"color": obj},
        "table": {"color": table},
        "grippers": _two_grippers(0.13),
        **extra,
    }


def _hat_scene(
    obj: str, table: str, radius: float, bump_height: float, bump_radius: float, **extra: Any
) -> dict[str, Any]:
    """:func:`_plain_scene` with a hat held at its brim's two ends instead of the sheet."""
    shape = {"type": "hat", "radius": radius, "bump_height": bump_height,
             "bump_radius": bump_radius}  # fmt: skip
    return _plain_scene(obj, table, shape=shape, grippers=_two_grippers(radius), **extra)


#: Scenes the plain colour test cannot separate: objects without chroma, and a dim scene whose
#: object and table are only ≈ 24 ΔE apart.
PLAIN_SCENES: dict[str, dict[str, Any]] = {
    # A white sheet on a dark grey table.
    "white-on-dark": _plain_scene("#e6e6e0", "#3a3a3c"),
    # A black hat held above a wood table (the only saturated colour is the table's).
    "black-on-wood": _hat_scene("#2a2a2e", "#b08050", 0.12, 0.04, 0.05, lift=0.03),
    # A yellow cloth on a dark brown table under dim light.
    "dim-yellow": _plain_scene(
        "#d2be28",
        "#785a3c",
        light={"direction": [0.3, -1.0, 0.5], "intensity": 0.6, "ambient": 0.15},
    ),
    # A light grey sheet on a darker grey table: 16 L* apart, no chroma at all.
    "grey-on-grey": _plain_scene("#9a9a9a", "#6e6e70"),
}

#: Scenes where size decides between the object and a distractor of another colour.
SIZE_SCENES: dict[str, dict[str, Any]] = {
    # An orange sheet lying flat on wood with a blue 26 × 12 × 12 cm box standing behind it: the
    # box's image is smaller than the sheet's, but it stands off the table (the sheet lies on
    # it), and the on-plane fraction once halved the sheet's score, so the box was chosen.
    "wood-sheet-big-box": _plain_scene(
        "#e6641e",
        WOOD,
        distractors=[_box([0.0, 0.22, 0.06], [0.26, 0.12, 0.12], "#2050c0")],
    ),
    # The same with a larger box of the sheet's own colour: one colour, two separate regions
    # of similar size; the larger (the box) is taken, and the choice says it is in doubt.
    "wood-sheet-same-colour-box": _plain_scene(
        "#e6641e",
        WOOD,
        distractors=[_box([0.0, 0.26, 0.08], [0.36, 0.18, 0.16], "#e6641e")],
    ),
    # A 14 × 10 cm sheet beside a blue 26 × 12 × 12 cm box: the box scores 2.7× the sheet, is
    # chosen and raises no doubt; it stands still while the sheet bends.
    "wood-small-sheet-big-box": _plain_scene(
        "#e6641e",
        WOOD,
        shape={"type": "sheet", "width": 0.14, "height": 0.1, "spacing": 0.008},
        grippers=_two_grippers(0.07),
        distractors=[_box([0.0, 0.2, 0.06], [0.26, 0.12, 0.12], "#2050c0")],
    ),
}

#: Scenes whose views defeat the depth sensor on part of the object.
VIEW_SCENES: dict[str, dict[str, Any]] = {
    # The plain orange sheet seen at 15° elevation: as it bends, its surface turns to a grazing
    # angle and the sensor loses depth on most of it; the mesh keeps a small piece (mask
    # coverage 0.85 → 0.01) and the map error rises to 0.38 √area.
    "grazing-sheet": _plain_scene(
        "#e6641e",
        "#646e78",
        camera={"distance": 0.6, "elevation_deg": 15.0, "target": [0.0, 0.0, 0.03]},
    ),
}

#: Scenes whose mask holds more than the object.
MERGE_SCENES: dict[str, dict[str, Any]] = {
    # A 6 cm box of the sheet's own colour touching its far edge: the mask and the mesh take
    # it in with the sheet (one region), so the retrieved surface is larger than the target
    # (1.04× its area; at most 0.97 on correct runs) and the map error 0.076 √area.
    "touching-same-colour-box": _plain_scene(
        "#e6641e",
        "#646e78",
        distractors=[_box([0.05, 0.125, 0.03], [0.06, 0.06, 0.06], "#e6641e")],
    ),
}

#: Scenes whose object's plain colour test floods the table: the object is inside the table's
#: test (14–23 ΔE apart in a*b*), so peeling took its pixels with the table's, or its own test
#: takes the table in while a small distractor is object-like.
NEAR_SCENES: dict[str, dict[str, Any]] = {
    # An olive sheet on green felt with a small brown box: the box was chosen, silently (map
    # error 0.32 √area, no warning).
    "olive-on-green": _plain_scene(
        "#677827",
        "#5e884a",
        distractors=[_box([0.14, 0.2, 0.022], [0.044, 0.044, 0.044], "#904f47")],
    ),
    # A dark plum sheet on a mauve table (15 apart in a*b*, 35 in L*): refused.
    "plum-on-mauve": _plain_scene("#5a1e32", "#a8779c"),
    # A blue beam on a purple table, its faces shaded apart: refused.
    "blue-beam-on-purple": _plain_scene(
        "#2b67ae",
        "#4e376a",
        shape={"type": "beam", "length": 0.26, "width": 0.05, "height": 0.04, "spacing": 0.015},
        lift=0.02,
    ),
    # A green sheet on a teal-grey table with two small boxes: the sheet's colour floods the
    # table (its test is background-like) while the boxes are object-like, so the fitted test
    # was never tried and a box was chosen (with a warning that it never moved).
    "green-on-teal-grey": _plain_scene(
        "#198060",
        "#72a5ae",
        distractors=[
            _box([0.2, 0.16, 0.02], [0.04, 0.04, 0.04], "#8a5a4b"),
            _box([-0.2, 0.16, 0.02], [0.04, 0.04, 0.04], "#c201c9"),
        ],
    ),
    # A dark blue hat on a grey-green table with a small green cylinder: the hat's test floods
    # the table, and its own pixels' mode is under a tenth of the table's in the distances to
    # its colour; the cylinder was chosen, silently (map error 0.19 √area).
    "blue-hat-on-grey-green": _hat_scene(
        "#253f59",
        "#657769",
        0.1,
        0.03,
        0.04,
        lift=0.02,
        distractors=[_cylinder([0.17, 0.1, 0.025], 0.025, 0.05, "#6ddd4a")],
    ),
}

#: Close views (the camera 32–38 cm away): the object fills a third of the image, an occluder
#: crosses it or the view, a distractor is cut by the image border.
CLOSE_SCENES: dict[str, dict[str, Any]] = {
    # A green sheet held 2.8 cm over a grey table, a dark olive box cut by the image's left
    # border: the sheet covers 41 % of the pixels (then over the object-like limit), RANSAC's
    # largest plane ran through it and a band of far table (the sheet made half of that plane
    # and was called background), and the box was chosen.
    "lifted-sheet-close": _plain_scene(
        "#94df24",
        "#a89d8e",
        shape={"type": "sheet", "width": 0.186, "height": 0.199, "spacing": 0.011},
        grippers=_two_grippers(0.093),
        lift=0.028,
        camera=_camera(0.317, 55.0, 0.0, [-0.025, 0.006, 0.03]),
        distractors=[_box([-0.195, -0.035, 0.025], [0.049, 0.049, 0.049], "#3f4e20")],
    ),
    # A light blue beam with a dark grey bar held 9 cm over it, across it: the beam's plain test
    # (chroma 25) took the bar in, the mask was not compact, and the bar was chosen.
    "grey-bar-over-beam": _plain_scene(
        "#6e96c9",
        "#a07749",
        shape={"type": "beam", "length": 0.297, "width": 0.05, "height": 0.04, "spacing": 0.015},
        grippers=_two_grippers(0.149),
        lift=0.035,
        camera=_camera(0.344, 48.8, -23.4, [-0.008, -0.014, 0.03]),
        light={"intensity": 0.805, "ambient": 0.44},
        occluders=[{"center": [-0.023, 0.0, 0.091], "size": [0.04, 0.3, 0.01]}],
    ),
    # A plum sheet on a blue table, a bar 10 cm over it running across the whole view: the bar
    # scored more than the sheet it cut in two.
    "bar-across-view": _plain_scene(
        "#693f6d",
        "#424e84",
        shape={"type": "sheet", "width": 0.211, "height": 0.142, "spacing": 0.011},
        grippers=_two_grippers(0.106),
        lift=0.006,
        camera=_camera(0.382, 67.9, 23.4, [0.002, 0.006, 0.03]),
        light={"intensity": 0.806, "ambient": 0.312},
        occluders=[{"center": [0.048, 0.0, 0.101], "size": [0.04, 0.3, 0.01], "attach": "right"}],
        distractors=[_cylinder([-0.14, -0.106, 0.021], 0.021, 0.042, "#2b573c")],
    ),
}


#: Grey or dark objects beside a small saturated distractor: colour and shape chose the
#: distractor; the frames after the first show which one moves. Ten frames a second, so the
#: few frames of a test recording span half a second of the grippers' motion.
def _moving_scene(obj: str, table: str, distractor: dict[str, Any]) -> dict[str, Any]:
    """:func:`_plain_scene` lifted 3 cm, ten frames a second, with one distractor beside it."""
    return _plain_scene(obj, table, fps=10.0, lift=0.03, distractors=[distractor])


MOTION_SCENES: dict[str, dict[str, Any]] = {
    # A grey cloth on wood, a red box beside it.
    "grey-cloth-red-box": _moving_scene(
        "#9a9a96", WOOD, _box([0.07, 0.16, 0.025], [0.05, 0.05, 0.05], "#c8283c")
    ),
    # A dark slate sheet on green felt, a yellow cylinder beside it.
    "dark-sheet-yellow-cylinder": _moving_scene(
        "#34383c", GREEN, _cylinder([-0.18, 0.1, 0.03], 0.025, 0.06, "#dcc81e")
    ),
    # A brown cloth on dark green felt, a green box beside it: too grey to be peeled by chroma,
    # too close to the felt in lightness for a grey candidate of its own.
    "brown-cloth-dark-felt": _moving_scene(
        "#594231", "#263228", _box([-0.2, 0.1, 0.025], [0.05, 0.05, 0.05], "#68d47d")
    ),
    # A small orange sheet beside a large blue box that outscores it by size.
    "small-sheet-big-box-moving": {**SIZE_SCENES["wood-small-sheet-big-box"], "fps": 10.0},
    # A red beam beside a static blue box: the first choice, the beam, moves and stays chosen.
    "beam-beside-box-moving": {**SCENES["green-beam-distractor"], "fps": 10.0},
}
# The grey cloth again, but the grippers hold still: nothing moves, the box stays chosen.
MOTION_SCENES["grey-cloth-red-box-still"] = {
    **MOTION_SCENES["grey-cloth-red-box"],
    "grippers": [_held_still("left", -0.13)],
}

#: Frames per simulated scene recording (few: the tests look at the choice and a short map).
SCENE_FRAMES = 6


@functools.cache
def simulated_scene(name: str, base: Path) -> Path:
    """Folder with ``recording.mcap``, ``groundtruth.npz`` and ``target.ply`` of scene ``name``.

    Simulated once per test session (``base`` is the session's temporary folder).
    """
    from tcmap_cli.sim import parse_scenario, write_simulation

    out = base / "scenes" / name
    scenes = (SCENES, PLAIN_SCENES, SIZE_SCENES, VIEW_SCENES, MERGE_SCENES, NEAR_SCENES,
              CLOSE_SCENES, MOTION_SCENES)  # fmt: skip
    scene = {k: v for group in scenes for k, v in group.items()}[name]
    write_simulation(out, parse_scenario({"name": name, **scene}), seed=1, frames=SCENE_FRAMES)
    return out


def first_frame(folder: Path) -> tuple[Any, np.ndarray]:
    """The first decoded frame of a scene recording and the simulator's object mask (H, W)."""
    from tcmap_cli.io import open_recording

    with open_recording(folder / "recording.mcap") as rec:
        frame = next(iter(rec.frames()))
    with np.load(folder / "groundtruth.npz") as gt:
        mask = gt["masks"][0]
    return frame, mask
