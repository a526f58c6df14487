"""The closed loop: observe the shape, act with one gripper, observe again (paper section IV).

The loop only knows a :class:`ShapeSource` (anything that returns the tracked points and the
shape error after each command) and a :class:`~tcmap_cli.robot.cell.RobotCell`. That decouples
it from the camera, the mapper and the simulator.

Order of a run: one observation; B exploratory actions per gripper (gripper after gripper), each
followed by an observation that fills the gripper's buffers; then control iterations, grippers
in turn (k mod G), until ‖e‖ is small enough, the iteration budget is spent, ‖e‖ diverges, or a
fault / refusal / Ctrl-C stops it. After a fault nothing more is sent to any robot.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from tcmap_cli.control.config import ControlOptions
from tcmap_cli.control.jacobian import InteractionEstimate
from tcmap_cli.control.law import (
    GripperBuffer,
    StopReason,
    adapt_gain,
    control_action,
    dither_action,
    excited_directions,
    exploratory_actions,
    held_best_index,
    limit_step,
    stop_reason,
)
from tcmap_cli.control.prior import Grasp, GraspSource, object_size, rigid_prior
from tcmap_cli.control.records import IterationRecord, RunLog, RunResult
from tcmap_cli.errors import ControlError, RobotLinkError, TcmapError
from tcmap_cli.perception.coverage import CoverageCheck
from tcmap_cli.robot.cell import RobotCell
from tcmap_cli.robot.pose import Pose, increment_between, mean_pose

if TYPE_CHECKING:
    from tcmap_cli.mapping import FrameResult
    from tcmap_cli.mapping.checks import RunChecks

__all__ = [
    "IterationRecord",
    "Observation",
    "PoseProvider",
    "Progress",
    "RunLog",
    "RunResult",
    "ShapeSource",
    "SourceEnded",
    "run_control",
]

log = logging.getLogger(__name__)

#: the stops after which ``control.return_to`` may move the robots (:meth:`_Run.return_target`)
_RETURN_AFTER = (StopReason.PLATEAU, StopReason.MAX_ITERATIONS, StopReason.DIVERGED)
#: moves per robot at most on the way back (a straight line in per-step limits takes fewer)
_MAX_RETURN_STEPS = 100

#: true TCP pose of every robot by name (mm, its work-object frame), e.g. read from the stubs.
PoseProvider = Callable[[], Mapping[str, Pose]]


@dataclass(frozen=True, eq=False)
class Observation:
    """The shape after a command.

    Attributes
    ----------
    points : (M, 3) float64, metres, camera optical frame: the tracked points X(k) (same M and
        order at every call; row m is the same material point).
    error : (3M,) float64, metres: e(k) = vec(X(k) − Π(k) Y), row-major (eq. 21–22).
    stamp : float, seconds (the frame's time stamp).
    timings_ms : per-stage durations of producing this observation (e.g. render, perceive, map).
    coverage : share of the object's mask the perceived mesh covers
        (:func:`~tcmap_cli.perception.frame_coverage`); None for a source without a camera.
    mapped : the mapper's result the observation was made of, for the run checks
        (:mod:`tcmap_cli.mapping.checks`); None for a source without a mapper.
    """

    points: NDArray[np.float64]
    error: NDArray[np.float64]
    stamp: float = 0.0
    timings_ms: Mapping[str, float] = field(default_factory=dict)
    coverage: float | None = None
    mapped: FrameResult | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        p = np.asarray(self.points, dtype=np.float64)
        e = np.asarray(self.error, dtype=np.float64).reshape(-1)
        if p.ndim != 2 or p.shape[1] != 3 or e.shape != (3 * p.shape[0],):
            msg = f"observation needs points (M, 3) and error (3M,), got {p.shape} {e.shape}"
            raise ControlError(msg)
        if not (np.isfinite(p).all() and np.isfinite(e).all()):
            msg = "observation has NaN or infinite values"
            raise ControlError(msg)
        object.__setattr__(self, "points", p)
        object.__setattr__(self, "error", e)


class SourceEnded(Exception):  # noqa: N818  (a signal, not an error)
    """A shape source has no more shapes (e.g. a replayed recording ran out).

    Deliberately not ``StopIteration``: a stray ``next()`` in a source is a bug and must not
    end a robot run as a clean ``source_ended``.
    """


@runtime_checkable
class ShapeSource(Protocol):
    """Where the shape comes from (simulator, camera + mapper, replay)."""

    def observe(self) -> Observation:
        """Return the shape now (called once before the run and once after every move).

        Raises a :class:`~tcmap_cli.errors.TcmapError` subclass when no shape can be produced
        (the loop then stops, reason ``fault``, without further motion), or
        :class:`SourceEnded` when the source has ended, e.g. a replayed recording (reason
        ``source_ended``).
        """
        ...

    def close(self) -> None:
        """Release the camera / simulator."""
        ...


# A source with a mapper also has ``run_checks() -> RunChecks`` (the checks for its target, see
# :func:`tcmap_cli.control.session.run_session`); it is not part of the protocol, which the
# sources without one (linear, oracle, the tests') satisfy as they are.


@dataclass(frozen=True)
class Progress:
    """Where a running loop is, after each move (for a live display).

    Attributes
    ----------
    k : moves so far (exploration included).
    phase : ``explore`` or ``control``.
    n_control : control iterations so far.
    max_iterations : the control iteration budget.
    error_norm : ‖e‖ now, metres.
    reduction : 1 − ‖e‖ / ‖e‖ before any motion.
    rate_hz : control iterations per second so far (0 while exploring).
    """

    k: int
    phase: str
    n_control: int
    max_iterations: int
    error_norm: float
    reduction: float
    rate_hz: float


ProgressSink = Callable[[Progress], None]


def _observe(source: ShapeSource, m: int | None) -> Observation:
    obs = source.observe()
    if m is not None and obs.points.shape[0] != m:
        msg = f"the shape source changed the number of tracked points: {m} → {obs.points.shape[0]}"
        raise ControlError(msg)
    return obs


class _Run:
    """The state of one run: buffers, last observation, records (see :func:`run_control`)."""

    def __init__(
        self,
        source: ShapeSource,
        cell: RobotCell,
        opts: ControlOptions,
        log_: RunLog | None,
        progress: ProgressSink | None,
        checks: RunChecks | None = None,
    ) -> None:
        self.source, self.cell, self.opts, self.log, self.progress = (
            source, cell, opts, log_, progress,
        )  # fmt: skip
        # the mapping checks (surface size, hidden points, sliding), fed every observation
        self.checks = checks
        self.grippers = [r.name for r in cell.config.robots]
        self.records: list[IterationRecord] = []
        self.norms: list[float] = []  # ‖e‖ before the first control action and after each
        self.poses: list[dict[str, Pose]] = []  # the robots' poses at each of self.norms
        self.t_start = time.monotonic()
        self.t_control: float | None = None
        self.initial = float("nan")
        self.m: int | None = None
        # an action's size per component: the exploration's (m, rad), for the damping
        t, r = opts.explore_translation_mm / 1000.0, np.radians(opts.explore_rotation_deg)
        self.unit = np.array([t, t, t, r, r, r])
        # each gripper's L̂ as control.jacobian_update says
        self.estimates = {g: InteractionEstimate(opts, self.unit) for g in self.grippers}
        # the observations whose mesh covers little of the object's mask (reported, not acted on)
        self.coverage = CoverageCheck(
            "observation",
            "the shape error of those observations rests on a part of the object"
            " and the actions taken on it are likely wrong",
        )

    def start(self) -> None:
        """First observation; empty buffers."""
        obs = _observe(self.source, None)
        self.coverage.add(0, obs.coverage)
        self.check(0, obs)
        self.initial = float(np.linalg.norm(obs.error))
        self.m = obs.points.shape[0]
        self.buffers = {
            g: GripperBuffer.empty(self.opts.buffer_size, self.m) for g in self.grippers
        }
        self.x, self.e = obs.points.reshape(-1), obs.error
        self.size = object_size(obs.points)  # m, the prior's kernel scale
        if self.opts.prior != "none" and self._grasps() is None:
            msg = (
                f"control.prior: {self.opts.prior} needs a shape source that knows where the "
                "grippers hold the object (--sim); set prior: none"
            )
            raise ControlError(msg)

    def _grasps(self) -> Sequence[Grasp] | None:
        """The grippers' grasps now (robot order), if the source knows them."""
        if isinstance(self.source, GraspSource):
            return self.source.grasps(self.cell.increment_frame)
        return None

    def prior(self, g: str) -> NDArray[np.float64] | None:
        """L₀ (3M, 6) of gripper ``g`` now (``control.prior``, :mod:`.prior`), or None."""
        opts = self.opts
        if opts.prior == "none":
            return None
        grasps = self._grasps()
        assert grasps is not None  # checked in start()
        buf = self.buffers[g]
        return rigid_prior(
            opts.prior, self.x.reshape(-1, 3), grasps[self.grippers.index(g)],
            kernel=opts.prior_kernel, size=self.size, buffer=buf,
            column_weights=np.asarray(opts.forgetting ** np.arange(buf.size), dtype=np.float64),
        )  # fmt: skip

    def step(self, g: str, u: NDArray[np.float64], phase: str, t_law: float) -> None:
        """Plan, send and check one move of gripper ``g``, observe, record."""
        t0 = time.perf_counter()
        plan = self.cell.plan(g, u)
        self.cell.execute(plan)
        t1 = time.perf_counter()
        new = _observe(self.source, self.m)
        t2 = time.perf_counter()
        self.coverage.add(len(self.records) + 1, new.coverage)  # shapes.npz's iteration
        checks_ms = self.check(len(self.records) + 1, new)
        x_new = new.points.reshape(-1)
        dx = x_new - self.x
        self.buffers[g] = self.buffers[g].push(plan.u, dx)
        if phase == "control":
            self.estimates[g] = self.estimates[g].after(self.buffers[g], plan.u, dx)
        self.x, self.e = x_new, new.error
        rec = IterationRecord(
            k=len(self.records), phase=phase, gripper=g, u=plan.u, clamped=plan.clamped,
            target=plan.target.values, error_norm=float(np.linalg.norm(self.e)),
            timings_ms={
                "law": t_law, "move": 1000 * (t1 - t0), "observe": 1000 * (t2 - t1),
                "total": t_law + 1000 * (t2 - t0), **dict(new.timings_ms),
                **({"checks": checks_ms} if self.checks is not None else {}),
            },
        )  # fmt: skip
        self.records.append(rec)
        if phase == "control":
            self.norms.append(rec.error_norm)
            self.poses.append(dict(self.cell.nominal))
        if self.log is not None:
            self.log.iteration(rec)
        if self.progress is not None:
            self.progress(
                Progress(
                    len(self.records), phase, max(len(self.norms) - 1, 0),
                    self.opts.max_iterations, rec.error_norm,
                    1.0 - rec.error_norm / self.initial if self.initial > 0 else 0.0,
                    self.rate_hz(),
                )
            )  # fmt: skip

    def check(self, i: int, obs: Observation) -> float:
        """Feed observation ``i`` to the checks; say a check the first time it fires; ms."""
        if self.checks is None or obs.mapped is None:
            return 0.0
        t0 = time.perf_counter()
        self.checks.add(i, obs.mapped)
        for line in self.checks.newly_fired():  # the operator hears it while the run goes on
            log.warning("%s (observation %d; the run goes on)", line, i)
        return 1000 * (time.perf_counter() - t0)

    def explore(self, stop: threading.Event | None) -> None:
        """B exploratory actions per gripper, gripper after gripper."""
        opts = self.opts
        for gi, g in enumerate(self.grippers):
            explore = exploratory_actions(
                opts.buffer_size, opts.explore_translation_mm / 1000.0,
                np.radians(opts.explore_rotation_deg), seed=opts.seed + gi,
            )  # fmt: skip
            for a in explore:
                if stop is not None and stop.is_set():
                    raise KeyboardInterrupt
                self.step(g, a, "explore", 0.0)

    def control(self, stop: threading.Event | None) -> StopReason:
        """Control iterations, grippers in turn, until a stop rule fires."""
        opts = self.opts
        self.norms.append(float(np.linalg.norm(self.e)))
        self.poses.append(dict(self.cell.nominal))
        self.t_control = time.monotonic()
        dither_rng = np.random.default_rng([opts.seed, 1])
        scale = 1.0  # the gain's adaptation (law.adapt_gain), 1 = α as given
        j = 0
        while True:
            if stop is not None and stop.is_set():
                raise KeyboardInterrupt
            g = self.grippers[j % len(self.grippers)]
            t0 = time.perf_counter()
            u = self.action(g, scale, dither_rng)
            self.step(g, u, "control", 1000 * (time.perf_counter() - t0))
            if 0 < opts.alpha_min < opts.alpha:
                scale = adapt_gain(
                    scale, self.norms[-2], self.norms[-1], opts.alpha_min / opts.alpha
                )
            j += 1
            reason = stop_reason(
                self.norms, max_iterations=opts.max_iterations, stop_error=opts.stop_error_m,
                stop_ratio=opts.stop_ratio, plateau_iterations=opts.plateau_iterations,
                plateau_improvement=opts.plateau_improvement,
                divergence_ratio=opts.divergence_ratio,
                divergence_iterations=opts.divergence_iterations,
            )  # fmt: skip
            if reason is not None:
                return reason

    def return_target(self, reason: StopReason) -> tuple[str, dict[str, Pose]] | None:
        """Where ``control.return_to`` sends the robots after a stop for ``reason``; None: stay.

        Returns what the poses are (``"mean"`` or ``"best"``, for the log) and the poses.

        ``best``: the poses at the lowest ‖e‖ held (the divergence rule's best,
        ``law.held_best_index``). ``mean``: after a plateau, each robot's mean pose over the
        plateau's window (its last ``plateau_iterations`` control iterations, all near the
        floor of ‖e‖: the mean is nearer the floor's centre than any one noisy pose); after
        diverged, the best as ``best``; after max_iterations none (the run was still moving).
        """
        mode = self.opts.return_to
        if mode == "none" or reason not in _RETURN_AFTER:
            return None
        if mode == "mean" and reason is StopReason.PLATEAU:
            window = self.poses[-(self.opts.plateau_iterations + 1) :]
            return "mean", {g: mean_pose([p[g] for p in window]) for g in self.grippers}
        if mode == "best" or reason is StopReason.DIVERGED:
            return "best", self.poses[held_best_index(self.norms)]
        return None  # mean after max_iterations: stay

    def go_to(self, target: Mapping[str, Pose], stop: threading.Event | None) -> None:
        """Move each robot in turn to ``target`` along a straight line in per-step limits.

        Phase ``return``: observed and logged like every move, not control iterations.
        """
        for g in self.grippers:
            lim = self.cell.config.robot(g).step_limits
            size = np.array([lim.translation_mm / 1000.0, np.radians(lim.rotation_deg)])
            for _ in range(_MAX_RETURN_STEPS):
                if stop is not None and stop.is_set():
                    raise KeyboardInterrupt
                u = increment_between(self.cell.nominal[g], target[g], self.cell.increment_frame)
                far = np.array([np.linalg.norm(u[:3]), np.linalg.norm(u[3:])])
                if np.all(far < [1e-5, 1e-5]):  # 0.01 mm, 2 arc seconds: the request's rounding
                    break
                self.step(g, u / np.ceil(np.max(far / (0.99 * size))), "return", 0.0)

    def action(self, g: str, scale: float, dither_rng: np.random.Generator) -> NDArray[np.float64]:
        """Eq. (25) for gripper ``g`` with the gain scaled by ``scale``, plus the dither."""
        opts, buf, lam = self.opts, self.buffers[g], self.opts.forgetting
        lhat, self.estimates[g] = self.estimates[g].current(buf, self.prior(g))
        u = control_action(
            lhat, self.e, scale * opts.alpha,
            excited_directions(buf, opts.gamma, forgetting=lam), unit=self.unit,
            damping=opts.damping,
        )  # fmt: skip
        if opts.adaptive_step > 0 and self.norms[0] > 0:
            # a step limit that shrinks with ‖e‖ (law.limit_step), in exploration steps
            cap = opts.adaptive_step * float(np.linalg.norm(self.e)) / self.norms[0]
            u = limit_step(u, self.unit, max(cap, 1e-12))
        if opts.dither <= 0:
            return u
        # persistent excitation (law.dither_action)
        d = opts.dither * (scale if opts.dither_follows_gain else 1.0)
        return u + dither_action(
            dither_rng, d * opts.explore_translation_mm / 1000.0,
            d * np.radians(opts.explore_rotation_deg),
        )  # fmt: skip

    def rate_hz(self) -> float:
        """Control iterations per second so far."""
        n = max(len(self.norms) - 1, 0)
        if self.t_control is None or not n:
            return 0.0
        return n / max(time.monotonic() - self.t_control, 1e-9)

    def result(self, reason: StopReason, message: str) -> RunResult:
        """The outcome so far."""
        return RunResult(
            reason=reason, message=message, initial_norm=self.initial,
            control_norms=np.asarray(self.norms, dtype=np.float64),
            iterations=tuple(self.records), n_moves_sent=self.cell.n_moves_sent,
            duration_s=time.monotonic() - self.t_start, control_rate_hz=self.rate_hz(),
            increment_frame=self.cell.increment_frame.value,
            mask_coverage=self.coverage.summary(),
            checks=self.checks.summary() if self.checks is not None else None,
        )  # fmt: skip


def run_control(
    source: ShapeSource,
    cell: RobotCell,
    opts: ControlOptions,
    log_: RunLog | None = None,
    stop: threading.Event | None = None,
    progress: ProgressSink | None = None,
    checks: RunChecks | None = None,
) -> RunResult:
    """Run the closed loop until a stop rule, a fault, a refusal or Ctrl-C.

    Parameters
    ----------
    source : gives the tracked points and the error after each command.
    cell : connected robots (:meth:`RobotCell.connect` done); grippers = its robots, in order.
    opts : control options (α, γ, B, exploration sizes, stop rules).
    log_ : where to log iterations (the cell's links should trace into ``log_.trace``).
    stop : set from another thread to stop after the current iteration.
    progress : called after every move (live display).
    checks : the mapping checks, fed each observation's ``mapped`` result: a check is said
        (``log.warning``) the observation it first fires, and again with the whole run at
        the end; their blocks go into the result (``summary.json``). None: not checked.

    Returns
    -------
    RunResult
        Never raises for faults, refusals, the end of the source or Ctrl-C: they end the run
        with that reason. Whatever ends the run, even an unexpected exception (which is then
        re-raised), the cell is halted (no more motion) and the logs are finished.
    """
    run = _Run(source, cell, opts, log_, progress, checks)
    reason, message = StopReason.FAULT, ""
    try:
        try:
            run.start()
            run.explore(stop)
            reason = run.control(stop)
            if (back := run.return_target(reason)) is not None:
                what, poses = back
                log.info("control: %s; to the %s poses (return_to: %s)", reason.value, what,
                         opts.return_to)  # fmt: skip
                run.go_to(poses, stop)
        except RobotLinkError as err:
            reason, message = StopReason.FAULT, str(err)
        except ControlError as err:
            reason, message = (StopReason.FAULT if cell.halted else StopReason.REFUSED), str(err)
        except TcmapError as err:  # the shape source failed
            reason, message = StopReason.FAULT, f"shape source: {err}"
        except SourceEnded:
            reason, message = StopReason.SOURCE_ENDED, "the shape source ended"
        except KeyboardInterrupt:
            reason, message = StopReason.INTERRUPTED, "interrupted"
        except BaseException as err:
            reason, message = StopReason.FAULT, f"internal error: {type(err).__name__}: {err}"
            raise
    finally:
        cell.halt(f"run ended ({reason.value}) {message}".strip())
        if message:
            log.warning("control stopped (%s): %s", reason.value, message)
        if warning := run.coverage.warning():
            log.warning("%s", warning)
        for line in run.checks.warnings() if run.checks is not None else []:
            log.warning("%s", line)
        result = run.result(reason, message)
        if log_ is not None:
            with contextlib.suppress(KeyboardInterrupt):
                log_.finish(result)
    return result
