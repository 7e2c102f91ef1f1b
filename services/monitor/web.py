"""The monitor's HTTP server: the page (``static/``), a JSON API and a Server-Sent Events stream.

Standard library only (:class:`http.server.ThreadingHTTPServer`, one thread per connection): the monitor
serves a handful of operators, and a web framework would be a dependency for nothing. Routes (GET only):

=================================  ==========================================================================
``/``, ``/static/<file>``          the page (index.html, app.js, style.css): no CDN, works with no internet
``/api/state``                     the whole fleet state (:meth:`FleetState.snapshot`) plus ``server``
``/api/boats``                     ``{"boats": [id, ...]}``
``/api/boats/{id}``                one boat (status, command, mission, verdict); 404 if never seen
``/api/boats/{id}/track``          ``{"boat_id", "epoch", "points": [[t, lat_deg, lon_deg], ...]}``
``/api/contacts``                  the latest ContactSnapshot (``null`` before the first)
``/api/services``                  liveliness tokens seen: ``[{"key", "role", "id", "alive", ...}]``
``/api/encounters``                every EncounterEvent kept (newest first; the state carries the newest 20)
``/api/config``                    what the page needs: tile URL, track limit, SSE retry
``/api/events``                    SSE: an ``event: state`` with the whole state at most every
                                   ``min_push_s`` while it changes, a comment line every 15 s otherwise
``/healthz``                       ``ok``
=================================  ==========================================================================

Answers are compact JSON (``application/json``) with ``Cache-Control: no-store``. Unknown paths are 404, the
other methods of HTTP 405, and a method HTTP does not define 501 (RFC 9110 §15.6.2). The server never raises
into the monitor: a failing request is logged and answered 500.
"""

from __future__ import annotations

import contextlib
import json
import logging
import mimetypes
import re
import threading
import time
from collections.abc import Callable
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any, Final
from urllib.parse import unquote, urlsplit

from common.errors import InvalidArgumentError, ServiceError
from services.args import parse_host_port
from services.monitor.state import FleetState

__all__ = ["STATIC_DIR", "MonitorHttpServer", "parse_http_address"]

log = logging.getLogger(__name__)

STATIC_DIR: Final = Path(__file__).resolve().parent / "static"
_STATIC_FILES: Final = {"index.html", "app.js", "style.css"}
_BOAT_RE: Final = re.compile(r"^/api/boats/([A-Za-z0-9_][A-Za-z0-9_.-]{0,63})(/track)?$")
_HEARTBEAT_S: Final = 15.0
#: The reconnection period the SSE stream asks browsers for (its ``retry:``); the page polls /api/state at the
#: same period while the stream is down, and says so.
SSE_RETRY_S: Final = 2


