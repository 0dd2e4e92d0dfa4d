"""The view's HTTP server (standard library only): the page and its static files, the
current state as JSON, and a server-sent-event stream of state updates.

Routes: `/` (index.html), `/app.js`, `/style.css`, `/meta` (live or replay, end time),
`/state` (the current state; `?t=SECONDS` the state at that plan time, in replay),
`/events` (text/event-stream: one `data:` line of the state JSON per update, a comment
line every few seconds to keep the connection open).

Publishing is done once per update for all clients (`Hub`): the producer encodes the
state, each client's thread only writes those bytes.  Bound to 127.0.0.1 by default.
"""

from __future__ import annotations

import json
import math
import socket
import threading
import time
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from urllib.parse import parse_qs, urlparse

from planner.fields import InputError, Problem

DEFAULT_HOST = "127.0.0.1"
KEEPALIVE_S = 5.0
STATIC = {"/": ("index.html", "text/html; charset=utf-8"),
          "/index.html": ("index.html", "text/html; charset=utf-8"),
          "/app.js": ("app.js", "text/javascript; charset=utf-8"),
          "/style.css": ("style.css", "text/css; charset=utf-8")}


def parse_address(text: str, flag: str = "--view") -> tuple[str, int]:
    """`[HOST:]PORT` -> (host, port); host defaults to 127.0.0.1, port 0 picks a free one."""
    host, _, port = str(text).rpartition(":")
    host = host.strip("[]") or DEFAULT_HOST
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not 0 <= number <= 65535:
        raise InputError([Problem(flag, f"expected [HOST:]PORT with a port 0-65535, got "
                                        f"'{text}'")])
    return host, number


def static_file(name: str) -> bytes:
    return (resources.files("executive.view") / "static" / name).read_bytes()


class Hub:
    """The latest encoded state and a version number; clients wait for a newer one."""

    def __init__(self):
        self._cv = threading.Condition()
        self.version = 0
        self.data = b"{}"
        self.clients = 0
        self.closed = False

    def publish(self, data: bytes) -> None:
        with self._cv:
            self.data = data
            self.version += 1
            self._cv.notify_all()

    def wait(self, after: int, timeout: float) -> tuple[int, bytes] | None:
        """The newest (version, data) once version > after; None on timeout or close."""
        with self._cv:
            self._cv.wait_for(lambda: self.version > after or self.closed, timeout)
            if self.closed or self.version <= after:
                return None
            return self.version, self.data

    def close(self) -> None:
        with self._cv:
            self.closed = True
            self._cv.notify_all()

    def count(self, delta: int) -> None:
        with self._cv:
            self.clients += delta


class Source:
    """What the server serves: a hub and, for replay, states at any time."""

    hub: Hub

    def meta(self) -> dict:
        raise NotImplementedError

    def state_at(self, t: float | None) -> bytes:
        """The state JSON (t None: the latest)."""
        return self.hub.data


class Handler(BaseHTTPRequestHandler):
    server: "ViewServer"
    protocol_version = "HTTP/1.1"

    def log_message(self, fmt, *args) -> None:     # no access log on the operator's terminal
        pass

    def do_GET(self) -> None:  # noqa: N802 - the standard library's name
        url = urlparse(self.path)
        src = self.server.source
        try:
            if url.path in STATIC:
                name, kind = STATIC[url.path]
                self._send(static_file(name), kind)
            elif url.path == "/meta":
                self._send(json.dumps(src.meta()).encode(), "application/json")
            elif url.path == "/state":
                q = parse_qs(url.query).get("t")
                try:
                    t = float(q[0]) if q else None
                except ValueError:
                    self._send(b'{"error": "t must be a number"}', "application/json",
                               HTTPStatus.BAD_REQUEST)
                    return
                self._send(src.state_at(t), "application/json")
            elif url.path == "/events":
                self._stream(src.hub)
            else:
                self._send(b"not found\n", "text/plain", HTTPStatus.NOT_FOUND)
        except (BrokenPipeError, ConnectionResetError):
            pass

    def _send(self, body: bytes, kind: str, status: HTTPStatus = HTTPStatus.OK) -> None:
        self.send_response(status)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)

    def _stream(self, hub: Hub) -> None:
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-store")
        self.send_header("Connection", "close")
        self.end_headers()
        self.close_connection = True
        hub.count(+1)
        try:
            seen = 0
            if hub.version:
                seen = hub.version
                self.wfile.write(b"data: " + hub.data + b"\n\n")
                self.wfile.flush()
            while not hub.closed and not self.server.stopping:
                got = hub.wait(seen, KEEPALIVE_S)
                if got is None:
                    self.wfile.write(b": keep-alive\n\n")
                else:
                    seen, data = got
                    self.wfile.write(b"data: " + data + b"\n\n")
                self.wfile.flush()
        except (BrokenPipeError, ConnectionResetError, OSError):
            pass
        finally:
            hub.count(-1)


class ViewServer(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, source: Source, host: str = DEFAULT_HOST, port: int = 0):
        self.source = source
        self.stopping = False
        if ":" in host:                              # an IPv6 address such as ::1
            self.address_family = socket.AF_INET6
        try:
            super().__init__((host, port), Handler)
        except OSError as exc:
            raise InputError([Problem("--view", f"cannot serve on {host}:{port}: "
                                                f"{exc.strerror or exc}")]) from None
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        return f"http://{host}:{port}/"

    def start(self) -> "ViewServer":
        self._thread = threading.Thread(target=self.serve_forever, kwargs={"poll_interval": 0.2},
                                        name="view-server", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self.stopping = True
        self.source.hub.close()
        self.shutdown()
        self.server_close()
        if self._thread:
            self._thread.join(timeout=2.0)


def wait_for(seconds: float | None) -> None:
    """Block for `seconds` (None: until Ctrl-C); Ctrl-C ends the wait quietly."""
    end = math.inf if seconds is None else time.monotonic() + seconds
    try:
        while time.monotonic() < end:
            time.sleep(min(0.2, max(0.0, end - time.monotonic())))
    except KeyboardInterrupt:
        pass
