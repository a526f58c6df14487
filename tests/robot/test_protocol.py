import math

import numpy as np
import pytest

from tcmap_cli.errors import ControlError, RobotLinkError
from tcmap_cli.robot.pose import (
    IncrementFrame,
    Pose,
    compose_increment,
    increment_between,
    pose_difference,
)
from tcmap_cli.robot.protocol import (
    Code,
    ScanStatus,
    format_pose_data,
    format_pose_params,
    format_reply,
    format_request,
    parse_pose_data,
    parse_robot_info,
    rapid_parse,
    scan_reply,
)

POSE_REPLY = b"3 1 302.00 -0.50 558.00 0.707 0.000 0.707 0.000"


def test_request_formatting_exact():
    assert format_request(Code.PING) == b"00 #"
    assert format_request(Code.CLOSE) == b"99 #"
    pose = Pose([302.0, -0.5, 558.0], [0.5, 0.5, 0.5, 0.5])
    req = format_request(Code.MOVE_L, *format_pose_params(pose))
    assert req == b"01 302.000 -0.500 558.000 0.500000 0.500000 0.500000 0.500000 #"
    assert format_request(Code.SET_ZONE, [1, 0, 0, 0], [0, 3, 3, 3]) == b"09 1 0.000 0.000 0.000 #"
    assert format_request(Code.SET_SPEED, [50, 20, 50, 20], [2] * 4) == (
        b"08 50.00 20.00 50.00 20.00 #"
    )
    # never a negative zero
    assert format_request(Code.SET_TOOL, [-0.0001], [3]) == b"06 0.000 #"
    assert format_request(Code.SET_ZONE, [1, 0, -0.0, 0], [0, 0, 0, 0]) == b"09 1 0 0 0 #"


def test_request_refusals():
    with pytest.raises(ControlError, match="at most 80"):
        format_request(Code.MOVE_L, [123456789.0] * 7, [3] * 7)
    with pytest.raises(ControlError, match="non-finite"):
        format_request(Code.MOVE_L, [math.nan], [3])
    with pytest.raises(ControlError, match="out of range"):
        format_request(100)


def test_scan_complete_replies():
    for code, raw in [(0, b"0 1 "), (1, b"1 1 "), (6, b"6 1 "), (9, b"9 1 "), (3, POSE_REPLY)]:
        scan = scan_reply(code, raw)
        assert scan.status is ScanStatus.COMPLETE, raw
        assert scan.reply is not None and scan.reply.ok and scan.reply.raw == raw
    bad = scan_reply(3, b"3 0 ")
    assert bad.status is ScanStatus.COMPLETE and not bad.reply.ok


def test_scan_every_split_point_is_incomplete_until_the_end():
    for code, raw in [(1, b"1 1 "), (3, POSE_REPLY), (98, b"98 1 12-345*6.10.01*IRB 120")]:
        for cut in range(len(raw)):
            assert scan_reply(code, raw[:cut]).status in (
                ScanStatus.INCOMPLETE,
                ScanStatus.SETTLE,
            ), raw[:cut]
    # only a variable-length tail may "settle": a pose cut inside the last number
    assert scan_reply(3, POSE_REPLY[:-1]).status is ScanStatus.SETTLE
    assert scan_reply(3, POSE_REPLY[:-3]).status is ScanStatus.SETTLE  # "0." still may grow
    assert scan_reply(98, b"98 1 12-345*6.10.01*IRB 120").status is ScanStatus.SETTLE
    assert scan_reply(1, b"1 1").status is ScanStatus.INCOMPLETE


@pytest.mark.parametrize(
    ("code", "raw", "match"),
    [
        (3, b"1 1 ", "echoed code '1' is not 3"),
        (1, b"3 1 ", "echoed code '3' is not 1"),
        (0, b"9", "echoed code '9' is not 0"),
        (1, b"1 2 ", "ok flag '2'"),
        (1, b"1 1 1 1 ", "stale or merged"),
        (0, b"0 1 0 1 ", "stale or merged"),
        (3, POSE_REPLY + b" 1 1 ", "more than 7 values"),
        (3, b"3 1 1.00 abc ", "'abc' is not a number"),
        (1, b"1 \xff ", "non-ASCII"),
    ],
)
def test_scan_refusals(code, raw, match):
    with pytest.raises(RobotLinkError, match=match):
        scan_reply(code, raw)


