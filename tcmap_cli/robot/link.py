"""A TCP client for one robot running open_abb's RAPID server.

Rules: one request in flight per robot; bytes are accumulated until the reply is
complete by its expected token count (a ``recv`` is never taken to be one reply); the echoed
code, ok flag and token count are checked, values must be finite and quaternions unit; connect,
reply and motion have time-outs; after every (re)connect the link pings and checks the answer
first, discarding stale replies the server may still send; on any fault the link goes to
``UNKNOWN``: it refuses every request until :meth:`RobotLink.connect` is called again, and it
never re-sends a move by itself (after a reconnect the caller must read the pose).
"""

from __future__ import annotations

import contextlib
import enum
import logging
import socket
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from tcmap_cli.errors import ControlError, RobotLinkError
from tcmap_cli.robot.pose import Pose
from tcmap_cli.robot.protocol import (
    Code,
    Reply,
    ScanStatus,
    format_pose_params,
    format_request,
    parse_pose_data,
    parse_robot_info,
    scan_reply,
)

__all__ = ["LinkState", "LinkTimeouts", "RobotInfo", "RobotLink", "TraceSink"]

log = logging.getLogger(__name__)

#: receives one dict per event (exchange, fault, connect, stale bytes); must be thread-safe.
TraceSink = Callable[[dict[str, Any]], None]

_PING_REPLY = b"0 1 "
_HANDSHAKE_PINGS = 3


#: a ping reply longer than this is not open_abb's "0 1 " (plus a stale reply or two)
_MAX_PING_REPLY = 4096


def _ping_failed(buf: bytes, reply_s: float) -> Exception:
    """Tell silence from garbage: "no answer" only when nothing at all came back."""
    if not buf:
        return TimeoutError(f"no answer to the connection ping within {reply_s:g} s")
    shown = buf[:40].decode("ascii", "replace")
    more = "…" if len(buf) > 40 else ""
    return RobotLinkError(
        f"the server answered the ping with {shown!r}{more} ({len(buf)} bytes), not open_abb's "
        "'0 1 ': is this port an open_abb server?"
    )


@dataclass(frozen=True)
class LinkTimeouts:
    """Time-outs of a robot link, seconds.

    Attributes
    ----------
    connect_s : TCP connect.
    reply_s : reply to a non-motion request.
    motion_s : reply to a MoveL (the server answers when the motion is finished).
    settle_s : quiet time that confirms a reply whose last token has variable length
        (robot info; a pose whose last number is shorter than 3 decimals).
    """

    connect_s: float = 3.0
    reply_s: float = 2.0
    motion_s: float = 30.0
    settle_s: float = 0.1


class LinkState(enum.Enum):
    """Where a link stands."""

    DISCONNECTED = "disconnected"
    READY = "ready"
    UNKNOWN = "unknown"  # a fault happened: the robot's state is not known
    CLOSED = "closed"


@dataclass(frozen=True)
class RobotInfo:
    """Answer to code 98."""

    serial: str
    software: str
    robot_type: str


