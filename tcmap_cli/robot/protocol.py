"""The open_abb RAPID socket protocol (robotics/open_abb, ``RAPID/SERVER.mod``), both sides.

Written by hand: no maintained Python package speaks this protocol; it is a few string rules.

Request (PC → robot): ASCII ``"NN p1 p2 … #"``: a two-digit code, then each parameter followed
by exactly one space, then ``#``; at most 80 characters (RAPID's string limit).

Reply (robot → PC): ``"<code> <ok> <data>"`` where ``<code>`` is the request's code printed
without leading zero (``NumToStr(code, 0)``), ``<ok>`` is 1 (done) or 0 (bad message), and
``<data>`` is empty for most codes. There is **no terminator**: a move answers ``"1 1 "`` (note
the trailing space), a pose read ``"3 1 x y z q1 q2 q3 q4"`` (x y z with 2 decimals, the
quaternion with 3, no trailing space), robot info ``"98 1 serial*software*type"``. Code 99
(close) gets no reply. So a client decides that a reply is complete from the number of tokens
expected for its code (:func:`scan_reply`).

Codes used by tcmap: 00 ping, 01 MoveL (x y z mm, q1..q4), 03 read pose, 06 set tool, 07 set
work object, 08 set speed (v_tcp mm/s, v_ori deg/s, v_leax, v_reax), 09 set zone (``1 0 0 0`` =
fine, else ``0 pzone_tcp pzone_ori zone_ori``), 98 robot info, 99 close.

The server-side helpers (:func:`rapid_parse`, :func:`format_reply`, :func:`rapid_num`) follow
``ParseMsg`` and the reply composition of SERVER.mod; the stub servers use them.
"""

from __future__ import annotations

import enum
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

from tcmap_cli.errors import ControlError, RobotLinkError
from tcmap_cli.robot.pose import Pose

__all__ = [
    "MAX_REQUEST_CHARS",
    "Code",
    "Reply",
    "ReplyScan",
    "ScanStatus",
    "format_pose_data",
    "format_pose_params",
    "format_reply",
    "format_request",
    "parse_pose_data",
    "parse_robot_info",
    "rapid_num",
    "rapid_parse",
    "scan_reply",
]

MAX_REQUEST_CHARS = 80


class Code(enum.IntEnum):
    """Instruction codes of open_abb's SERVER.mod used by tcmap."""

    PING = 0
    MOVE_L = 1
    GET_POSE = 3
    SET_TOOL = 6
    SET_WOBJ = 7
    SET_SPEED = 8
    SET_ZONE = 9
    INFO = 98
    CLOSE = 99


#: data tokens of an ok=1 reply, per code (None: variable, see scan_reply).
_DATA_TOKENS: dict[int, int | None] = {
    Code.PING: 0,
    Code.MOVE_L: 0,
    Code.GET_POSE: 7,
    Code.SET_TOOL: 0,
    Code.SET_WOBJ: 0,
    Code.SET_SPEED: 0,
    Code.SET_ZONE: 0,
    Code.INFO: None,
}

_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")
_LAST_QUAT = re.compile(r"^-?\d+\.\d{3}$")


# ---------------------------------------------------------------------------------------------
# PC side
# ---------------------------------------------------------------------------------------------


def _fmt(value: float, decimals: int) -> str:
    if not math.isfinite(value):
        msg = f"cannot send a non-finite value ({value})"
        raise ControlError(msg)
    s = f"{value:.{decimals}f}"
    if float(s) == 0.0:  # never "-0.000"
        return "0." + "0" * decimals if decimals else "0"
    return s


def format_request(code: int, params: Sequence[float] = (), decimals: Sequence[int] = ()) -> bytes:
    """Encode a request ``"NN p1 p2 … #"``.

    Parameters
    ----------
    code : instruction code (0–99), printed with two digits.
    params : parameter values.
    decimals : decimals per parameter (default 3 for each).

    Raises
    ------
    ControlError
        If a value is not finite or the request would exceed 80 characters.
    """
    if not 0 <= int(code) <= 99:
        msg = f"instruction code {code} is out of range 0..99"
        raise ControlError(msg)
    decs = list(decimals) or [3] * len(params)
    if len(decs) != len(params):
        msg = f"{len(params)} parameters but {len(decs)} decimal counts"
        raise ControlError(msg)
    body = "".join(f"{_fmt(float(v), d)} " for v, d in zip(params, decs, strict=True))
    text = f"{int(code):02d} {body}"
    text += "#"
    if len(text) > MAX_REQUEST_CHARS:
        msg = f"request {text!r} has {len(text)} characters, the server takes at most 80"
        raise ControlError(msg)
    return text.encode("ascii")


