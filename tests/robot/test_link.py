import socket
import time

import numpy as np
import pytest

from tcmap_cli.errors import RobotLinkError
from tcmap_cli.robot.link import LinkState, LinkTimeouts, RobotLink
from tcmap_cli.robot.pose import Pose

FAST = LinkTimeouts(connect_s=2.0, reply_s=1.0, motion_s=0.5, settle_s=0.03)
POSE = b"3 1 302.00 -0.50 558.00 0.707 0.000 0.707 0.000"


def answer(mapping):
    """Script from {request code: action}; ping always answered."""

    def script(req):
        code = req.split(" ")[0]
        if code == "00":
            return b"0 1 "
        return mapping.get(code, "drop")

    return script


def make_link(server, trace=None):
    link = RobotLink("r1", "127.0.0.1", server.port, FAST, trace)
    link.connect()
    return link


def test_split_replies_are_accumulated(scripted):
    chunks = [(POSE[i : i + 1], 0.001) for i in range(len(POSE))]
    srv = scripted(answer({"03": chunks, "01": [(b"1", 0.01), (b" 1", 0.01), (b" ", 0.01)]}))
    events = []
    link = make_link(srv, events.append)
    pose = link.read_pose()
    np.testing.assert_allclose(pose.position_mm, [302.0, -0.5, 558.0])
    link.move_linear(pose)
    assert link.state is LinkState.READY
    ex = [e for e in events if e["kind"] == "exchange"]
    assert ex[-2]["reply"] == POSE.decode() and ex[-2]["chunks"] > 1
    assert ex[-1]["request"].startswith("01 302.000 -0.500 558.000 ")
    link.close()
    assert link.state is LinkState.CLOSED
    time.sleep(0.05)
    assert srv.requests[-1] == "99 #"


def test_info_with_variable_length_type_settles(scripted):
    srv = scripted(answer({"98": [(b"98 1 12-3*6.10*IRB", 0.0), (b" 120-3/0.6", 0.01)]}))
    link = RobotLink("r1", "127.0.0.1", srv.port, LinkTimeouts(reply_s=1.0, settle_s=0.25))
    link.connect()
    assert link.robot_info().robot_type == "IRB 120-3/0.6"


@pytest.mark.parametrize(
    ("action", "match"),
    [
        (b"3 1 ", "echoed code '3' is not 1"),
        (b"1 0 ", "ok=0"),
        ("silent", "no complete reply within 0.5 s"),
        ("drop", "connection closed by the server"),
        (b"1 1 1 1 ", "stale or merged"),
        ([(b"1 ", 0.0)], "no complete reply"),
    ],
)
def test_move_faults_mark_unknown_and_are_never_resent(scripted, action, match):
    srv = scripted(answer({"01": action, "03": POSE}))
    link = make_link(srv)
    target = Pose([300.0, 0.0, 500.0], [1, 0, 0, 0])
    with pytest.raises(RobotLinkError, match=match):
        link.move_linear(target)
    assert link.state is LinkState.UNKNOWN
    n = len(srv.requests)
    with pytest.raises(RobotLinkError, match="is unknown: refusing"):
        link.move_linear(target)
    with pytest.raises(RobotLinkError, match="is unknown"):
        link.read_pose()
    time.sleep(0.05)
    assert len(srv.requests) == n  # nothing more went out
    assert sum(r.startswith("01") for r in srv.requests) == 1


def test_bad_pose_values_are_faults(scripted):
    srv = scripted(answer({"03": b"3 1 1.00 2.00 3.00 0.500 0.000 0.000 0.000"}))
    link = make_link(srv)
    with pytest.raises(RobotLinkError, match="not a unit quaternion"):
        link.read_pose()
    assert link.state is LinkState.UNKNOWN


def test_reconnect_discards_stale_reply(scripted):
    # The server re-sends the reply it could not deliver (RAPID's RETRY of SocketSend).
    srv = scripted(answer({"03": POSE}), on_connect=POSE)
    events = []
    link = make_link(srv, events.append)
    assert any(e["kind"] == "stale" for e in events)
    assert link.read_pose().position_mm[0] == pytest.approx(302.0)


def test_stale_reply_merged_with_ping_is_discarded(scripted):
    state = {"first": True}

    def script(req):
        if req.startswith("00") and state["first"]:
            state["first"] = False
            return [(b"1 1 0 1 ", 0.0)]  # stale move reply + ping reply in one segment
        return b"0 1 " if req.startswith("00") else POSE

    srv = scripted(script)
    link = make_link(srv)
    assert link.state is LinkState.READY
    assert srv.requests[:2] == ["00 #", "00 #"]


def test_connect_refused_and_timeouts(scripted):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    link = RobotLink("r9", "127.0.0.1", port, FAST)
    with pytest.raises(RobotLinkError, match=r"r9 .*cannot connect"):
        link.connect()
    assert link.state is LinkState.UNKNOWN
    silent = scripted(lambda req: "silent")
    link2 = RobotLink("r2", "127.0.0.1", silent.port, FAST)
    with pytest.raises(RobotLinkError, match="no answer to the connection ping"):
        link2.connect()
    # a server that answers, but not open_abb (an HTTP server, say): not reported as silence
    http = scripted(lambda req: [(b"HTTP/1.1 400 Bad Request\r\n\r\n", 0.0)])
    link3 = RobotLink("r3", "127.0.0.1", http.port, FAST)
    with pytest.raises(
        RobotLinkError,
        match=r"r3 .*answered the ping with 'HTTP/1\.1 400 Bad Request\\r\\n\\r\\n' \(28 bytes\), "
        r"not open_abb's '0 1 '",
    ):
        link3.connect()


def test_one_request_in_flight(scripted):
    import threading

    srv = scripted(answer({"03": [(POSE, 0.3)]}))
    link = make_link(srv)
    errors = []
    t = threading.Thread(target=link.read_pose)
    t.start()
    time.sleep(0.05)
    try:
        link.ping()
    except RobotLinkError as err:
        errors.append(str(err))
    t.join(timeout=2)
    assert errors and "a request is already in flight; refusing b'00 #'" in errors[0]
    assert link.state is LinkState.READY
