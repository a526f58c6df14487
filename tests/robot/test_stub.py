import json
import socket
import time

import numpy as np
import pytest
import yaml

from tcmap_cli.control.config import example_config_text, parse_config
from tcmap_cli.errors import ConfigError, RobotLinkError
from tcmap_cli.robot.link import LinkState, LinkTimeouts, RobotLink
from tcmap_cli.robot.pose import Pose, pose_difference
from tcmap_cli.robot.stub import Fault, StubRobot, load_replay, run_stubs

FAST = LinkTimeouts(connect_s=2.0, reply_s=1.0, motion_s=0.5, settle_s=0.05)


def raw_exchange(sock, req: bytes, n_expected: int, timeout=1.0) -> bytes:
    sock.sendall(req)
    got = b""
    end = time.monotonic() + timeout
    while len(got) < n_expected and time.monotonic() < end:
        sock.settimeout(max(end - time.monotonic(), 0.01))
        try:
            got += sock.recv(4096)
        except TimeoutError:
            break
    return got


@pytest.fixture
def stub():
    with StubRobot("r1", flange=Pose([300, 0, 500], [0, 0, 1, 0])) as s:
        yield s


def test_byte_exact_replies(stub):
    with socket.create_connection(("127.0.0.1", stub.port), timeout=1) as s:
        assert raw_exchange(s, b"00 #", 4) == b"0 1 "
        assert raw_exchange(s, b"03 #", 47) == b"3 1 300.00 0.00 500.00 0.000 0.000 1.000 0.000"
        assert raw_exchange(s, b"01 310 0 500 0 0 1 0 #", 4) == b"1 1 "
        assert raw_exchange(s, b"09 1 0 0 0 #", 4) == b"9 1 "
        assert raw_exchange(s, b"08 50 20 #", 4) == b"8 1 "
        assert stub.speed[:2] == (50.0, 20.0)
        assert raw_exchange(s, b"98 #", 40) == b"98 1 120-000001*6.10.01.00*IRB 120-3/0.6"
        assert raw_exchange(s, b"01 1 2 3 #", 4) == b"1 0 "  # wrong parameter count
        assert raw_exchange(s, b"42 #", 5) == b"42 0 "  # illegal instruction code
        assert raw_exchange(s, b"03 1 2", 4, timeout=0.2) == b""  # no '#': waits for more
        assert raw_exchange(s, b" #", 4) == b"3 0 "  # "03 1 2 #": 03 with 2 params: bad
        assert raw_exchange(s, b"zz #", 4) == b"3 0 "  # unreadable code: previous code, ok=0
        s.sendall(b"99 #")
        s.settimeout(1)
        assert s.recv(10) == b""  # close: no reply, connection closed
    # and it accepts the next client
    with socket.create_connection(("127.0.0.1", stub.port), timeout=1) as s:
        assert raw_exchange(s, b"00 #", 4) == b"0 1 "


def test_tool_and_work_object_frames(stub):
    link = RobotLink("r1", "127.0.0.1", stub.port, FAST)
    link.connect()
    flange = link.read_pose()  # identity tool and wobj at start, as SERVER.mod's Initialize
    np.testing.assert_allclose(flange.position_mm, [300, 0, 500])
    link.set_tool(Pose([0, 0, 100], [1, 0, 0, 0]))
    link.set_work_object(Pose([100, 0, 0], [1, 0, 0, 0]))
    tcp = link.read_pose()
    np.testing.assert_allclose(tcp.position_mm, [200, 0, 400], atol=0.01)  # tool points down
    target = Pose([210, 5, 390], tcp.quat_wxyz)
    link.move_linear(target)
    back = link.read_pose()
    dt, dr = pose_difference(back, target)
    assert dt < 0.01 and dr < 2e-3
    np.testing.assert_allclose(stub.flange_pose().position_mm, [310, 5, 490], atol=1e-9)
    link.set_zone(True)
    assert stub.requests[-1] == "09 1 0 0 0 #" and stub.zone == (True, 0.0, 0.0, 0.0)
    link.set_zone(False, 1.0, 1.5, 0.1)
    assert stub.requests[-1] == "09 0 1.000 1.500 0.100 #" and stub.zone == (False, 1.0, 1.5, 0.1)
    link.set_speed(50, 20)
    assert stub.requests[-1] == "08 50.00 20.00 50.00 20.00 #" and stub.speed[:2] == (50, 20)
    link.close()


def test_only_loopback():
    with pytest.raises(ConfigError, match=r"refusing to listen on 10\.0\.0\.1"):
        StubRobot("x", "10.0.0.1")