def format_pose_params(pose: Pose) -> tuple[list[float], list[int]]:
    """Parameters and decimals for a pose request (01, 06, 07): mm with 3, quaternion with 6."""
    return pose.values.tolist(), [3, 3, 3, 6, 6, 6, 6]


@dataclass(frozen=True)
class Reply:
    """A complete reply.

    Attributes
    ----------
    code : echoed instruction code.
    ok : True for ``ok = 1``.
    data : the data part after ``"<code> <ok> "`` (may be empty).
    raw : the exact bytes received.
    """

    code: int
    ok: bool
    data: str
    raw: bytes


class ScanStatus(enum.Enum):
    """Result of scanning the bytes received so far."""

    INCOMPLETE = "incomplete"  # wait for more bytes
    COMPLETE = "complete"  # a full reply, nothing after it
    SETTLE = "settle"  # complete unless more bytes follow shortly (variable-length last token)


@dataclass(frozen=True)
class ReplyScan:
    """What :func:`scan_reply` found: a status and, unless INCOMPLETE, the reply."""

    status: ScanStatus
    reply: Reply | None = None


def _bad(code: int, buf: bytes, why: str) -> RobotLinkError:
    return RobotLinkError(f"bad reply to code {code:02d}: {why}: {buf!r}")


def scan_reply(code: int, buf: bytes) -> ReplyScan:
    """Decide whether ``buf`` (all bytes received since the request) is one complete reply.

    The reply has no terminator, so completeness is judged by the token count expected for
    ``code``: ``"<code> <ok> "`` for ok = 0 and for codes without data, 7 numbers for 03 (the
    last with 3 decimals: anything shorter may still grow, so it only SETTLEs), and two ``*``
    separators for 98 (the robot type has variable length: SETTLE).

    Raises
    ------
    RobotLinkError
        On a wrong echoed code, an ok other than 0/1, non-ASCII bytes, malformed numbers, or
        bytes beyond the expected reply (a merged/stale reply).
    """
    try:
        text = buf.decode("ascii")
    except UnicodeDecodeError as err:
        raise _bad(code, buf, "non-ASCII bytes") from err
    want = str(int(code))
    first, sp, rest = text.partition(" ")
    if not sp:
        if not want.startswith(first):
            raise _bad(code, buf, f"echoed code {first!r} is not {want}")
        return ReplyScan(ScanStatus.INCOMPLETE)
    if first != want:
        raise _bad(code, buf, f"echoed code {first!r} is not {want}")
    ok_tok, sp, data = rest.partition(" ")
    if not sp:
        if ok_tok not in ("", "0", "1"):
            raise _bad(code, buf, f"ok flag {ok_tok!r} is not 0 or 1")
        return ReplyScan(ScanStatus.INCOMPLETE)
    if ok_tok not in ("0", "1"):
        raise _bad(code, buf, f"ok flag {ok_tok!r} is not 0 or 1")
    ok = ok_tok == "1"
    n_data = _DATA_TOKENS.get(int(code), 0) if ok else 0
    if n_data == 0:
        if data:
            raise _bad(code, buf, f"unexpected bytes after the reply ({data!r}): stale or merged")
        return ReplyScan(ScanStatus.COMPLETE, Reply(int(code), ok, "", bytes(buf)))
    reply = Reply(int(code), ok, data, bytes(buf))
    if n_data is None:  # 98: serial*software*type
        if data.count("*") > 2:
            raise _bad(code, buf, "more than three '*'-separated fields")
        if data.count("*") == 2 and not data.endswith("*"):
            return ReplyScan(ScanStatus.SETTLE, reply)
        return ReplyScan(ScanStatus.INCOMPLETE)
    tokens = data.split(" ")
    for tok in tokens[:-1]:
        if not _NUMBER.match(tok):
            raise _bad(code, buf, f"{tok!r} is not a number")
    last = tokens[-1]
    if last and not _NUMBER.match(last) and not _NUMBER.match(last + "0"):
        raise _bad(code, buf, f"{last!r} is not a number")
    if len(tokens) > n_data:
        raise _bad(code, buf, f"more than {n_data} values: stale or merged reply")
    if len(tokens) < n_data or not last:
        return ReplyScan(ScanStatus.INCOMPLETE)
    if _LAST_QUAT.match(last):
        return ReplyScan(ScanStatus.COMPLETE, reply)
    return ReplyScan(ScanStatus.SETTLE, reply)


