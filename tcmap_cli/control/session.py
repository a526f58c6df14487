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

from tcmap_cli.control.cell import RobotCell
from tcmap_cli.control.config import ControlConfig
from tcmap_cli.control.loop import RunLog, RunResult, ShapeSource, run_control
from tcmap_cli.control.sources import PipelineShapeSource, open_sim_source, realsense_frames
from tcmap_cli.control.stub import Fault, run_stubs
from tcmap_cli.errors import ConfigError

__all__ = ["SourceChoice", "resolve_source", "run_session"]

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


def _pipeline_source(
    frames: Callable[[], Iterator[object]], target: Path | None, what: str
) -> ShapeSource:
    """Perception + time-consistent mapper over frames (interfaces of the project brief).

    ``frames`` is only called once the target and the subsystems are known to be there.
    """
    if target is None:
        msg = f"{what} needs a target shape: give --target TARGET (or target: in the yaml)"
        raise ConfigError(msg)
    try:
        from tcmap_cli.io import load_mesh
        from tcmap_cli.mapping import MapperOptions, TargetModel, TimeConsistentMapper
        from tcmap_cli.perception import MeshOptions, SegmentOptions, perceive
    except ImportError as err:
        msg = f"{what} needs the perception and mapping subsystems, missing in this build ({err})"
        raise ConfigError(msg) from err

    opts = MapperOptions()
    mapper = TimeConsistentMapper(TargetModel.from_mesh(load_mesh(target), opts), opts)
    seg, mesh_opts = SegmentOptions(), MeshOptions()
    return PipelineShapeSource(frames(), lambda f: perceive(f, seg, mesh_opts).mesh, mapper)


def _recording_frames(path: Path) -> Iterator[object]:
    try:
        from tcmap_cli.io import open_recording
    except ImportError as err:
        msg = f"{path}: --replay needs the recording reader, missing in this build ({err})"
        raise ConfigError(msg) from err
    return iter(open_recording(path).frames())


def run_session(
    config: ControlConfig,
    source: SourceChoice,
    out_dir: Path,
    *,
    target: Path | None = None,
    motion_time_scale: float = 0.0,
    stop: threading.Event | None = None,
    faults: Mapping[str, Sequence[Fault]] | None = None,
) -> RunResult:
    """Run ``tcmap control`` once; logs and plots go to ``out_dir``.

    ``target``: the target mesh; default the yaml's ``target:``, except for a ``--sim``
    scenario other than the yaml's ``scenario:``, which uses its own target.
    ``faults`` (simulation only): faults the stub robots inject, by robot name (tests and
    fault-injection runs).

    Returns the :class:`RunResult` whatever the stop reason (faults and refusals included);
    raises only for set-up problems (ConfigError, or RobotLinkError/ControlError while
    connecting, before any motion).
    """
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
            bound, stubs = stack.enter_context(
                run_stubs(
                    config, ephemeral=True, motion_time_scale=motion_time_scale, faults=faults
                )
            )

            def poses():  # the simulated object follows the robots' TRUE poses
                return {r.name: stubs[r.name].tcp_pose(r.tool, r.work_object) for r in bound.robots}

            assert source.scenario is not None
            kwargs: dict[str, object] = {"seed": config.control.seed, "log_dir": out_dir}
            if target is not None:
                kwargs["target"] = target
            shape = open_sim_source(source.scenario, bound.robots, poses, **kwargs)
            config = bound
        elif source.kind == "realsense":
            frames = realsense_frames()  # fails first, and clearly, without pyrealsense2
            shape = _pipeline_source(lambda: frames, target, "--camera realsense")
        elif source.kind == "replay":
            recording = source.recording
            assert recording is not None
            shape = _pipeline_source(lambda: _recording_frames(recording), target, "--replay")
        else:
            msg = f"unknown shape source {source.kind!r}"
            raise ConfigError(msg)
        stack.callback(shape.close)
        run_log = RunLog(out_dir)
        stack.callback(run_log.close)
        cell = stack.enter_context(RobotCell(config, run_log.trace))
        cell.connect()
        log.info("robots connected: %s", ", ".join(f"{r.name}@{r.port}" for r in config.robots))
        return run_control(shape, cell, config.control, run_log, stop)
    raise AssertionError  # pragma: no cover  (ExitStack does not swallow exceptions)


def with_max_iterations(config: ControlConfig, n: int | None) -> ControlConfig:
    """``config`` with another iteration budget (None: unchanged)."""
    if n is None:
        return config
    return dataclasses.replace(
        config, control=dataclasses.replace(config.control, max_iterations=n)
    )
