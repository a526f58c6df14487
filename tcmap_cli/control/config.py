"""``irb120.yaml``: the robots, their safety limits and the control options, validated.

The robot side (``robots``, ``safety``) is :mod:`tcmap_cli.robot.config`; this module adds the
control options (``control``), the shape source (``camera``, ``scenario``, ``target``) and the
perception options (``perception``: ``color``, ``tolerance``, ``depth_range``).
Every value is checked when the file is loaded, with an error that names the file and the key;
unknown keys are errors too. The schema is documented in ``example_irb120.yaml``
(``tcmap control --print-example-config``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from tcmap_cli.control.prior import PRIORS
from tcmap_cli.errors import ConfigError, InputError
from tcmap_cli.io.config import ConfigNode, load_yaml
from tcmap_cli.perception.segmentation import SegmentOptions, parse_color
from tcmap_cli.robot.config import CellConfig, is_loopback, parse_cell
from tcmap_cli.robot.pose import IncrementFrame

__all__ = [
    "CameraConfig",
    "ControlConfig",
    "ControlOptions",
    "example_config_text",
    "load_config",
    "parse_config",
]


#: how the loop estimates each gripper's interaction matrix L̂ (``control.jacobian_update``):
#: ``buffer`` eq. (24) on the buffer at every action (the paper); ``broyden`` eq. (24) once after
#: the exploration, then a rank-one correction per action (``law.broyden_update``), re-estimated
#: from the buffer every ``broyden_refill`` actions of the gripper (0 = never); ``secant`` eq. (24)
#: on the buffer, then the rank-one correction by its newest column.
JACOBIAN_UPDATES = ("buffer", "broyden", "secant")
#: ``control.return_to``: where the robots go after the stop (:func:`~.loop.run_control`)
RETURNS = ("none", "best", "mean")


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
    damping: float = 0.0
    forgetting: float = 1.0
    adaptive_step: float = 0.0
    jacobian_update: str = "buffer"
    broyden_gain: float = 1.0
    broyden_refill: int = 0
    broyden_min_step: float = 0.0
    prior: str = "none"
    prior_weight: float = 1.0
    prior_kernel: float = 0.5
    match_correction: float = 0.0
    max_iterations: int = 60
    stop_error_m: float = 0.0
    stop_ratio: float = 0.0
    plateau_iterations: int = 0
    plateau_improvement: float = 0.02
    divergence_ratio: float = 0.2
    divergence_iterations: int = 5
    return_to: str = "none"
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
    perception: SegmentOptions = field(default_factory=SegmentOptions)


def _perception(cn: ConfigNode) -> SegmentOptions:
    """``perception: {color: '#RRGGBB' | 'L,a,b', tolerance: ΔE, depth_range: [near, far]}``."""
    color = _color(cn) if cn.has("color") else None
    tolerance = cn.num("tolerance", SegmentOptions.tolerance, gt=0)
    depth_range = None
    if cn.has("depth_range"):
        near, far = cn.vec("depth_range", 2)
        if not 0 <= near < far:
            raise cn.err("depth_range", f"need 0 <= near < far (metres), got [{near:g}, {far:g}]")
        depth_range = (float(near), float(far))
    cn.done()
    return SegmentOptions(color_lab=color, tolerance=tolerance, depth_range=depth_range)


def _color(cn: ConfigNode) -> tuple[float, float, float]:
    """The ``color`` key as CIELAB (``'#RRGGBB'`` or ``'L,a,b'``), with the file in errors."""
    text = cn.string("color")
    try:
        return parse_color(text)
    except InputError as err:
        raise cn.err(
            "color", f"expected '#RRGGBB' or 'L,a,b' with 0 <= L <= 100, got {text!r}"
        ) from err


def _flag(cn: ConfigNode, name: str, default: bool) -> bool:
    """A yaml boolean (true / false)."""
    v = cn.get(name, default)
    if not isinstance(v, bool):
        raise cn.err(name, f"must be true or false, got {v!r}")
    return v


def _return_to(cn: ConfigNode, default: str) -> str:
    """``return_to``, or the older ``return_to_best: true`` (= ``best``); not both."""
    if not cn.has("return_to_best"):
        return cn.choice("return_to", list(RETURNS), default)
    if cn.has("return_to"):
        raise cn.err("return_to_best", "give return_to or return_to_best, not both")
    return "best" if _flag(cn, "return_to_best", False) else "none"


def _options(cn: ConfigNode) -> ControlOptions:
    d = ControlOptions()  # the defaults are the dataclass's
    opts = ControlOptions(
        alpha=cn.num("alpha", d.alpha, gt=0), gamma=cn.num("gamma", d.gamma, gt=0),
        buffer_size=cn.integer("buffer_size", d.buffer_size, ge=6),
        explore_translation_mm=cn.num("explore_translation_mm", d.explore_translation_mm, gt=0),
        explore_rotation_deg=cn.num("explore_rotation_deg", d.explore_rotation_deg, ge=0),
        dither=cn.num("dither", d.dither, ge=0),
        alpha_min=cn.num("alpha_min", d.alpha_min, ge=0),
        dither_follows_gain=_flag(cn, "dither_follows_gain", d.dither_follows_gain),
        damping=cn.num("damping", d.damping, ge=0),
        forgetting=cn.num("forgetting", d.forgetting, gt=0),
        adaptive_step=cn.num("adaptive_step", d.adaptive_step, ge=0),
        jacobian_update=cn.choice("jacobian_update", list(JACOBIAN_UPDATES), d.jacobian_update),
        broyden_gain=cn.num("broyden_gain", d.broyden_gain, gt=0),
        broyden_refill=cn.integer("broyden_refill", d.broyden_refill, ge=0),
        broyden_min_step=cn.num("broyden_min_step", d.broyden_min_step, ge=0),
        prior=cn.choice("prior", list(PRIORS), d.prior),
        prior_weight=cn.num("prior_weight", d.prior_weight, ge=0),
        prior_kernel=cn.num("prior_kernel", d.prior_kernel, gt=0),
        match_correction=cn.num("match_correction", d.match_correction, ge=0),
        max_iterations=cn.integer("max_iterations", d.max_iterations, ge=1),
        stop_error_m=cn.num("stop_error_m", d.stop_error_m, ge=0),
        stop_ratio=cn.num("stop_ratio", d.stop_ratio, ge=0),
        plateau_iterations=cn.integer("plateau_iterations", d.plateau_iterations, ge=0),
        plateau_improvement=cn.num("plateau_improvement", d.plateau_improvement, ge=0),
        divergence_ratio=cn.num("divergence_ratio", d.divergence_ratio, gt=0),
        divergence_iterations=cn.integer("divergence_iterations", d.divergence_iterations, ge=1),
        return_to=_return_to(cn, d.return_to),
        increment_frame=IncrementFrame(
            cn.choice("increment_frame", [f.value for f in IncrementFrame], d.increment_frame.value)
        ),
        seed=cn.integer("seed", d.seed),
    )  # fmt: skip
    if opts.alpha > 1:
        raise cn.err("alpha", f"must be in (0, 1], got {opts.alpha:g}")
    if opts.alpha_min > opts.alpha:
        raise cn.err("alpha_min", f"must be <= alpha ({opts.alpha:g}), got {opts.alpha_min:g}")
    for key in ("damping", "adaptive_step"):
        if getattr(opts, key) > 0 and opts.explore_rotation_deg <= 0:
            raise cn.err(key, "needs explore_rotation_deg > 0 (it scales the rotations)")
    if opts.forgetting > 1:
        raise cn.err(
            "forgetting", f"must be in (0, 1] (1 = equal weights), got {opts.forgetting:g}"
        )
    if opts.broyden_gain > 1:
        raise cn.err("broyden_gain", f"must be in (0, 1], got {opts.broyden_gain:g}")
    if opts.prior != "none" and opts.explore_rotation_deg <= 0:
        raise cn.err("prior", "needs explore_rotation_deg > 0 (it scales the rotations)")
    if opts.jacobian_update != "buffer" and opts.explore_rotation_deg <= 0:
        raise cn.err("jacobian_update", "needs explore_rotation_deg > 0 (it scales the rotations)")
    if opts.plateau_improvement >= 1:
        raise cn.err(
            "plateau_improvement",
            f"must be in [0, 1) (a fraction), got {opts.plateau_improvement:g}",
        )
    if opts.return_to == "mean" and opts.plateau_iterations < 1:
        raise cn.err("return_to", "mean needs plateau_iterations >= 1 (its window)")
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
    perception = _perception(top.child("perception", {}))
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
        perception=perception,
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
    return parse_config(load_yaml(path, "robots config"), path)


def example_config_text() -> str:
    """Return the documented example ``irb120.yaml`` shipped with tcmap."""
    return resources.files("tcmap_cli.control").joinpath("example_irb120.yaml").read_text("utf-8")