def parse_http_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:PORT`` for IPv6; port 0 = any free port) -> (host, port).

    Raises:
        ServiceError: naming ``--http`` for a malformed address or a port outside 0-65535.
    """
    try:
        return parse_host_port("--http", text, allow_port_0=True)
    except InvalidArgumentError as exc:
        raise ServiceError(f"{exc} (e.g. 127.0.0.1:8080)") from None


class _Server(ThreadingHTTPServer):
    daemon_threads = True  # SSE streams must not keep the process alive
    block_on_close = False
    monitor: MonitorHttpServer


class _Handler(BaseHTTPRequestHandler):
    server: _Server
    protocol_version = "HTTP/1.1"
    server_version = "sailfleet-monitor"

    def log_message(self, format: str, *args: Any) -> None:
        log.debug("http %s: " + format, self.address_string(), *args)

    # -- answers -------------------------------------------------------------------------------------------
    def _send(self, status: int, body: bytes, content_type: str) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, data: Any, status: int = HTTPStatus.OK) -> None:
        body = json.dumps(data, separators=(",", ":"), allow_nan=False).encode()
        self._send(status, body, "application/json")

    def _error(self, status: int, message: str) -> None:
        self._json({"error": message}, status)

    # -- routing -------------------------------------------------------------------------------------------
    def do_GET(self) -> None:
        try:
            self._route(unquote(urlsplit(self.path).path))
        except (BrokenPipeError, ConnectionResetError):
            pass  # the browser went away
        except Exception:
            log.exception("http: %s %s failed", self.command, self.path)
            with contextlib.suppress(OSError):
                self._error(HTTPStatus.INTERNAL_SERVER_ERROR, "internal error")

    def do_HEAD(self) -> None:
        self.do_GET()

    def _not_allowed(self) -> None:
        self._error(HTTPStatus.METHOD_NOT_ALLOWED, "only GET is supported")

    def do_POST(self) -> None:
        self._not_allowed()

    def do_PUT(self) -> None:
        self._not_allowed()

    def do_DELETE(self) -> None:
        self._not_allowed()

    def do_PATCH(self) -> None:
        self._not_allowed()

    def do_OPTIONS(self) -> None:
        self._not_allowed()

    def _route(self, path: str) -> None:
        mon = self.server.monitor
        state = mon.state
        if path in {"/", "/index.html"}:
            self._static("index.html")
        elif path.startswith("/static/"):
            self._static(path[len("/static/") :])
        elif path == "/api/state":
            self._json(mon.state_json())
        elif path == "/api/events":
            self._events()
        elif path == "/api/boats":
            self._json({"boats": state.boat_ids()})
        elif path == "/api/contacts":
            self._json(state.contacts())
        elif path == "/api/services":
            self._json(state.services())
        elif path == "/api/encounters":
            self._json(state.encounters())
        elif path == "/api/config":
            self._json(mon.config)
        elif path == "/healthz":
            self._send(HTTPStatus.OK, b"ok\n", "text/plain; charset=utf-8")
        elif found := _BOAT_RE.match(path):
            boat_id, track = found.group(1), found.group(2)
            data = state.track(boat_id) if track else state.boat(boat_id)
            if data is None:
                self._error(HTTPStatus.NOT_FOUND, f"no boat {boat_id!r} seen")
            else:
                self._json(data)
        else:
            self._error(HTTPStatus.NOT_FOUND, f"no such resource {path!r}")

    def _static(self, name: str) -> None:
        if name not in _STATIC_FILES:
            self._error(HTTPStatus.NOT_FOUND, f"no such file {name!r}")
            return
        body = (self.server.monitor.static_dir / name).read_bytes()
        ctype = mimetypes.guess_type(name)[0] or "application/octet-stream"
        if ctype.startswith("text/") or name.endswith(".js"):
            ctype += "; charset=utf-8"
        self._send(HTTPStatus.OK, body, ctype)

    def _events(self) -> None:
        mon = self.server.monitor
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-store")
        self.send_header("Connection", "close")
        self.end_headers()
        self.close_connection = True
        self.wfile.write(f"retry: {SSE_RETRY_S * 1000}\n\n".encode())
        version = -1
        last_beat = time.monotonic()
        while not mon.stopping.is_set():
            data = mon.state_json()
            version = data["version"]
            self.wfile.write(b"event: state\ndata: " + json.dumps(data, separators=(",", ":")).encode() + b"\n\n")
            self.wfile.flush()
            # Throttle: a fleet publishing hundreds of messages per second still costs a few pushes per second.
            if mon.stopping.wait(mon.min_push_s):
                break
            while not mon.stopping.is_set():
                new = mon.state.wait_change(version, timeout_s=1.0)
                if new != version:
                    break
                if time.monotonic() - last_beat >= _HEARTBEAT_S:
                    self.wfile.write(b": keep-alive\n\n")
                    self.wfile.flush()
                    last_beat = time.monotonic()


class MonitorHttpServer:
    """The monitor's web server on ``host:port`` (port 0: a free port, see :attr:`url`).

    ``extra`` returns data merged into ``/api/state`` under ``"server"`` (bad-input counters, recorder
    figures). :meth:`start` serves from a background thread; :meth:`close` stops it and ends every SSE stream.

    Raises:
        ServiceError: the address cannot be bound (in use, not local), naming ``--http``.
    """

    def __init__(
        self,
        state: FleetState,
        host: str = "127.0.0.1",
        port: int = 8080,
        *,
        config: dict[str, Any] | None = None,
        extra: Callable[[], dict[str, Any]] | None = None,
        static_dir: Path = STATIC_DIR,
        min_push_s: float = 0.25,
    ) -> None:
        self.state = state
        self.config: dict[str, Any] = {**dict(config or {}), "sse_retry_s": SSE_RETRY_S}
        self.extra = extra
        self.static_dir = static_dir
        self.min_push_s = min_push_s
        self.stopping = threading.Event()
        try:
            self._server = _Server((host, port), _Handler)
        except OSError as exc:
            raise ServiceError(f"--http {host}:{port}: cannot listen ({exc.strerror or exc})") from None
        self._server.monitor = self
        self._thread: threading.Thread | None = None

    @property
    def address(self) -> tuple[str, int]:
        """The bound (host, port)."""
        host, port = self._server.server_address[:2]
        return str(host), int(port)

    @property
    def url(self) -> str:
        """``http://host:port/`` of the page."""
        host, port = self.address
        return f"http://[{host}]:{port}/" if ":" in host else f"http://{host}:{port}/"

    def state_json(self) -> dict[str, Any]:
        """``/api/state``: the fleet snapshot plus ``server`` (the monitor's own figures)."""
        data = self.state.snapshot()
        server: dict[str, Any] = {"now_s": time.time()}
        if self.extra is not None:
            server.update(self.extra())
        data["server"] = server
        return data

    def start(self) -> None:
        """Serve in a background thread."""
        self._thread = threading.Thread(target=self._server.serve_forever, kwargs={"poll_interval": 0.2},
                                        name="monitor-http", daemon=True)  # fmt: skip
        self._thread.start()

    def close(self) -> None:
        """Stop serving, end the SSE streams and close the socket. Idempotent."""
        if self.stopping.is_set():
            return
        self.stopping.set()
        if self._thread is not None:
            self._server.shutdown()
            self._thread.join(5.0)
        self._server.server_close()