class RobotLink:
    """Client for one open_abb server.

    Parameters
    ----------
    name : robot name used in messages and traces.
    host, port : the server's address.
    timeouts : see :class:`LinkTimeouts`.
    trace : optional sink for every request/reply and fault.
    """

    def __init__(
        self,
        name: str,
        host: str,
        port: int,
        timeouts: LinkTimeouts | None = None,
        trace: TraceSink | None = None,
    ) -> None:
        self.name = name
        self.host = host
        self.port = int(port)
        self.timeouts = timeouts or LinkTimeouts()
        self._trace = trace
        self._sock: socket.socket | None = None
        self._lock = threading.Lock()
        self._state = LinkState.DISCONNECTED
        self.n_moves_sent = 0

    # -- state ---------------------------------------------------------------------------------

    @property
    def state(self) -> LinkState:
        """Current :class:`LinkState`."""
        return self._state

    def _emit(self, kind: str, **fields: Any) -> None:
        if self._trace is not None:
            self._trace({"t": time.time(), "robot": self.name, "kind": kind, **fields})

    def _fault(self, err: Exception, request: bytes | None = None) -> RobotLinkError:
        """Mark the robot unknown, drop the socket, and build the error to raise."""
        self._state = LinkState.UNKNOWN
        self._drop_socket()
        msg = f"robot {self.name} ({self.host}:{self.port}): {err}"
        if request is not None:
            msg += f" (request {request.decode('ascii', 'replace')!r}); robot state unknown"
        self._emit("fault", error=msg)
        log.info("%s", msg)
        return RobotLinkError(msg)

    def _drop_socket(self) -> None:
        if self._sock is not None:
            with contextlib.suppress(OSError):
                self._sock.close()
            self._sock = None

    # -- connection ----------------------------------------------------------------------------

    def connect(self) -> None:
        """(Re)connect, discard stale bytes and check a ping; state READY on success.

        Raises
        ------
        RobotLinkError
            If the connection cannot be made within ``connect_s`` or the ping is not answered
            ``"0 1 "`` after discarding stale replies.
        """
        if not self._lock.acquire(blocking=False):
            msg = f"robot {self.name}: cannot connect while a request is in flight"
            raise RobotLinkError(msg)
        try:
            self._drop_socket()
            try:
                self._sock = socket.create_connection(
                    (self.host, self.port), timeout=self.timeouts.connect_s
                )
                self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            except OSError as err:
                raise self._fault(RobotLinkError(f"cannot connect: {err}")) from err
            self._emit("connect", host=self.host, port=self.port)
            self._handshake()
            self._state = LinkState.READY
        finally:
            self._lock.release()

    def _drain(self, quiet_s: float, max_s: float) -> bytes:
        """Read whatever arrives until ``quiet_s`` passes with nothing (at most ``max_s``)."""
        assert self._sock is not None
        got = b""
        end = time.monotonic() + max_s
        while time.monotonic() < end:
            self._sock.settimeout(quiet_s)
            try:
                chunk = self._sock.recv(4096)
            except TimeoutError:
                break
            if not chunk:
                msg = "connection closed by the server"
                raise RobotLinkError(msg)
            got += chunk
        return got

    def _handshake(self) -> None:
        assert self._sock is not None
        t = self.timeouts
        try:
            for _ in range(_HANDSHAKE_PINGS):
                stale = self._drain(t.settle_s, t.reply_s)
                if stale:
                    self._emit("stale", data=stale.decode("ascii", "replace"))
                req = format_request(Code.PING)
                self._sock.settimeout(t.reply_s)
                self._sock.sendall(req)
                buf = b""
                end = time.monotonic() + t.reply_s
                while not buf.endswith((_PING_REPLY, b"0 0 ")):
                    remaining = end - time.monotonic()
                    if remaining <= 0 or len(buf) > _MAX_PING_REPLY:
                        raise _ping_failed(buf, t.reply_s)
                    self._sock.settimeout(remaining)
                    try:
                        chunk = self._sock.recv(4096)
                    except TimeoutError as err:
                        raise _ping_failed(buf, t.reply_s) from err
                    if not chunk:
                        msg = "connection closed by the server during the ping"
                        raise RobotLinkError(msg)
                    buf += chunk
                self._emit("exchange", request=req.decode(), reply=buf.decode("ascii", "replace"))
                if buf == _PING_REPLY:
                    return
                # A stale reply came before (or merged with) the ping's: ping again.
                self._emit("stale", data=buf.decode("ascii", "replace"))
            msg = f"ping not answered cleanly after {_HANDSHAKE_PINGS} attempts"
            raise RobotLinkError(msg)
        except (OSError, RobotLinkError, ControlError) as err:
            raise self._fault(err) from err

    def close(self) -> None:
        """Send 99 (close) if the link is idle and ready, then close the socket (idempotent)."""
        got = self._lock.acquire(timeout=0.5)
        try:
            if got and self._state is LinkState.READY and self._sock is not None:
                with contextlib.suppress(OSError):
                    self._sock.settimeout(self.timeouts.reply_s)
                    self._sock.sendall(format_request(Code.CLOSE))
                    self._emit("exchange", request="99 #", reply=None)
            self._drop_socket()
            self._state = LinkState.CLOSED
        finally:
            if got:
                self._lock.release()

    def __enter__(self) -> RobotLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- requests ------------------------------------------------------------------------------

    def request(
        self,
        code: int,
        params: Sequence[float] = (),
        decimals: Sequence[int] = (),
        *,
        timeout_s: float | None = None,
    ) -> Reply:
        """Send one request and wait for its complete reply.

        Raises
        ------
        RobotLinkError
            If another request is in flight, the link is not READY, or on time-out, dropped
            connection, wrong code, ok = 0, malformed or extra bytes (state becomes UNKNOWN).
        ControlError
            If the request cannot be encoded (nothing is sent then).
        """
        req = format_request(code, params, decimals)  # may raise ControlError: nothing sent
        if not self._lock.acquire(blocking=False):
            msg = f"robot {self.name}: a request is already in flight; refusing {req!r}"
            raise RobotLinkError(msg)
        try:
            if self._state is not LinkState.READY or self._sock is None:
                msg = (
                    f"robot {self.name} is {self._state.value}: refusing {req.decode()!r} "
                    "(reconnect and read the pose first)"
                )
                raise RobotLinkError(msg)
            return self._exchange(int(code), req, timeout_s or self.timeouts.reply_s)
        finally:
            self._lock.release()

    def _exchange(self, code: int, req: bytes, timeout_s: float) -> Reply:
        sock = self._sock
        assert sock is not None
        t0 = time.monotonic()
        buf = b""
        chunks = 0
        try:
            sock.settimeout(timeout_s)
            if code == Code.MOVE_L:
                self.n_moves_sent += 1  # counted before sending: a partial send may still move
            sock.sendall(req)
            deadline = t0 + timeout_s
            settle_until: float | None = None
            while True:
                now = time.monotonic()
                if settle_until is not None:
                    wait = settle_until - now
                    if wait <= 0:
                        break
                else:
                    wait = deadline - now
                    if wait <= 0:
                        msg = f"no complete reply within {timeout_s:g} s (got {buf!r})"
                        raise TimeoutError(msg)
                sock.settimeout(wait)
                try:
                    chunk = sock.recv(4096)
                except TimeoutError as err:
                    if settle_until is not None:
                        break
                    msg = f"no complete reply within {timeout_s:g} s (got {buf!r})"
                    raise TimeoutError(msg) from err
                if not chunk:
                    msg = f"connection closed by the server (got {buf!r})"
                    raise RobotLinkError(msg)
                buf += chunk
                chunks += 1
                scan = scan_reply(code, buf)
                if scan.status is ScanStatus.COMPLETE:
                    break
                settle_until = (
                    time.monotonic() + self.timeouts.settle_s
                    if scan.status is ScanStatus.SETTLE
                    else None
                )
            scan = scan_reply(code, buf)
            if scan.reply is None or scan.status is ScanStatus.INCOMPLETE:
                msg = f"incomplete reply {buf!r}"
                raise RobotLinkError(msg)
            reply = scan.reply
            if not reply.ok:
                msg = f"server answered ok=0 (bad message) {buf!r}"
                raise RobotLinkError(msg)
        except (OSError, RobotLinkError) as err:
            self._emit(
                "exchange", request=req.decode(), reply=buf.decode("ascii", "replace"),
                ms=1000 * (time.monotonic() - t0), chunks=chunks, error=str(err),
            )  # fmt: skip
            raise self._fault(err, req) from err
        except BaseException:  # Ctrl-C while waiting: the robot may still be moving
            self._state = LinkState.UNKNOWN
            self._drop_socket()
            self._emit("fault", error=f"interrupted while waiting for {req.decode()!r}")
            raise
        self._emit(
            "exchange", request=req.decode(), reply=reply.raw.decode("ascii"),
            ms=1000 * (time.monotonic() - t0), chunks=chunks,
        )  # fmt: skip
        return reply

    # -- commands ------------------------------------------------------------------------------

    def ping(self) -> None:
        """Code 00."""
        self.request(Code.PING)

    def read_pose(self) -> Pose:
        """Code 03: the TCP pose in the work-object frame (mm, quaternion w x y z)."""
        reply = self.request(Code.GET_POSE)
        try:
            return parse_pose_data(reply)
        except RobotLinkError as err:
            raise self._fault(err, b"03 #") from err

    def move_linear(self, target: Pose) -> None:
        """Code 01: MoveL to an absolute target; returns when the server reports it finished.

        The caller is responsible for safety checks (:mod:`tcmap_cli.robot.safety`). On any
        fault the link is UNKNOWN and the move is never re-sent.
        """
        params, decs = format_pose_params(target)
        self.request(Code.MOVE_L, params, decs, timeout_s=self.timeouts.motion_s)

    def set_tool(self, tool: Pose) -> None:
        """Code 06: tool frame relative to the flange (mm, quaternion)."""
        params, decs = format_pose_params(tool)
        self.request(Code.SET_TOOL, params, decs)

    def set_work_object(self, wobj: Pose) -> None:
        """Code 07: work-object (object) frame relative to the user frame (mm, quaternion)."""
        params, decs = format_pose_params(wobj)
        self.request(Code.SET_WOBJ, params, decs)

    def set_speed(self, tcp_mm_s: float, ori_deg_s: float) -> None:
        """Code 08: TCP speed (mm/s) and orientation speed (deg/s); external axes the same."""
        self.request(Code.SET_SPEED, [tcp_mm_s, ori_deg_s, tcp_mm_s, ori_deg_s], [2, 2, 2, 2])

    def set_zone(
        self, fine: bool, pzone_tcp_mm: float = 0.0, pzone_ori_mm: float = 0.0,
        zone_ori_deg: float = 0.0,
    ) -> None:  # fmt: skip
        """Code 09: ``1 0 0 0`` for a fine point, else ``0 pzone_tcp pzone_ori zone_ori``."""
        if fine:
            self.request(Code.SET_ZONE, [1, 0, 0, 0], [0, 0, 0, 0])  # "09 1 0 0 0 #"
        else:
            self.request(Code.SET_ZONE, [0, pzone_tcp_mm, pzone_ori_mm, zone_ori_deg], [0, 3, 3, 3])

    def robot_info(self) -> RobotInfo:
        """Code 98: serial number, RobotWare version, robot type."""
        reply = self.request(Code.INFO)
        try:
            return RobotInfo(*parse_robot_info(reply))
        except RobotLinkError as err:
            raise self._fault(err, b"98 #") from err
