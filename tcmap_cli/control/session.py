"""One ``tcmap control`` run: pick the shape source, start stubs for simulation, run, log.

This is what the CLI calls (once). With a simulation source the robots are stub servers that
tcmap starts itself on free loopback ports, and the simulated object follows the stubs' true
poses; otherwise the robots are whatever the yaml points at (real controllers, or stubs started
with ``tcmap stub robots``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tcmap_cli.control.config import ControlConfig
from tcmap_cli.control.loop import (
    PoseProvider,
    ProgressSink,
    RunLog,
    RunResult,
    ShapeSource,
    run_control,
)
from tcmap_cli.control.mapper import loop_mapper_options
from tcmap_cli.control.refine import MatchRefiner
from tcmap_cli.control.shapes import ShapeRecorder
from tcmap_cli.control.sources import (
    LinearSheetSource,
    PipelineShapeSource,
    realsense_frames,
)
from tcmap_cli.errors import ConfigError
from tcmap_cli.robot.cell import RobotCell
from tcmap_cli.robot.config import RobotConfig
from tcmap_cli.robot.stub import Fault, run_stubs

__all__ = ["SourceChoice", "open_sim_source", "resolve_source", "run_session"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SourceChoice:
    """The shape source of a run: ``sim`` (with ``scenario``), ``realsense`` or ``replay``."""

    kind: str
    scenario: str | None = None
    recording: Path | None = None


def resolve_source(
    config: ControlConfig,
    *,
    sim: str | None = None,
    camera: str | None = None,
    replay: Path | None = None,
) -> SourceChoice:
    """Command-line choice first, then the yaml's ``camera`` / ``scenario``.

    Raises
    ------
    ConfigError
        If more than one source is given, none is, or ``sim`` has no scenario.
    """
    given = [n for n, v in (("--sim", sim), ("--camera", camera), ("--replay", replay)) if v]
    if len(given) > 1:
        msg = f"give only one of --sim, --camera, --replay (got {', '.join(given)})"
        raise ConfigError(msg)
    if sim:
        return SourceChoice("sim", scenario=sim)
    if camera:
        return SourceChoice(camera)
    if replay:
        return SourceChoice("replay", recording=replay)
    cam = config.camera
    if cam is None:
        if config.scenario:
            return SourceChoice("sim", scenario=config.scenario)
        msg = (
            f"{config.path}: no shape source: give --sim SCENARIO, --camera realsense or "
            "--replay RECORDING (or camera: / scenario: in the yaml)"
        )
        raise ConfigError(msg)
    if cam.kind == "sim":
        if not config.scenario:
            msg = f"{config.path}: camera: sim needs a scenario: (or --sim SCENARIO)"
            raise ConfigError(msg)
        return SourceChoice("sim", scenario=config.scenario)
    if cam.kind == "replay":
        return SourceChoice("replay", recording=cam.path)
    return SourceChoice(cam.kind)


def open_sim_source(
    scenario: str, robots: Sequence[RobotConfig], poses: PoseProvider, **kwargs: Any
) -> ShapeSource:
    """Open the shape source of a simulation scenario, driven by the robots' true poses.

    ``linear`` is built in (:class:`~tcmap_cli.control.sources.LinearSheetSource`);
    ``oracle:NAME`` runs the simulator's scenario NAME with ground-truth correspondences
    (:mod:`.oracle_source`, no camera or mapper). Any other name (a built-in scenario or a
    scenario YAML) is the full pipeline, :class:`~tcmap_cli.control.sim_source.SimShapeSource`
    (ARAP → render → perceive → TC map), built with ``SimShapeSource.from_scenario(scenario,
    robots=robots, poses=poses, **kwargs)`` (``seed``, ``target``, ``log_dir``, …; the other
    sources ignore what they do not use).
    """
    if scenario == "linear":
        return LinearSheetSource(robots, poses, seed=int(kwargs.get("seed", 0)))
    if scenario.startswith("oracle:"):
        from tcmap_cli.control.oracle_source import ArapOracleSource

        name = scenario[len("oracle:") :]
        return ArapOracleSource.from_scenario(name, robots=robots, poses=poses)
    from tcmap_cli.control.sim_source import SimShapeSource

    return SimShapeSource.from_scenario(scenario, robots=robots, poses=poses, **kwargs)


def _need_target(target: Path | None, what: str) -> Path:
    if target is None:
        msg = f"{what} needs a target shape: give --target TARGET (or target: in the yaml)"
        raise ConfigError(msg)
    return target


def _pipeline_source(
    frames: Callable[[], Iterator[object]],
    target: Path | None,
    what: str,
    segment_options: Any = None,
    correction: float = 0.0,
    *,
    later: Callable[[Any], Sequence[Any]] | None = None,
    on_close: Callable[[], None] | None = None,
) -> ShapeSource:
    """Perception + time-consistent mapper over frames.

    One :class:`~tcmap_cli.perception.Perceiver` perceives every frame, so the object colour
    chosen (or checked) on the first frame is kept for the whole run; its doubt, if any, is
    said with the run's checks. ``frames`` is only called once the target is known to be
    there. ``correction``: ``control.match_correction``
    (:class:`~tcmap_cli.control.refine.MatchRefiner`; 0 = off). ``later``: the Perceiver's
    look at later frames for the automatic choice (a recording; None: a live camera).
    ``on_close``: called when the source is closed.
    """
    from tcmap_cli.io import load_mesh
    from tcmap_cli.mapping import TargetModel, TimeConsistentMapper
    from tcmap_cli.perception import MeshOptions, Perceiver

    target = _need_target(target, what)
    opts = loop_mapper_options()
    mesh = load_mesh(target)
    mapper = TimeConsistentMapper(TargetModel.from_mesh(mesh, opts), opts)
    perceiver = Perceiver(segment_options, MeshOptions(), where=what, later=later)
    refine = MatchRefiner(mesh, correction) if correction > 0 else None
    return PipelineShapeSource(frames(), perceiver.perceive, mapper, refine=refine,
                               on_close=on_close, segmentation=perceiver.describe)  # fmt: skip


def _replay_source(path: Path, target: Path | None, seg: Any, correction: float) -> ShapeSource:
    """A recording replayed through perception and the mapper, as ``tcmap map`` reads it.

    The automatic object choice looks at later frames of the recording for motion, as
    ``tcmap map`` does (:func:`~tcmap_cli.perception.motion.later_frames`).
    """
    from tcmap_cli.io import open_recording
    from tcmap_cli.perception.motion import later_frames

    _need_target(target, "--replay")  # before the recording is opened
    recording = open_recording(path)
    try:
        return _pipeline_source(
            lambda: iter(recording.frames()), target, "--replay", seg, correction,
            later=lambda frame: later_frames(recording, frame), on_close=recording.close,
        )  # fmt: skip
    except BaseException:
        recording.close()
        raise


def _camera_source(
    source: SourceChoice, target: Path | None, seg: Any, correction: float
) -> ShapeSource:
    """A live camera or a replayed recording, through perception and the mapper."""
    if source.kind == "realsense":
        frames = realsense_frames()  # fails first, and clearly, without pyrealsense2
        return _pipeline_source(lambda: frames, target, "--camera realsense", seg, correction)
    if source.kind == "replay":
        assert source.recording is not None
        return _replay_source(source.recording, target, seg, correction)
    msg = f"unknown shape source {source.kind!r}"
    raise ConfigError(msg)


def run_session(
    config: ControlConfig,
    source: SourceChoice,
    out_dir: Path,
    *,
    target: Path | None = None,
    motion_time_scale: float = 0.0,
    stop: threading.Event | None = None,
    faults: Mapping[str, Sequence[Fault]] | None = None,
    segment_options: Any = None,
    stubs: bool = False,
    progress: ProgressSink | None = None,
) -> RunResult:
    """Run ``tcmap control`` once; logs and plots go to ``out_dir``.

    ``segment_options``: the perception's ``SegmentOptions`` (``--color``, ``--tolerance``,
    ``--depth-range``); default the yaml's ``perception:`` section.

    ``target``: the target mesh; default the yaml's ``target:``, except for a ``--sim``
    scenario other than the yaml's ``scenario:``, which uses its own target.
    ``faults`` (simulation only): faults the stub robots inject, by robot name (tests and
    fault-injection runs). ``stubs``: with a camera or a replay, start stub robots (on free
    loopback ports) instead of connecting to the yaml's robots: a dry run (a simulation
    always uses stubs). ``progress`` is called after every move.

    Returns the :class:`RunResult` whatever the stop reason (faults and refusals included);
    raises only for set-up problems (ConfigError, or RobotLinkError/ControlError while
    connecting, before any motion).
    """
    seg = segment_options if segment_options is not None else config.perception
    if target is None and config.target is not None:
        if source.kind == "sim" and source.scenario != config.scenario:
            # the yaml's target belongs to the yaml's scenario (or camera), not to this one
            log.warning(
                "--sim %s: not using the yaml's target %s (it goes with scenario %s); "
                "the scenario's own target is used",
                source.scenario, config.target, config.scenario,
            )  # fmt: skip
        else:
            target = config.target
    with contextlib.ExitStack() as stack:
        if source.kind == "sim":
            bound, sim_stubs = stack.enter_context(
                run_stubs(
                    config, ephemeral=True, motion_time_scale=motion_time_scale, faults=faults
                )
            )

            def poses():  # the simulated object follows the robots' TRUE poses
                return {
                    r.name: sim_stubs[r.name].tcp_pose(r.tool, r.work_object) for r in bound.robots
                }

            assert source.scenario is not None
            kwargs: dict[str, object] = {
                "seed": config.control.seed,
                "refine_radius": config.control.match_correction,
                "log_dir": out_dir,
                "segment_options": seg,
            }
            if target is not None:
                kwargs["target"] = target
            shape = open_sim_source(source.scenario, bound.robots, poses, **kwargs)
            config = bound
        else:
            if config.control.prior != "none":
                # Nothing tells where the camera sees the grasps, so the prior cannot be built:
                # the run goes on with the paper's estimate (eq. 24), and says so.
                log.warning(
                    "%s: control.prior: %s needs --sim (with --%s the camera's pose relative "
                    "to the robots is not known); running with prior: none",
                    config.path, config.control.prior,
                    "replay" if source.kind == "replay" else "camera",
                )  # fmt: skip
                config = dataclasses.replace(
                    config, control=dataclasses.replace(config.control, prior="none")
                )
            if stubs:
                config, _ = stack.enter_context(
                    run_stubs(config, ephemeral=True, motion_time_scale=motion_time_scale)
                )
            shape = _camera_source(source, target, seg, config.control.match_correction)
        stack.callback(shape.close)
        recorder = ShapeRecorder(shape, out_dir)  # shapes.npz, for `tcmap render`
        stack.callback(recorder.save)
        run_log = RunLog(out_dir)
        stack.callback(run_log.close)
        cell = stack.enter_context(
            RobotCell(config, run_log.trace, increment_frame=config.control.increment_frame)
        )
        cell.connect()
        log.info("robots connected: %s", ", ".join(f"{r.name}@{r.port}" for r in config.robots))
        # the mapping checks, for the sources with a mapper (not linear, oracle)
        make_checks = getattr(shape, "run_checks", None)
        checks = make_checks() if make_checks is not None else None
        return run_control(recorder, cell, config.control, run_log, stop, progress, checks)
    raise AssertionError  # pragma: no cover  (ExitStack does not swallow exceptions)


def with_max_iterations(config: ControlConfig, n: int | None) -> ControlConfig:
    """``config`` with another iteration budget (None: unchanged)."""
    if n is None:
        return config
    return dataclasses.replace(
        config, control=dataclasses.replace(config.control, max_iterations=n)
    )
