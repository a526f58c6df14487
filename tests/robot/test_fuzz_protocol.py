"""Fuzzed open_abb replies and replay traces: a valid reply / trace, or a RobotLinkError."""

from __future__ import annotations

import json

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from tcmap_cli.robot.protocol import (
    Code,
    ScanStatus,
    parse_pose_data,
    parse_robot_info,
    scan_reply,
)
from tcmap_cli.robot.stub import load_replay
from tests.fuzzing import fuzz, parse_or_tcmap_error

CODES = [int(c) for c in Code]
#: near-misses of real replies: tokens of the protocol glued at random
TOKENS = ["0", "1", "3", "98", " ", "-", ".", "*", "302.00", "-0.50", "0.707", "1.000", "e5",
          "nan", "inf", "IRB 120", "#", "\r\n", "\x00", "é"]  # fmt: skip
replies = st.one_of(
    st.binary(max_size=80),
    st.lists(st.sampled_from(TOKENS), max_size=20).map(lambda t: "".join(t).encode("utf-8")),
)


@fuzz(400)
@given(code=st.sampled_from(CODES) | st.integers(0, 99), buf=replies)
def test_reply_scanner(code, buf):
    scan = parse_or_tcmap_error(scan_reply, code, buf)
    if scan is None or scan.status is ScanStatus.INCOMPLETE:
        return
    reply = scan.reply
    assert reply.code == code and reply.raw == buf
    if code == Code.GET_POSE and reply.ok:
        pose = parse_or_tcmap_error(parse_pose_data, reply)
        if pose is not None:
            assert np.isfinite(pose.position_mm).all()
            assert abs(np.linalg.norm(pose.quat_wxyz) - 1) < 1e-6
    if code == Code.INFO and reply.ok:
        info = parse_or_tcmap_error(parse_robot_info, reply)
        assert info is None or len(info) == 3


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=10),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=8,
)
exchange = st.fixed_dictionaries(
    {"robot": st.sampled_from(["left", "right"]), "kind": st.just("exchange")},
    optional={"request": json_values, "reply": json_values, "error": json_values},
)
lines = st.one_of(
    exchange.map(json.dumps),
    json_values.map(json.dumps),
    st.text(max_size=40),
)


@fuzz(150)
@given(
    content=st.one_of(
        st.lists(lines, max_size=6).map(lambda ls: "\n".join(ls).encode()),
        st.binary(max_size=200),
    )
)
def test_replay_traces(tmp_path_factory, content):
    path = tmp_path_factory.mktemp("trace") / "trace.jsonl"
    path.write_bytes(content)
    got = parse_or_tcmap_error(load_replay, path, "left")
    if got is not None:
        assert got and all(isinstance(r, str) and (a is None or isinstance(a, str)) for r, a in got)
