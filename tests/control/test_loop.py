"""Closed loop through real loopback sockets against the stub robots."""

import dataclasses
import json
import math
import threading

import numpy as np
import pytest
import yaml

from tcmap_cli.control.config import example_config_text, parse_config
from tcmap_cli.control.law import StopReason
from tcmap_cli.control.loop import Observation, RunLog, run_control
from tcmap_cli.control.sources import LinearSheetSource
from tcmap_cli.errors import ControlError, MappingError
from tcmap_cli.robot.cell import RobotCell
from tcmap_cli.robot.config import OnExceed
from tcmap_cli.robot.pose import IncrementFrame, Pose, mean_pose, pose_difference
from tcmap_cli.robot.stub import Fault, run_stubs


@pytest.fixture
def config():
    cfg = parse_config(yaml.safe_load(example_config_text()), "irb120.yaml")
    return dataclasses.replace(
        cfg, control=dataclasses.replace(cfg.control, max_iterations=30, stop_ratio=0.0)
    )


def run(config, tmp_path, faults=None, stop=None, source_factory=None):
    with run_stubs(config, ephemeral=True, faults=faults) as (bound, stubs):

        def poses():
            return {r.name: stubs[r.name].tcp_pose(r.tool, r.work_object) for r in bound.robots}

        source = (source_factory or LinearSheetSource)(bound.robots, poses)
        log = RunLog(tmp_path / "run")
        with RobotCell(bound, log.trace) as cell:
            cell.connect()
            result = run_control(source, cell, bound.control, log, stop)
        return result, bound, stubs


def moves_of(stub):
    return [r for r in stub.requests if r.startswith("01 ")]


def check_motion_stayed_safe(bound, stubs):
    for r in bound.robots:
        prev = r.home
        for target in stubs[r.name].moves:
            assert r.workspace.contains(target.position_mm)
            dt, dr = pose_difference(prev, target)
            # the soft limit, up to the request's rounding (3 decimals mm, 6 for quaternions)
            assert dt <= r.step_limits.translation_mm + 2e-3
            assert math.degrees(dr) <= r.step_limits.rotation_deg + 1e-3
            prev = target


