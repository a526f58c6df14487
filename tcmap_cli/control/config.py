"""``irb120.yaml``: the robots, their safety limits and the control options, validated.

The robot side (``robots``, ``safety``) is :mod:`tcmap_cli.robot.config`; this module adds the
control options (``control``) and the shape source (``camera``, ``scenario``, ``target``).
Every value is checked when the file is loaded, with an error that names the file and the key;
unknown keys are errors too. The schema is documented in ``example_irb120.yaml``
(``tcmap control --print-example-config``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from tcmap_cli.errors import ConfigError
from tcmap_cli.robot.config import CellConfig, ConfigNode, is_loopback, parse_cell
from tcmap_cli.robot.pose import IncrementFrame

__all__ = [
    "CameraConfig",
    "ControlConfig",
    "ControlOptions",
    "example_config_text",
    "load_config",
    "parse_config",
]


@dataclass(frozen=True)
class ControlOptions:
    """Control law and loop options (paper section IV-A)."""

    alpha: float = 0.3
    gamma: float = 1e-9
    buffer_size: int = 6
    explore_translation_mm: float = 2.0
    explore_rotation_deg: float = 0.5
    dither: float = 0.0
    alpha_min: float = 0.0
    dither_follows_gain: bool = False
    max_iterations: int = 60
    stop_error_m: float = 0.0
    stop_ratio: float = 0.0
    plateau_iterations: int = 0
    plateau_improvement: float = 0.02
    divergence_ratio: float = 0.2
    divergence_iterations: int = 5
    increment_frame: IncrementFrame = IncrementFrame.WOBJ
    seed: int = 0


@dataclass(frozen=True)
class CameraConfig:
    """Where the shape comes from: ``sim``, ``realsense``, or ``replay`` of a recording path."""

    kind: str
    path: Path | None = None


@dataclass(frozen=True)
class ControlConfig(CellConfig):
    """A whole ``irb120.yaml``: the cell (robots, safety) and how to control it."""

    control: ControlOptions = field(default_factory=ControlOptions)
    target: Path | None = None
    camera: CameraConfig | None = None
    scenario: str | None = None


def _options(cn: ConfigNode) -> ControlOptions:
    b = cn.integer("buffer_size", 6, ge=6)
    opts = ControlOptions(
        alpha=cn.num("alpha", 0.3, gt=0), gamma=cn.num("gamma", 1e-9, gt=0), buffer_size=b,
        explore_translation_mm=cn.num("explore_translation_mm", 2.0, gt=0),
        explore_rotation_deg=cn.num("explore_rotation_deg", 0.5, ge=0),
        dither=cn.num("dither", 0.0, ge=0),
        alpha_min=cn.num("alpha_min", 0.0, ge=0),
        dither_follows_gain=cn.flag("dither_follows_gain", False),
        max_iterations=cn.integer("max_iterations", 60, ge=1),
        stop_error_m=cn.num("stop_error_m", 0.0, ge=0), stop_ratio=cn.num("stop_ratio", 0.0, ge=0),
        plateau_iterations=cn.integer("plateau_iterations", 0, ge=0),
        plateau_improvement=cn.num("plateau_improvement", 0.02, ge=0),
        divergence_ratio=cn.num("divergence_ratio", 0.2, gt=0),
        divergence_iterations=cn.integer("divergence_iterations", 5, ge=1),
        increment_frame=IncrementFrame(cn.choice("increment_frame", ["wobj", "tool"], "wobj")),
        seed=cn.integer("seed", 0),
    )  # fmt: skip
    if opts.alpha > 1:
        raise cn.err("alpha", f"must be in (0, 1], got {opts.alpha:g}")
    if opts.alpha_min > opts.alpha:
        raise cn.err("alpha_min", f"must be <= alpha ({opts.alpha:g}), got {opts.alpha_min:g}")
    if opts.plateau_improvement >= 1:
        raise cn.err(
            "plateau_improvement",
            f"must be in [0, 1) (a fraction), got {opts.plateau_improvement:g}",
        )
    if opts.dither > 1:
        raise cn.err(
            "dither", f"must be in [0, 1] (a fraction of the exploration), got {opts.dither:g}"
        )
    cn.done()
    return opts


def parse_config(data: Any, path: str | Path = "<config>") -> ControlConfig:
    """Validate a parsed yaml document (see :func:`load_config`)."""
    path = Path(path)
    top = ConfigNode(path, "", data)
    robots, safety = parse_cell(top)
    opts = _options(top.child("control", {}))
    base = path.parent
    target = Path(top.string("target")) if top.has("target") else None
    camera = None
    if top.has("camera"):
        cam = top.get("camera")
        if isinstance(cam, dict):
            cnode = top.child("camera")
            camera = CameraConfig("replay", base / cnode.string("replay"))
            cnode.done()
        elif cam in ("sim", "realsense"):
            camera = CameraConfig(cam)
        else:
            raise top.err("camera", f"must be sim, realsense or {{replay: PATH}}, got {cam!r}")
    scenario = top.string("scenario") if top.has("scenario") else None
    top.get("scenario", None)
    top.get("target", None)
    top.done()
    if camera is not None and camera.kind == "sim":
        for r in robots:
            if not is_loopback(r.host):
                msg = f"{path}: camera: sim drives stub robots: {r.name}.host must be 127.0.0.1"
                raise ConfigError(msg)
    return ControlConfig(
        path=path, robots=robots, safety=safety, control=opts,
        target=(base / target) if target is not None else None, camera=camera, scenario=scenario,
    )  # fmt: skip


def load_config(path: str | Path) -> ControlConfig:
    """Read and validate an ``irb120.yaml``.

    Raises
    ------
    ConfigError
        If the file is missing, is not yaml, or any value is missing, malformed or unsafe;
        the message names the file and the key.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        msg = f"{path}: cannot read robots config: {err.strerror or err}"
        raise ConfigError(msg) from err
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        msg = f"{path}: not valid yaml: {str(err).splitlines()[0]}"
        raise ConfigError(msg) from err
    return parse_config(data, path)


def example_config_text() -> str:
    """Return the documented example ``irb120.yaml`` shipped with tcmap."""
    return resources.files("tcmap_cli.control").joinpath("example_irb120.yaml").read_text("utf-8")