@pytest.mark.parametrize("kind", ["split", "delay"])
def test_benign_faults_are_absorbed(stub, kind):
    stub.faults = [Fault(kind, code=3, times=0, delay_s=0.05)]
    link = RobotLink("r1", "127.0.0.1", stub.port, FAST)
    link.connect()
    for _ in range(3):
        np.testing.assert_allclose(link.read_pose().position_mm, [300, 0, 500])


@pytest.mark.parametrize(
    ("kind", "match"),
    [
        ("merge", "stale or merged"),
        ("bad", "ok=0"),
        ("silent", "no complete reply"),
        ("drop", "connection closed"),
    ],
)
def test_move_faults_leave_robot_unknown(stub, kind, match):
    link = RobotLink("r1", "127.0.0.1", stub.port, FAST)
    link.connect()
    here = link.read_pose()
    link.move_linear(
        Pose(here.position_mm + np.array([1.0, 0, 0]), here.quat_wxyz)
    )  # merge needs a previous reply
    stub.faults = [Fault(kind, code=1)]
    with pytest.raises(RobotLinkError, match=match):
        link.move_linear(Pose(here.position_mm + np.array([2.0, 0, 0]), here.quat_wxyz))
    assert link.state is LinkState.UNKNOWN
    n_req = len(stub.requests)
    with pytest.raises(RobotLinkError, match="unknown: refusing"):
        link.move_linear(here)
    assert len(stub.requests) == n_req
    # reconnecting: ping first (stale reply discarded), then the pose tells where it is
    link.connect()
    pose = link.read_pose()
    expect_x = 300 + (1.0 if kind == "bad" else 2.0)
    assert pose.position_mm[0] == pytest.approx(expect_x)
    assert sum(r.startswith("01") for r in stub.requests) == 2  # never re-sent


def test_drop_then_stale_reply_on_reconnect(stub):
    stub.faults = [Fault("drop", code=3)]
    events = []
    link = RobotLink("r1", "127.0.0.1", stub.port, FAST, events.append)
    link.connect()
    with pytest.raises(RobotLinkError, match="connection closed"):
        link.read_pose()
    link.connect()
    stale = [e for e in events if e["kind"] == "stale"]
    assert stale and stale[0]["data"].startswith("3 1 300.00")
    assert link.read_pose().position_mm[2] == pytest.approx(500)


def test_replay_answers_from_trace(tmp_path, stub):
    trace = tmp_path / "trace.jsonl"
    with trace.open("w") as fh:
        link = RobotLink(
            "r1", "127.0.0.1", stub.port, FAST, lambda e: fh.write(json.dumps(e) + "\n")
        )
        link.connect()
        link.read_pose()
        link.move_linear(Pose([301, 0, 500], [0, 0, 1, 0]))
        link.read_pose()
        link.close()
    rec = load_replay(trace, "r1")
    assert rec[0] == ("00 #", "0 1 ") and rec[-1] == ("99 #", None)
    with StubRobot("r1", replay=rec) as rs:
        link = RobotLink("r1", "127.0.0.1", rs.port, FAST)
        link.connect()
        assert link.read_pose().position_mm[0] == pytest.approx(300)
        link.move_linear(Pose([301, 0, 500], [0, 0, 1, 0]))
        assert link.read_pose().position_mm[0] == pytest.approx(301)
        with pytest.raises(RobotLinkError, match="ok=0"):  # not in the recording
            link.ping()
    with pytest.raises(ConfigError, match="no exchanges of robot 'zz'"):
        load_replay(trace, "zz")


def test_run_stubs_from_config_puts_tools_at_home():
    cfg = parse_config(yaml.safe_load(example_config_text()), "irb120.yaml")
    with run_stubs(cfg, ephemeral=True) as (bound, stubs):
        for r in bound.robots:
            assert r.port == stubs[r.name].port != 0
            tcp = stubs[r.name].tcp_pose(r.tool, r.work_object)
            assert pose_difference(tcp, r.home)[0] < 1e-9
    for s in stubs.values():
        assert not s._thread.is_alive()


def test_motion_takes_time_when_asked():
    with StubRobot("r1", flange=Pose([300, 0, 500], [0, 0, 1, 0]), motion_time_scale=1.0) as s:
        link = RobotLink("r1", "127.0.0.1", s.port, FAST)
        link.connect()
        link.set_speed(100, 50)
        t0 = time.monotonic()
        link.move_linear(Pose([310, 0, 500], [0, 0, 1, 0]))  # 10 mm at 100 mm/s
        assert 0.09 < time.monotonic() - t0 < 2.0
        s.motion_time_scale = 100.0  # 10 mm now take 10 s: the 0.5 s motion time-out fires
        with pytest.raises(RobotLinkError, match=r"no complete reply within 0\.5 s"):
            link.move_linear(Pose([300, 0, 500], [0, 0, 1, 0]))  # motion time-out
