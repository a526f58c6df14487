"""The built-in scenarios: ``tcmap simulate NAME`` and ``tcmap control --sim NAME``.

Plain mappings in the scenario schema (:mod:`tcmap_cli.sim.scenario`, the same as the YAML
files); :func:`~tcmap_cli.sim.scenario.load_scenario` parses them by name.
"""

from __future__ import annotations

from typing import Any

__all__ = ["SCENARIOS"]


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