def test_closed_loop_over_loopback_reduces_error(config, tmp_path):
    result, bound, stubs = run(config, tmp_path)
    assert result.reason is StopReason.MAX_ITERATIONS
    assert result.reduction >= 0.6, result.summary()
    n_explore = 2 * config.control.buffer_size
    assert len(result.iterations) == n_explore + 30
    assert result.n_moves_sent == len(result.iterations)
    assert sum(len(moves_of(s)) for s in stubs.values()) == result.n_moves_sent
    # grippers in turn during control
    ctrl = [r.gripper for r in result.iterations if r.phase == "control"]
    assert ctrl[:4] == ["left", "right", "left", "right"]
    check_motion_stayed_safe(bound, stubs)
    # logs: reopen them
    out = tmp_path / "run"
    lines = (out / "iterations.jsonl").read_text().splitlines()
    assert len(lines) == len(result.iterations)
    first = json.loads(lines[n_explore])
    assert first["phase"] == "control" and len(first["u"]) == 6 and len(first["pose_sent"]) == 7
    trace = [json.loads(t) for t in (out / "trace.jsonl").read_text().splitlines()]
    sent = [t for t in trace if t["kind"] == "exchange" and t["request"].startswith("01 ")]
    assert len(sent) == result.n_moves_sent and all(t["reply"] == "1 1 " for t in sent)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["reason"] == "max_iterations" and summary["reduction"] >= 0.6
    for png in ("error.png", "actions.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"


def test_link_failure_mid_run_stops_all_motion(config, tmp_path):
    # right robot's 10th MoveL: executed, then the connection drops before the reply
    faults = {"right": [Fault("drop", code=1, after=9)]}
    result, _bound, stubs = run(config, tmp_path, faults=faults)
    assert result.reason is StopReason.FAULT
    assert "robot right" in result.message and "connection closed" in result.message
    # nothing after the failed move: every 01 seen by a stub is a recorded iteration or the
    # failed one, and the failed one was the last request the right stub got
    n_ok = len(result.iterations)
    assert sum(len(moves_of(s)) for s in stubs.values()) == n_ok + 1 == result.n_moves_sent
    assert stubs["right"].requests[-1].startswith("01 ")
    assert stubs["left"].requests[-1].startswith(("03 ", "99 "))
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["reason"] == "fault"
    trace = (tmp_path / "run" / "trace.jsonl").read_text()
    assert '"kind": "fault"' in trace


def test_reject_mode_refuses_large_action_before_sending(config, tmp_path):
    robots = tuple(
        dataclasses.replace(
            r,
            step_limits=dataclasses.replace(
                r.step_limits, on_exceed=OnExceed.REJECT, translation_mm=1.0
            ),
        )
        for r in config.robots
    )
    cfg = dataclasses.replace(config, robots=robots)
    result, bound, stubs = run(cfg, tmp_path)
    assert result.reason is StopReason.REFUSED
    assert "exceeds the step limit" in result.message and "on_exceed: reject" in result.message
    assert sum(len(moves_of(s)) for s in stubs.values()) == len(result.iterations)
    check_motion_stayed_safe(bound, stubs)


def test_workspace_box_refuses_target(config, tmp_path):
    left = config.robot("left")
    ws = dataclasses.replace(
        left.workspace,
        min_mm=left.home.position_mm - 1.5,
        max_mm=left.home.position_mm + 1.5,
    )
    robots = (dataclasses.replace(left, workspace=ws), config.robot("right"))
    result, _bound, stubs = run(dataclasses.replace(config, robots=robots), tmp_path)
    assert result.reason is StopReason.REFUSED
    assert "robot left: target" in result.message and "outside the workspace box" in result.message
    for target in stubs["left"].moves:
        assert ws.contains(target.position_mm)


def test_stop_event_interrupts_and_keeps_logs(config, tmp_path):
    stop = threading.Event()
    stop.set()
    result, _bound, _stubs = run(config, tmp_path, stop=stop)
    assert result.reason is StopReason.INTERRUPTED and result.n_moves_sent == 0
    assert (tmp_path / "run" / "summary.json").exists()


def test_source_failure_stops_without_motion(config, tmp_path):
    class Failing(LinearSheetSource):
        def observe(self):
            if self.n_observations >= 3:
                raise MappingError("frame 3: too few retrieved points")
            return super().observe()

    result, _bound, _stubs = run(config, tmp_path, source_factory=Failing)
    assert result.reason is StopReason.FAULT and "too few retrieved points" in result.message
    assert result.n_moves_sent == 3 and len(result.iterations) == 2


def test_observation_validation():
    with pytest.raises(ControlError, match="points \\(M, 3\\) and error \\(3M,\\)"):
        Observation(np.zeros((4, 3)), np.zeros(11))
    with pytest.raises(ControlError, match="NaN"):
        Observation(np.full((1, 3), np.nan), np.zeros(3))


def test_cell_refuses_wrong_robot_type(config):
    robots = (
        dataclasses.replace(config.robot("left"), robot_type="IRB 6700"),
        config.robot("right"),
    )
    cfg = dataclasses.replace(config, robots=robots)
    with run_stubs(cfg, ephemeral=True) as (bound, stubs):
        stubs["left"].robot_type = "IRB 120-3/0.6"
        with RobotCell(bound) as cell, pytest.raises(ControlError, match="expected 'IRB 6700'"):
            cell.connect()
        assert not stubs["left"].moves


def test_cell_refuses_to_plan_when_halted(config):
    with run_stubs(config, ephemeral=True) as (bound, stubs), RobotCell(bound) as cell:
        cell.connect()
        plan = cell.plan("left", [0.001, 0, 0, 0, 0, 0])
        cell.halt("test")
        with pytest.raises(ControlError, match=r"halted \(test\)"):
            cell.execute(plan)
        with pytest.raises(ControlError, match="halted"):
            cell.plan("left", np.zeros(6))
        assert not stubs["left"].moves


def test_cell_refuses_speed_over_cap_before_sending(config):
    left = config.robot("left")
    fast = dataclasses.replace(left, speed=dataclasses.replace(left.speed, tcp_mm_s=180.0))
    cfg = dataclasses.replace(config, robots=(fast, config.robot("right")))
    with run_stubs(cfg, ephemeral=True) as (bound, stubs):
        with (
            RobotCell(bound) as cell,
            pytest.raises(ControlError, match=r"180 mm/s .* over the cap 100"),
        ):
            cell.connect()
        assert not stubs["left"].requests


def test_noisy_tracking_still_converges(config, tmp_path):
    def noisy(robots, poses):
        return LinearSheetSource(robots, poses, noise_m=2e-4, seed=1)

    result, bound, stubs = run(config, tmp_path, source_factory=noisy)
    assert result.reduction >= 0.6, result.summary()
    check_motion_stayed_safe(bound, stubs)


def test_divergence_stops_the_run(config, tmp_path):
    class WrongSign(LinearSheetSource):
        def observe(self):
            obs = super().observe()
            return Observation(obs.points, -obs.error)  # the loop pushes the wrong way

    result, bound, stubs = run(config, tmp_path, source_factory=WrongSign)
    assert result.reason is StopReason.DIVERGED
    norms = result.control_norms
    n = config.control.divergence_iterations
    assert np.all(np.diff(norms[-n - 1 :]) > 0) and len(norms) - 1 < 30
    check_motion_stayed_safe(bound, stubs)


@pytest.mark.parametrize(
    ("frame", "mode"),
    [(IncrementFrame.WOBJ, "best"), (IncrementFrame.TOOL, "best"), (IncrementFrame.WOBJ, "mean")],
)
def test_after_diverged_return_to_goes_back_to_the_held_best_poses(
    config, tmp_path, frame, mode, caplog
):
    caplog.set_level("INFO", logger="tcmap_cli.control.loop")

    class WrongSign(LinearSheetSource):
        def observe(self):
            obs = super().observe()
            return Observation(obs.points, -obs.error)  # ‖e‖ climbs from the first action

    opts = dataclasses.replace(config.control, return_to=mode, increment_frame=frame)
    cfg = dataclasses.replace(config, control=opts)
    result, bound, stubs = run(cfg, tmp_path, source_factory=WrongSign)
    assert result.reason is StopReason.DIVERGED
    back = [r for r in result.iterations if r.phase == "return"]
    assert back and result.iterations[-len(back) :] == tuple(back)  # the last moves
    check_motion_stayed_safe(bound, stubs)  # within the per-step limits all the way
    # the best held ‖e‖ is before the first control action (k = 2B), after the exploration
    explored = {
        r.gripper: Pose.from_values(r.target) for r in result.iterations if r.phase == "explore"
    }
    for name, stub in stubs.items():
        dt, dr = pose_difference(stub.moves[-1], explored[name])
        assert dt < 2e-3 and math.degrees(dr) < 1e-3
    assert result.final_norm == pytest.approx(result.control_norms[0], rel=1e-3)
    assert summary_reason(tmp_path) == "diverged"
    assert f"diverged; to the best poses (return_to: {mode})" in caplog.text


def summary_reason(tmp_path):
    return json.loads((tmp_path / "run" / "summary.json").read_text())["reason"]


@pytest.mark.parametrize("mode", ["best", "mean"])
def test_return_to_is_off_by_default_and_after_a_fault(config, tmp_path, mode):
    assert config.control.return_to == "none"
    opts = dataclasses.replace(config.control, return_to=mode, plateau_iterations=8)
    faults = {"right": [Fault("drop", code=1, after=14)]}  # during control
    result, _, _ = run(dataclasses.replace(config, control=opts), tmp_path, faults=faults)
    assert result.reason is StopReason.FAULT
    assert not [r for r in result.iterations if r.phase == "return"]


class _ConstantError(LinearSheetSource):
    """‖e‖ never changes while the grippers move: a plateau after plateau_iterations."""

    def observe(self):
        obs = super().observe()
        e = np.random.default_rng(self.n_observations).normal(0, 1e-4, obs.error.shape)
        e[:30] += 0.05
        return Observation(obs.points, e)


def _poses_at_each_norm(result, bound):
    """The robots' nominal poses before the first control action and after each."""
    now = {r.name: r.home for r in bound.robots}
    snaps = []
    for r in result.iterations:
        if r.phase == "control" and not snaps:
            snaps.append(dict(now))
        if r.phase in ("explore", "control"):
            now[r.gripper] = Pose.from_values(r.target)
        if r.phase == "control":
            snaps.append(dict(now))
    return snaps


@pytest.mark.parametrize(("mode", "moves_back"), [("mean", True), ("none", False)])
def test_after_a_plateau_return_to_mean_goes_to_the_windows_mean_pose(
    config, tmp_path, mode, moves_back, caplog
):
    caplog.set_level("INFO", logger="tcmap_cli.control.loop")
    w = 8
    opts = dataclasses.replace(config.control, return_to=mode, plateau_iterations=w, stop_ratio=0.0)
    result, bound, stubs = run(
        dataclasses.replace(config, control=opts), tmp_path, source_factory=_ConstantError
    )
    assert result.reason is StopReason.PLATEAU
    back = [r for r in result.iterations if r.phase == "return"]
    assert bool(back) is moves_back
    if not moves_back:
        return
    assert result.iterations[-len(back) :] == tuple(back)  # the last moves
    check_motion_stayed_safe(bound, stubs)
    window = _poses_at_each_norm(result, bound)[-(w + 1) :]
    assert len(window) == w + 1
    for name, stub in stubs.items():
        mean = mean_pose([p[name] for p in window])
        dt, dr = pose_difference(stub.moves[-1], mean)
        assert dt < 2e-3 and math.degrees(dr) < 1e-3, (name, dt, dr)
        # the control moves went somewhere: the mean is not the last pose
        assert pose_difference(window[-1][name], mean)[0] > 0.5, name
    assert summary_reason(tmp_path) == "plateau"
    assert "plateau; to the mean poses (return_to: mean)" in caplog.text


def test_after_max_iterations_return_to_mean_stays(config, tmp_path):
    opts = dataclasses.replace(config.control, return_to="mean", plateau_iterations=100)
    result, _, _ = run(dataclasses.replace(config, control=opts), tmp_path)
    assert result.reason is StopReason.MAX_ITERATIONS
    assert not [r for r in result.iterations if r.phase == "return"]


def _failing_after(n, exc):
    class Failing(LinearSheetSource):
        def observe(self):
            if self.n_observations >= n:
                raise exc
            return super().observe()

    return Failing


def test_source_ended_stops_cleanly(config, tmp_path):
    from tcmap_cli.control.loop import SourceEnded

    result, _, stubs = run(config, tmp_path, source_factory=_failing_after(15, SourceEnded()))
    assert result.reason is StopReason.SOURCE_ENDED
    # the 15th move was sent, its observation found the source ended
    assert result.n_moves_sent == 15 == sum(len(moves_of(s)) for s in stubs.values())
    assert len(result.iterations) == 14
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["reason"] == "source_ended"


@pytest.mark.parametrize("exc", [StopIteration(), ZeroDivisionError("bug")])
def test_a_bug_in_the_source_halts_the_cell_finishes_the_logs_and_is_raised(config, tmp_path, exc):
    # a stray StopIteration is a bug, not the end of the source
    with pytest.raises(type(exc)):
        run(config, tmp_path, source_factory=_failing_after(5, exc))
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["reason"] == "fault" and "internal error" in summary["message"]
    assert summary["n_moves_sent"] == 5
    assert len((tmp_path / "run" / "iterations.jsonl").read_text().splitlines()) == 4


def test_plateau_stops_with_its_reason(config, tmp_path):
    # steps clamped to 0.02 mm / 0.01 deg: ‖e‖ barely moves, a plateau within 8 iterations
    robots = tuple(
        dataclasses.replace(
            r,
            step_limits=dataclasses.replace(r.step_limits, translation_mm=0.02, rotation_deg=0.01),
        )
        for r in config.robots
    )
    opts = dataclasses.replace(
        config.control, plateau_iterations=8, plateau_improvement=0.02, explore_translation_mm=0.02,
        explore_rotation_deg=0.01,
    )  # fmt: skip
    cfg = dataclasses.replace(config, robots=robots, control=opts)
    result, _, _ = run(cfg, tmp_path)
    assert result.reason is StopReason.PLATEAU
    norms = result.control_norms
    assert len(norms) - 1 == 8 + 1 or min(norms[-8:]) > 0.98 * min(norms[:-8])
    assert len(norms) - 1 < config.control.max_iterations


@pytest.mark.parametrize("forgetting", [1.0, 0.8])
def test_adaptive_step_caps_actions_by_the_error_and_still_converges(config, tmp_path, forgetting):
    c = 1.5
    opts = dataclasses.replace(config.control, adaptive_step=c, forgetting=forgetting)
    result, _, _ = run(dataclasses.replace(config, control=opts), tmp_path)
    assert result.reason is StopReason.MAX_ITERATIONS and result.reduction >= 0.6
    t, r = opts.explore_translation_mm / 1000, math.radians(opts.explore_rotation_deg)
    ctrl = [rec for rec in result.iterations if rec.phase == "control"]
    norms = result.control_norms  # ‖e‖ before each control action, then after the last
    bound = 0
    for rec, before in zip(ctrl, norms, strict=False):
        size = max(np.linalg.norm(rec.u[:3]) / t, np.linalg.norm(rec.u[3:]) / r)
        assert size <= c * before / norms[0] + 1e-9  # the example has no dither
        bound += size > 0.99 * c * before / norms[0]
    assert bound >= 3  # the cap did act


@pytest.mark.parametrize(
    "changes",
    [
        {"jacobian_update": "broyden"},
        {"jacobian_update": "broyden", "broyden_gain": 0.5, "broyden_refill": 5},
        {"jacobian_update": "broyden", "broyden_min_step": 1.0},
        {"jacobian_update": "secant", "broyden_gain": 0.5},
    ],
)
def test_rank_one_jacobian_updates_converge_like_the_buffer(config, tmp_path, changes):
    opts = dataclasses.replace(config.control, **changes)
    result, bound, stubs = run(dataclasses.replace(config, control=opts), tmp_path)
    assert result.reason is StopReason.MAX_ITERATIONS
    assert result.reduction >= 0.6, result.summary()
    check_motion_stayed_safe(bound, stubs)


@pytest.mark.parametrize(
    "changes",
    [
        {"prior": "points"},
        {"prior": "fit_kernel"},
        {"prior": "kernel", "prior_kernel": 1.0, "prior_weight": 1e6},  # the prior alone
        {"prior": "kernel", "increment_frame": IncrementFrame.TOOL, "buffer_size": 6},
    ],
)
def test_the_rigid_prior_converges_on_the_linear_sheet(config, tmp_path, changes):
    # the sheet moves each point by a Gaussian weight × the gripper's rigid motion: the prior's
    # model (the kernel of length √2 σ = 170 mm, about 1 × the sheet's RMS radius)
    opts = dataclasses.replace(config.control, **changes)
    result, bound, stubs = run(dataclasses.replace(config, control=opts), tmp_path)
    assert result.reason is StopReason.MAX_ITERATIONS
    assert result.reduction >= 0.6, result.summary()
    check_motion_stayed_safe(bound, stubs)


def test_a_prior_without_grasps_is_refused_before_any_motion(config, tmp_path):
    class NoGrasps:
        def __init__(self, robots, poses):
            self.inner = LinearSheetSource(robots, poses)

        def observe(self):
            return self.inner.observe()

        def close(self):
            pass

    opts = dataclasses.replace(config.control, prior="points")
    result, _, _ = run(dataclasses.replace(config, control=opts), tmp_path, source_factory=NoGrasps)
    assert result.reason is StopReason.REFUSED and "knows where the grippers hold" in result.message
    assert result.n_moves_sent == 0


def test_observations_whose_mesh_covers_little_of_the_mask_are_reported_not_acted_on(
    config, tmp_path, caplog
):
    class PartlySeen(LinearSheetSource):
        """Observations 3 and 7 (shapes.npz's iteration) lost most of the object's depth."""

        def observe(self):
            obs = super().observe()
            cover = 0.2 if self.n_observations - 1 in (3, 7) else 0.85
            return dataclasses.replace(obs, coverage=cover)

    plain, _, _ = run(config, tmp_path / "plain")
    assert plain.summary()["mask_coverage"]["min"] is None  # no camera: unknown
    assert "of the object's mask" not in caplog.text
    result, _, _ = run(config, tmp_path, source_factory=PartlySeen)
    np.testing.assert_array_equal(result.control_norms, plain.control_norms)
    want = {"threshold": 0.5, "min": 0.2, "low_frames": [3, 7], "low_count": 2}
    assert result.summary()["mask_coverage"] == want
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["mask_coverage"] == want
    lines = [r.getMessage() for r in caplog.records if "of the object's mask" in r.getMessage()]
    assert lines == [
        "in 2 observation(s) (3, 7) the mesh covers less than 50 % of the object's mask "
        "(observation 3: 20 %): no depth on much of the mask, or the mask holds separate "
        "surfaces of which the mesh kept one, so the shape error of those observations rests "
        "on a part of the object and the actions taken on it are likely wrong"
    ]


def test_the_mapping_checks_are_said_when_they_fire_and_at_the_end_not_acted_on(
    config, tmp_path, caplog
):
    """A mapper's results that trip every check: a live line each, the whole run at the end."""
    from tcmap_cli.mapping.checks import CONTROL_WORDING, RunChecks
    from tcmap_cli.mesh import Mesh
    from tests.mapping.test_checks import _frame, _grid

    flat = _grid(0.0)  # 0.01 m², facing the camera
    big = Mesh(flat.vertices * 1.5, flat.faces)  # 2.25× its area, 1.9× the target's

    class Mapped(LinearSheetSource):
        """Observation i's mapper result: big in 2–3, half hidden in 4–7, sliding in 5–10."""

        def observe(self):
            obs = super().observe()
            i = self.n_observations - 1
            mesh = big if i in (2, 3) else flat
            motion = (0.05, 0.0, 0.0) if 5 <= i <= 10 else (0.0, 0.0, 0.0)
            frame = _frame(mesh, 5 if 4 <= i <= 7 else 0, motion=motion if i else None)
            return dataclasses.replace(obs, mapped=frame)

    def run_checked(out):
        with run_stubs(config, ephemeral=True) as (bound, stubs):

            def poses():
                return {r.name: stubs[r.name].tcp_pose(r.tool, r.work_object) for r in bound.robots}

            log = RunLog(out)
            with RobotCell(bound, log.trace) as cell:
                cell.connect()
                checks = RunChecks(0.012, True, CONTROL_WORDING)
                return run_control(Mapped(bound.robots, poses), cell, bound.control, log,
                                   checks=checks)  # fmt: skip

    plain, _, _ = run(config, tmp_path / "plain")
    assert plain.summary()["slide_speed"] is None  # no mapper: not checked
    result = run_checked(tmp_path / "run")
    np.testing.assert_array_equal(result.control_norms, plain.control_norms)
    said = [r.getMessage() for r in caplog.records if r.name == "tcmap_cli.control.loop"]
    live, end = said[:4], said[4:]
    # each check once, the observation it fired, with the observations so far
    assert [line.rsplit(" (observation ", 1)[1] for line in live] == [
        "2; the run goes on)",
        "6; the run goes on)",
        "6; the run goes on)",
        "9; the run goes on)",
    ]
    assert live[0].startswith("in 1 observation(s) (2) the retrieved surface is larger")
    assert live[3].startswith("in 5 consecutive observation(s) (5, 6, 7, 8, 9) the surface")
    assert end == [
        "in 2 observation(s) (2, 3) the retrieved surface is larger than the whole target "
        "(1.88× its area in observation 2), while it holds only the object's visible side (at "
        "most 0.97× on the test recordings): the mask likely holds something besides the "
        "object (a touching object of its colour) or the target lacks part of the object or is "
        "at another scale, so the shape error and the actions taken on it are likely wrong: "
        "check the mask with `tcmap info --preview`, and the target",
        "in 4 observation(s) (4, 5, 6, 7) tracked points went out of view (up to 50 %) beside "
        "surface that faces the camera (|cos| 0.99 in observation 4), with no occluder or "
        "image border near: the colour test likely dropped a shaded or differently lit part "
        "of the object, or that part went under a surface flush with it (a table), so those "
        "points are carried estimates and the shape error there drifts: check the light and "
        "the object's contact with the table, or widen the perception's tolerance",
        "in 4 observation(s) (4, 5, 6, 7) more than 40 % of the tracked points were out of "
        "view (up to 50 %, observation 4): their positions and shape error there are "
        "estimates carried from the observations before, not measured, and drift as the "
        "hidden part deforms, so the actions taken on them are likely off: keep the object in "
        "the camera's view",
        "in 6 consecutive observation(s) (5, 6, 7, 8, 9 and 1 more) the surface slid along "
        "itself by 2.5 mesh grid spacings per observation (above 0.7): the tracking falls "
        "behind its material at such speeds, so the tracked points there likely lag and the "
        "shape error drifts: take smaller steps (control alpha, explore_translation_mm)",
    ]
    # the blocks in summary.json, numbered as shapes.npz's iteration
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["surface_area"]["flagged_frames"] == [2, 3]
    assert summary["hidden_share"]["flagged_frames"] == [4, 5, 6, 7]
    assert summary["slide_speed"]["longest_run"] == 6
    assert len(summary["hidden_facing"]["per_frame"]) == len(result.iterations) + 1
    its = [json.loads(s) for s in (tmp_path / "run" / "iterations.jsonl").read_text().splitlines()]
    assert all(it["timings_ms"]["checks"] >= 0 for it in its)
