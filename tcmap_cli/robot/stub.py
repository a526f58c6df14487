"""Fake open_abb servers on 127.0.0.1, one per robot, for tests and simulation.

Each :class:`StubRobot` follows SERVER.mod: it parses requests with the server's ``ParseMsg``
rules (:func:`~tcmap_cli.robot.protocol.rapid_parse`), answers byte-exact replies, and holds
the flange pose, tool, work object, speed and zone. Like RAPID it serves one client at a time,
starts with an identity tool and work object, answers nothing to 99 (and waits for the next
client), and drops the connection where the controller would raise an error (more than 10
parameters, a non-unit quaternion in a MoveL). A connection lost before a reply was delivered
makes it send that stale reply to the next client first (RAPID's error handler RETRYs the
``SocketSend`` on the new socket).

Faults can be injected per request (:class:`Fault`): split or merged replies, delays, a dropped
connection, ok = 0, no reply. A replay mode answers from a recorded JSONL trace.

Stubs only ever listen on loopback, run in daemon threads, and stop within ~0.2 s.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import json
import logging
import math
import socket
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np

from tcmap_cli.errors import ConfigError
from tcmap_cli.io.config import read_text_utf8
from tcmap_cli.robot.config import CellConfig, is_loopback
from tcmap_cli.robot.pose import Pose, pose_difference
from tcmap_cli.robot.protocol import (
    MAX_REQUEST_CHARS,
    Code,
    format_pose_data,
    format_reply,
    rapid_parse,
)

__all__ = [
    "FAULT_KINDS",
    "Fault",
    "StubRobot",
    "flange_for",
    "load_replay",
    "run_stubs",
    "serve_stubs",
]

log = logging.getLogger(__name__)

#: any cell config (e.g. a whole control config): run_stubs gives back the same type.
C = TypeVar("C", bound=CellConfig)

FAULT_KINDS = ("split", "merge", "delay", "drop", "bad", "silent")


@dataclass(frozen=True)
class Fault:
    """One injected fault (the stub counts how often it has fired).

    Attributes
    ----------
    kind : ``split`` (reply sent one byte at a time), ``merge`` (the previous reply re-sent in
        the same segment, before this one), ``delay`` (reply after ``delay_s``), ``drop``
        (request executed, connection closed without reply; the reply goes stale), ``bad``
        (not executed, ok = 0), ``silent`` (executed, no reply, connection kept).
    code : only requests with this code (None: any request, pings included).
    after : let this many matching requests pass first.
    times : how often it fires (0: every matching request from then on).
    delay_s : for ``delay`` (and the pauses of ``split``: delay_s / len(reply)).
    """

    kind: str
    code: int | None = None
    after: int = 0
    times: int = 1
    delay_s: float = 0.05

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            msg = f"unknown fault kind {self.kind!r}; choose from {', '.join(FAULT_KINDS)}"
            raise ConfigError(msg)


class _FaultPlan:
    """Faults with their counters (seen, fired), checked in order."""

    def __init__(self, faults: Sequence[Fault]) -> None:
        self.faults = list(faults)
        self.counts = [[0, 0] for _ in self.faults]

    def pick(self, code: int | None) -> Fault | None:
        for f, c in zip(self.faults, self.counts, strict=True):
            if f.code is not None and code != f.code:
                continue
            c[0] += 1
            if c[0] <= f.after or (f.times and c[1] >= f.times):
                continue
            c[1] += 1
            return f
        return None


def load_replay(path: str | Path, robot: str) -> list[tuple[str, str | None]]:
    """Read the ``(request, reply)`` exchanges of one robot from a JSONL trace of tcmap."""
    path = Path(path)
    out: list[tuple[str, str | None]] = []
    lines = read_text_utf8(path, "trace").splitlines()
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except (json.JSONDecodeError, RecursionError) as err:
            why = err.msg if isinstance(err, json.JSONDecodeError) else "nested too deeply"
            msg = f"{path}:{n}: not a JSON line: {why}"
            raise ConfigError(msg) from None
        if not isinstance(rec, dict):
            msg = f"{path}:{n}: expected a JSON object per line, got {type(rec).__name__}"
            raise ConfigError(msg)
        if rec.get("robot") == robot and rec.get("kind") == "exchange" and "error" not in rec:
            request, reply = rec.get("request"), rec.get("reply")
            if not isinstance(request, str) or not (reply is None or isinstance(reply, str)):
                msg = (
                    f"{path}:{n}: an exchange needs a string 'request' and a string or null 'reply'"
                )
                raise ConfigError(msg)
            out.append((request, reply))
    if not out:
        msg = f"{path}: no exchanges of robot {robot!r} in the trace"
        raise ConfigError(msg)
    return out


class StubRobot:
    """One fake open_abb server.

    Parameters
    ----------
    name : robot name (logs).
    host : must be a loopback address.
    port : 0 for an ephemeral port (see :attr:`port` after construction).
    flange : initial flange pose in the robot base frame (mm).
    robot_type : what code 98 reports as the robot type.
    motion_time_scale : 0 moves instantly; s > 0 takes ``s × max(dist / v_tcp, angle / v_ori)``.
    faults : injected faults, checked in order (the first that fires applies).
    replay : recorded ``(request, reply)`` exchanges to answer from instead of simulating.
    """

    def __init__(
        self,
        name: str,
        host: str = "127.0.0.1",
        port: int = 0,
        *,
        flange: Pose | None = None,
        robot_type: str = "IRB 120-3/0.6",
        motion_time_scale: float = 0.0,
        faults: Sequence[Fault] = (),
        replay: Sequence[tuple[str, str | None]] | None = None,
    ) -> None:
        if not is_loopback(host):
            msg = f"stub robot {name}: refusing to listen on {host}: stubs only use 127.0.0.1"
            raise ConfigError(msg)
        self.name = name
        self.robot_type = robot_type
        self.motion_time_scale = float(motion_time_scale)
        self._plan = _FaultPlan(faults)
        self._replay = collections.deque(replay) if replay is not None else None
        self._lock = threading.Lock()
        self._flange = flange or Pose(np.array([374.0, 0.0, 630.0]), np.array([0.0, 0.0, 1.0, 0.0]))
        self._tool = Pose.identity()
        self._wobj = Pose.identity()
        self.speed = (100.0, 50.0, 0.0, 0.0)
        self.zone = (False, 0.3, 0.3, 0.03)
        self._params = [0.0] * 10
        self._code: float = 0.0
        self._last_reply: bytes = b""
        self._stale: bytes = b""
        self.requests: collections.deque[str] = collections.deque(maxlen=100_000)
        self.moves: list[Pose] = []  # MoveL targets executed (TCP in wobj, at execution time)
        self._stop = threading.Event()
        self._srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._srv.bind((host, int(port)))
        except OSError as err:
            self._srv.close()
            msg = f"stub robot {name}: cannot listen on {host}:{port}: {err.strerror or err}"
            raise ConfigError(msg) from err
        self._srv.listen(1)
        self._srv.settimeout(0.05)
        self.host = host
        self.port: int = self._srv.getsockname()[1]
        self._thread = threading.Thread(
            target=self._serve_forever, name=f"stub-{name}", daemon=True
        )

    # -- lifecycle -----------------------------------------------------------------------------

    def start(self) -> StubRobot:
        """Start serving in a daemon thread."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving and close the sockets (returns within ~0.2 s)."""
        self._stop.set()
        with contextlib.suppress(OSError):
            self._srv.close()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def __enter__(self) -> StubRobot:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def faults(self) -> list[Fault]:
        """The injected faults (assign a new list to re-arm)."""
        return self._plan.faults

    @faults.setter
    def faults(self, faults: Sequence[Fault]) -> None:
        self._plan = _FaultPlan(faults)

    # -- state ---------------------------------------------------------------------------------

    def flange_pose(self) -> Pose:
        """Flange pose in the base frame (mm)."""
        with self._lock:
            return self._flange

    def tcp_pose(self, tool: Pose | None = None, wobj: Pose | None = None) -> Pose:
        """TCP pose in a work object with a tool (default: the ones the client set)."""
        with self._lock:
            tool_ = tool or self._tool
            wobj_ = wobj or self._wobj
            return wobj_.inverse() * self._flange * tool_

    # -- serving -------------------------------------------------------------------------------

    def _serve_forever(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._srv.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            with conn:
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                conn.settimeout(0.05)
                try:
                    if self._stale:
                        conn.sendall(self._stale)
                        self._stale = b""
                    self._serve_client(conn)
                except OSError as err:
                    log.debug("stub %s: client lost: %s", self.name, err)

    def _serve_client(self, conn: socket.socket) -> None:
        buf = b""
        while not self._stop.is_set():
            try:
                chunk = conn.recv(4096)
            except TimeoutError:
                continue
            if not chunk:
                return
            buf += chunk
            while b"#" in buf or len(buf) >= MAX_REQUEST_CHARS:
                if b"#" in buf:
                    i = buf.index(b"#") + 1
                    msg, buf = buf[:i], buf[i:]
                else:
                    msg, buf = buf[:MAX_REQUEST_CHARS], buf[MAX_REQUEST_CHARS:]
                if not self._handle(conn, msg.decode("ascii", "replace")):
                    return

    def _handle(self, conn: socket.socket, msg: str) -> bool:
        """Serve one request; False when the connection is to be closed."""
        self.requests.append(msg)
        if self._replay is not None:
            return self._handle_replay(conn, msg)
        try:
            code, params = rapid_parse(msg, self._params)
        except IndexError:
            log.debug("stub %s: too many parameters, dropping the client", self.name)
            return False
        if code is not None:
            self._code = code
        code_i = int(self._code) if float(self._code).is_integer() else None
        fault = self._plan.pick(code_i)
        if fault is not None and fault.kind == "bad":
            self._send(conn, format_reply(self._code, False), None)
            return True
        if code_i == Code.CLOSE and params == []:
            return False  # no reply; back to accept()
        ok, data, alive = self._execute(code_i, params)
        if not alive:
            return False
        reply = format_reply(self._code, ok, data)
        if fault is not None and fault.kind == "drop":
            self._stale = reply
            return False
        if fault is not None and fault.kind == "silent":
            return True
        self._send(conn, reply, fault)
        return True

    def _send(self, conn: socket.socket, reply: bytes, fault: Fault | None) -> None:
        if fault is None:
            conn.sendall(reply)
        elif fault.kind == "split":
            pause = fault.delay_s / max(len(reply), 1)
            for i in range(len(reply)):
                conn.sendall(reply[i : i + 1])
                time.sleep(pause)
        elif fault.kind == "merge":
            conn.sendall((self._last_reply or reply) + reply)
        elif fault.kind == "delay":
            time.sleep(fault.delay_s)
            conn.sendall(reply)
        else:
            conn.sendall(reply)
        self._last_reply = reply

    def _handle_replay(self, conn: socket.socket, msg: str) -> bool:
        assert self._replay is not None
        if not self._replay:
            log.warning("stub %s: replay exhausted at %r", self.name, msg)
            return False
        want, reply = self._replay.popleft()
        if msg != want:
            log.warning("stub %s: replay expected %r, got %r", self.name, want, msg)
            code, _ = rapid_parse(msg)
            conn.sendall(format_reply(code if code is not None else self._code, False))
            return True
        if reply is None:
            return False
        conn.sendall(reply.encode("ascii"))
        return True

    def _execute(self, code: int | None, params: list[float] | None) -> tuple[bool, str, bool]:
        """Run one instruction: (ok, data, keep the connection)."""
        n = -1 if params is None else len(params)
        p = params or []
        if code == Code.PING:
            return n == 0, "", True
        if code == Code.MOVE_L:
            if n != 7:
                return False, "", True
            q = np.asarray(p[3:7])
            if abs(float(np.linalg.norm(q)) - 1.0) > 1e-3:
                log.debug("stub %s: MoveL with a non-unit quaternion: controller error", self.name)
                return False, "", False
            self._move(Pose.from_values(p))
            return True, "", True
        if code == Code.GET_POSE:
            return (True, format_pose_data(self.tcp_pose()), True) if n == 0 else (False, "", True)
        if code in (Code.SET_TOOL, Code.SET_WOBJ):
            if n != 7:
                return False, "", True
            try:
                frame = Pose.from_values(p)
            except Exception:  # RAPID would fault: drop the client
                return False, "", False
            with self._lock:
                if code == Code.SET_TOOL:
                    self._tool = frame
                else:
                    self._wobj = frame
            return True, "", True
        if code == Code.SET_SPEED:
            if n == 4:
                self.speed = (p[0], p[1], p[2], p[3])
            elif n == 2:
                self.speed = (p[0], p[1], *self.speed[2:])
            else:
                return False, "", True
            return True, "", True
        if code == Code.SET_ZONE:
            if n != 4:
                return False, "", True
            self.zone = (True, 0.0, 0.0, 0.0) if p[0] == 1 else (False, p[1], p[2], p[3])
            return True, "", True
        if code == Code.INFO:
            if n != 0:
                return False, "", True
            return True, f"120-000001*6.10.01.00*{self.robot_type}", True
        return False, "", True  # DEFAULT: illegal instruction code

    def _move(self, target: Pose) -> None:
        with self._lock:
            start = self._flange
            goal = self._wobj * target * self._tool.inverse()
        if self.motion_time_scale > 0:
            dt, dr = pose_difference(start, goal)
            v_tcp, v_ori = max(self.speed[0], 1e-3), max(self.speed[1], 1e-3)
            duration = self.motion_time_scale * max(dt / v_tcp, math.degrees(dr) / v_ori)
            end = time.monotonic() + duration
            while not self._stop.is_set() and time.monotonic() < end:
                time.sleep(min(0.01, max(end - time.monotonic(), 0.0)))
        with self._lock:
            self._flange = goal
            self.moves.append(target)


def flange_for(home: Pose, tool: Pose, work_object: Pose) -> Pose:
    """Flange pose (base frame) that puts ``tool`` at ``home`` in ``work_object``."""
    return work_object * home * tool.inverse()


@contextlib.contextmanager
def run_stubs(
    config: C,
    *,
    ephemeral: bool = False,
    motion_time_scale: float = 0.0,
    faults: Mapping[str, Sequence[Fault]] | None = None,
    replay: str | Path | None = None,
) -> Iterator[tuple[C, dict[str, StubRobot]]]:
    """Start one stub per robot of ``config`` (each at its home pose) and stop them after.

    Yields the config with the ports actually bound (``ephemeral=True`` binds every stub to a
    free port whatever the yaml says) and the stubs by robot name.
    """
    stubs: dict[str, StubRobot] = {}
    robots = []
    try:
        for r in config.robots:
            stub = StubRobot(
                r.name, r.host, 0 if ephemeral else r.port,
                flange=flange_for(r.home, r.tool, r.work_object),
                robot_type=f"IRB {r.robot_type}" if r.robot_type.isdigit() else r.robot_type,
                motion_time_scale=motion_time_scale, faults=(faults or {}).get(r.name, ()),
                replay=load_replay(replay, r.name) if replay is not None else None,
            )  # fmt: skip
            stubs[r.name] = stub.start()
            robots.append(dataclasses.replace(r, port=stub.port))
        yield dataclasses.replace(config, robots=tuple(robots)), stubs
    finally:
        for s in stubs.values():
            s.stop()


def serve_stubs(
    config: C,
    *,
    duration_s: float | None = None,
    motion_time_scale: float = 0.0,
    replay: str | Path | None = None,
    on_ready: Callable[[C], None] | None = None,
    stop: threading.Event | None = None,
) -> None:
    """Run the stubs of ``config`` until ``duration_s`` passes, ``stop`` is set, or Ctrl-C.

    ``on_ready`` gets the config with the bound ports once every stub listens.
    """
    stop = stop or threading.Event()
    with run_stubs(config, motion_time_scale=motion_time_scale, replay=replay) as (bound, _):
        if on_ready is not None:
            on_ready(bound)
        end = None if duration_s is None else time.monotonic() + duration_s
        while not stop.is_set() and (end is None or time.monotonic() < end):
            stop.wait(0.1 if end is None else max(min(0.1, end - time.monotonic()), 0.0))