def test_parse_pose_and_info():
    pose = parse_pose_data(scan_reply(3, POSE_REPLY).reply)
    np.testing.assert_allclose(pose.position_mm, [302.0, -0.5, 558.0])
    np.testing.assert_allclose(np.linalg.norm(pose.quat_wxyz), 1.0)
    info = parse_robot_info(scan_reply(98, b"98 1 12-345*6.10.01*IRB 120").reply)
    assert info == ("12-345", "6.10.01", "IRB 120")
    with pytest.raises(RobotLinkError, match="not a unit quaternion"):
        parse_pose_data(scan_reply(3, b"3 1 1.00 2.00 3.00 0.500 0.000 0.000 0.000").reply)
    with pytest.raises(RobotLinkError, match="NaN or infinite"):
        parse_pose_data(scan_reply(3, b"3 1 1.00 2.00 1e999 1.000 0.000 0.000 0.000").reply)


def test_server_side_parsing_follows_parsemsg():
    assert rapid_parse("01 1 2 3 4 5 6 7 #") == (1.0, [1, 2, 3, 4, 5, 6, 7])
    assert rapid_parse("00 #") == (0.0, [])
    # the last parameter counts only if its space comes before '#'
    assert rapid_parse("01 1 2 3#") == (1.0, [1.0, 2.0])
    assert rapid_parse("03 1 2") == (None, None)  # no '#': corrupt
    assert rapid_parse("xx 1 #") == (None, None)  # unreadable code
    slots = [9.0] * 10
    assert rapid_parse("08 5 zz #", slots) == (8.0, [5.0, 9.0])  # bad value keeps the slot's
    with pytest.raises(IndexError):
        rapid_parse("01 " + "1 " * 11 + "#")


def test_server_reply_bytes():
    assert format_reply(1, True) == b"1 1 "
    assert format_reply(0, False) == b"0 0 "
    pose = Pose([302.004, -0.001, 558.0], [1.0, 0.0, 0.0, 0.0])
    assert format_reply(3, True, format_pose_data(pose)) == (
        b"3 1 302.00 0.00 558.00 1.000 0.000 0.000 0.000"
    )


def test_compose_increment_both_frames():
    from scipy.spatial.transform import Rotation

    r0 = Rotation.from_euler("xyz", [10, -20, 30], degrees=True)
    pose = Pose.from_rotation([300.0, 0.0, 400.0], r0)
    u = np.array([0.001, -0.002, 0.003, 0.01, 0.0, -0.02])
    w = compose_increment(pose, u, IncrementFrame.WOBJ)
    np.testing.assert_allclose(w.position_mm, [301.0, -2.0, 403.0])
    expect = Rotation.from_rotvec(u[3:]) * r0
    assert (w.rotation.inv() * expect).magnitude() < 1e-12
    t = compose_increment(pose, u, IncrementFrame.TOOL)
    np.testing.assert_allclose(t.position_mm, pose.position_mm + r0.apply(1000 * u[:3]))
    assert ((r0 * Rotation.from_rotvec(u[3:])).inv() * t.rotation).magnitude() < 1e-12
    dt, dr = pose_difference(pose, w)
    assert dt == pytest.approx(1000 * np.linalg.norm(u[:3]))
    assert dr == pytest.approx(np.linalg.norm(u[3:]), rel=1e-9)
    with pytest.raises(ControlError, match="6 finite numbers"):
        compose_increment(pose, [0, 0, 0, np.nan, 0, 0])


@pytest.mark.parametrize("frame", [IncrementFrame.WOBJ, IncrementFrame.TOOL])
def test_increment_between_inverts_compose_increment(frame):
    from scipy.spatial.transform import Rotation

    a = Pose.from_rotation([300.0, 0.0, 400.0], Rotation.from_euler("xyz", [10, -20, 30], True))
    u = np.array([0.004, -0.002, 0.003, 0.3, -0.1, 0.2])
    b = compose_increment(a, u, frame)
    np.testing.assert_allclose(increment_between(a, b, frame), u, atol=1e-12)
    np.testing.assert_allclose(increment_between(a, a, frame), 0.0, atol=1e-12)