def parse_pose_data(reply: Reply) -> Pose:
    """Return the pose in a 03 reply (RobotLinkError on non-finite values, non-unit quaternion)."""
    try:
        values = [float(t) for t in reply.data.split(" ")]
    except ValueError as err:
        raise RobotLinkError(f"pose reply {reply.raw!r} has non-numeric values") from err
    if len(values) != 7:
        msg = f"pose reply {reply.raw!r} has {len(values)} values, expected 7"
        raise RobotLinkError(msg)
    try:
        return Pose.from_values(values)
    except ControlError as err:
        raise RobotLinkError(f"pose reply {reply.raw!r}: {err}") from err


def parse_robot_info(reply: Reply) -> tuple[str, str, str]:
    """Return ``(serial number, RobotWare version, robot type)`` from a 98 reply."""
    parts = reply.data.split("*")
    if len(parts) != 3:
        msg = f"robot info reply {reply.raw!r} does not have 3 '*'-separated fields"
        raise RobotLinkError(msg)
    return parts[0], parts[1], parts[2]


# ---------------------------------------------------------------------------------------------
# server side (used by the stub servers)
# ---------------------------------------------------------------------------------------------


def rapid_num(value: float, decimals: int) -> str:
    """``NumToStr(value, decimals)`` as the server prints numbers (fixed decimals, no "-0")."""
    return _fmt(float(value), decimals) if decimals else str(round(float(value)))


def _str_to_val(tok: str) -> float | None:
    return float(tok) if _NUMBER.match(tok) else None


def rapid_parse(
    msg: str, params: list[float] | None = None
) -> tuple[float | None, list[float] | None]:
    """Parse a request as SERVER.mod's ``ParseMsg`` does.

    Returns ``(code, params)``; ``params`` is None for a corrupt message (no ``#``, or the code
    is unreadable), in which case ``code`` is None when it could not be read (the server then
    keeps its previous code). As in RAPID, a parameter token only counts if the space after it
    comes before ``#``, and an unreadable parameter keeps the previous value of its slot
    (``params``, the server's persistent ``params{10}``; updated in place when given).
    """
    hash_at = msg.find("#")
    if hash_at < 0:
        return None, None
    sp = msg.find(" ")
    code_tok = msg[:sp] if sp >= 0 else msg
    code = _str_to_val(code_tok)
    if code is None:
        return None, None
    slots = params if params is not None else [0.0] * 10
    out: list[float] = []
    ind = sp + 1
    while True:
        nxt = msg.find(" ", ind)
        if nxt < 0 or nxt >= hash_at:
            break
        val = _str_to_val(msg[ind:nxt])
        idx = len(out)
        if idx >= len(slots):  # RAPID: array index out of bounds -> error handler
            msg_ = f"more than {len(slots)} parameters"
            raise IndexError(msg_)
        if val is not None:
            slots[idx] = val
        out.append(slots[idx])
        ind = nxt + 1
    return code, out


def format_reply(code: float, ok: bool, data: str = "") -> bytes:
    """``NumToStr(code,0) + " " + NumToStr(ok,0) + " " + addString`` (no terminator)."""
    return f"{rapid_num(code, 0)} {int(ok)} {data}".encode("ascii")


def format_pose_data(pose: Pose) -> str:
    """Format a 03 reply's data: x y z with 2 decimals, q1..q4 with 3, no trailing space."""
    p, q = pose.position_mm, pose.quat_wxyz
    return " ".join([*(rapid_num(v, 2) for v in p), *(rapid_num(v, 3) for v in q)])
