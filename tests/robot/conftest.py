"""A scripted loopback server for link tests: answers each request with scripted bytes."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable

import pytest

# An action per received request: bytes to send (one send), a list of (bytes, delay_s) chunks,
# "silent" (no reply), or "drop" (close the connection).
Action = bytes | list[tuple[bytes, float]] | str


class ScriptedServer:
    def __init__(self, script: Callable[[str], Action], on_connect: bytes = b"") -> None:
        self.script = script
        self.on_connect = on_connect
        self.requests: list[str] = []
        self._srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._srv.bind(("127.0.0.1", 0))
        self._srv.listen(1)
        self._srv.settimeout(0.1)
        self.port = self._srv.getsockname()[1]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._srv.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            with conn:
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                conn.settimeout(0.1)
                if self.on_connect:
                    conn.sendall(self.on_connect)
                self._serve(conn)

    def _serve(self, conn: socket.socket) -> None:
        buf = b""
        while not self._stop.is_set():
            try:
                chunk = conn.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            if not chunk:
                return
            buf += chunk
            while b"#" in buf:
                req, _, buf = buf.partition(b"#")
                text = req.decode() + "#"
                self.requests.append(text)
                action = self.script(text)
                if action == "drop":
                    return
                if action == "silent":
                    continue
                if isinstance(action, bytes):
                    conn.sendall(action)
                else:
                    for data, delay in action:
                        time.sleep(delay)
                        conn.sendall(data)

    def close(self) -> None:
        self._stop.set()
        self._srv.close()
        self._thread.join(timeout=2)


@pytest.fixture
def scripted():
    servers: list[ScriptedServer] = []

    def make(script, on_connect=b""):
        s = ScriptedServer(script, on_connect)
        servers.append(s)
        return s

    yield make
    for s in servers:
        s.close()
