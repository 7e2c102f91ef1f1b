"""AIS inputs of the traffic service: Zenoh ``ais/nmea/**``, NMEA over UDP, an optional TCP feed, and the
decoded-JSON feeds (gpsd, AIS-catcher over UDP or HTTP, aisstream-style WebSocket; docs/real-boat.md).

Every input only *queues* raw bytes with the wall time (monotonic seconds) they arrived and a source name;
the service's one engine thread drains the queue, stamps each chunk on the fleet's time base and feeds the
contact table (:meth:`common.traffic.TrafficEngine.ingest_nmea`). So a Zenoh callback or a socket
thread never waits for a cycle, and the engine needs no lock.

A JSON feed's messages are turned back into the sentences they carry (:mod:`common.ais.json_reports`) before
they are queued, so every feed meets the one decoder and dating of the contact table.

The queue is bounded (``maxlen`` chunks): when the engine falls behind, the oldest chunks are dropped and
counted (the newest position of a vessel matters, not a backlog of old ones).
"""

from __future__ import annotations

import collections
import contextlib
import json
import logging
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Self

from common.ais.json_reports import JsonLines, aiscatcher_to_nmea, aisstream_to_nmea, gpsd_to_nmea
from common.errors import InvalidArgumentError, ServiceError
from common.keys import KeySpace
from services import runtime
from services.args import parse_host_port
from services.bus.base import Bus, Handle, Sample

if TYPE_CHECKING:
    from services.runtime import Counters

__all__ = [
    "AisCatcherHttpInput",
    "AisCatcherUdpInput",
    "AisChunk",
    "AisQueue",
    "GpsdAisInput",
    "TcpAisInput",
    "UdpAisInput",
    "WebSocketAisInput",
    "check_ws_url",
    "parse_host_port",
    "subscribe_zenoh_ais",
]

log = logging.getLogger(__name__)

_UDP_MAX_BYTES = 65_535
_UDP_RCVBUF_BYTES = 4 * 1024 * 1024
_TCP_MAX_LINE_BYTES = 4096  # an NMEA sentence is at most 82 characters; tag blocks and receiver extras add some
_JSON_MAX_BYTES = 1 << 20  # one decoded AIS message in JSON is well under 2 KiB
_HTTP_MAX_BYTES = 8 << 20  # an AIS-catcher POST holds the messages of one interval


@dataclass(frozen=True, slots=True)
class AisChunk:
    """Raw NMEA (one or more lines) from ``source``, arrived at ``wall_s`` (time.monotonic seconds)."""

    wall_s: float
    source: str
    data: bytes


class AisQueue:
    """A bounded, thread-safe FIFO of :class:`AisChunk` (appends from any thread, drained by one)."""

    def __init__(self, maxlen: int = 200_000, clock: Callable[[], float] = time.monotonic) -> None:
        self._q: collections.deque[AisChunk] = collections.deque()
        self._maxlen = maxlen
        self._clock = clock
        self._lock = threading.Lock()
        self.dropped = 0
        self.received = 0

    def put(self, source: str, data: bytes) -> None:
        chunk = AisChunk(self._clock(), source, data)
        with self._lock:
            self.received += 1
            if len(self._q) >= self._maxlen:
                self._q.popleft()
                self.dropped += 1
            self._q.append(chunk)

    def drain(self, limit: int = 1_000_000) -> list[AisChunk]:
        with self._lock:
            n = min(limit, len(self._q))
            return [self._q.popleft() for _ in range(n)]

    def __len__(self) -> int:
        with self._lock:
            return len(self._q)


def subscribe_zenoh_ais(bus: Bus, keys: KeySpace, queue: AisQueue) -> Handle:
    """Subscribe to ``{root}/ais/nmea/**``; the source is the key's part after ``ais/nmea/``."""
    head = f"{keys.root}/ais/nmea/"

    def on_sample(sample: Sample) -> None:
        if sample.kind != "put":
            return
        source = sample.key[len(head) :] if sample.key.startswith(head) else sample.key
        queue.put("zenoh:" + source, sample.payload)

    return bus.subscribe(keys.all_ais(), on_sample)


class _UdpReceiver:
    """A bound UDP socket and the thread that receives on it: every datagram goes to ``deliver`` (which must
    not raise: the inputs queue or convert and count). Both UDP inputs share it, so they bind, time out, stop
    and close alike.

    ``option`` names the command-line option in the error when the port cannot be bound (ServiceError).
    ``reuse_addr`` sets ``SO_REUSEADDR``: another program on the host (a chart plotter) may listen to the same
    NMEA broadcast port.
    The receive buffer is asked to hold 4 MiB: a burst of datagrams while the thread is descheduled is kept
    by the kernel rather than dropped.
    """

    def __init__(self, host: str, port: int, *, option: str, thread_name: str, deliver: Callable[[bytes], None],
                 reuse_addr: bool = False) -> None:  # fmt: skip
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
        family, _, _, _, address = infos[0]
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            if reuse_addr:
                self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _UDP_RCVBUF_BYTES)
            self._sock.bind(address)
        except OSError as exc:
            self._sock.close()
            raise ServiceError(f"{option}: cannot bind UDP {host}:{port}: {exc.strerror}") from None
        self._sock.settimeout(0.2)  # how soon the thread sees a stop
        self.host = host
        self.port: int = self._sock.getsockname()[1]
        self.datagrams = 0
        self._deliver = deliver
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=thread_name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self._sock.recv(_UDP_MAX_BYTES)
            except TimeoutError:
                continue
            except OSError:
                if self._stop.is_set():
                    return
                continue
            self.datagrams += 1
            self._deliver(data)

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        self._sock.close()


class UdpAisInput:
    """Listens for NMEA datagrams (one or more lines each) on ``host:port`` in a thread.

    ``port=0`` binds an ephemeral port (see :attr:`port`). 10110 is the usual NMEA-over-UDP port; tests bind
    127.0.0.1. Raises ServiceError if the port cannot be bound.
    """

    def __init__(self, queue: AisQueue, host: str = "127.0.0.1", port: int = 10110) -> None:
        self.queue = queue
        self._udp = _UdpReceiver(host, port, option="--udp-port", thread_name="traffic-udp", deliver=self._deliver,
                                 reuse_addr=True)  # fmt: skip
        self.host = host
        self.port = self._udp.port
        self._source = f"udp:{self.port}"

    @property
    def datagrams(self) -> int:
        return self._udp.datagrams

    def _deliver(self, data: bytes) -> None:
        self.queue.put(self._source, data)

    def start(self) -> UdpAisInput:
        self._udp.start()
        log.info("AIS over UDP on %s:%d", self.host, self.port)
        return self

    def close(self) -> None:
        self._udp.close()


class TcpAisInput:
    """A TCP client of an AIS feed (e.g. an AIS receiver or a public feed): lines in, reconnects with backoff.

    Incomplete lines are kept until their end arrives; a line longer than 4 KiB is dropped (counted in
    :attr:`overlong`). Connection failures are logged (first, then every 10th) and retried every
    ``retry_s`` seconds, doubling up to 30 s.
    """

    def __init__(self, queue: AisQueue, host: str, port: int, *, retry_s: float = 0.5) -> None:
        self.queue = queue
        self.host = host
        self.port = port
        self.retry_s = retry_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="traffic-tcp", daemon=True)
        self.connects = 0
        self.failures = 0
        self.overlong = 0
        self._sock: socket.socket | None = None

    def start(self) -> TcpAisInput:
        self._thread.start()
        return self

    def _run(self) -> None:
        delay = self.retry_s
        source = f"tcp:{self.host}:{self.port}"
        while not self._stop.is_set():
            try:
                sock = socket.create_connection((self.host, self.port), timeout=2.0)
            except OSError as exc:
                self.failures += 1
                if self.failures == 1 or self.failures % 10 == 0:
                    log.warning("AIS feed %s:%d: %s (retrying)", self.host, self.port, exc)
                self._stop.wait(delay)
                delay = min(30.0, delay * 2.0)
                continue
            delay = self.retry_s
            self.connects += 1
            log.info("AIS feed connected: %s:%d", self.host, self.port)
            self._sock = sock
            try:
                self._read(sock, source)
            finally:
                self._sock = None
                sock.close()

    def _read(self, sock: socket.socket, source: str) -> None:
        sock.settimeout(0.2)
        pending = b""
        while not self._stop.is_set():
            try:
                data = sock.recv(65_536)
            except TimeoutError:
                continue
            except OSError:
                return
            if not data:
                log.info("AIS feed %s:%d closed the connection", self.host, self.port)
                return
            pending += data
            head, sep, pending = pending.rpartition(b"\n")
            if sep:
                self.queue.put(source, head)
            if len(pending) > _TCP_MAX_LINE_BYTES:
                self.overlong += 1
                pending = b""

    def close(self) -> None:
        self._stop.set()
        sock = self._sock
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
        if self._thread.is_alive():
            self._thread.join(3.0)


# ------------------------------------------------------------------------ decoded-JSON feeds (docs/real-boat.md)


class _JsonFeed:
    """What every JSON feed shares: the conversion of one message to sentences, queued with its source, and the
    counting of what could not be used (``runtime.Counters`` kind ``"unusable {name} message"``, and
    ``"implausible {name} time"`` for a feed time stamp that was dropped; :mod:`common.ais.json_reports`)."""

    name = "JSON"

    def __init__(self, queue: AisQueue, counters: Counters | None, source: str) -> None:
        self.queue = queue
        self.counters = counters
        self.source = source
        self.messages = 0
        self.unusable = 0
        self.ignored = 0  # well-formed, of no use to the contact table (other gpsd classes, other AIS types)
        self.bad_times = 0
        self._seq = 0
        self._stop = threading.Event()
        self._summarised = False

    def _count(self, kind: str, detail: str) -> None:
        if self.counters is not None:
            self.counters.count(kind, detail)

    def _convert(self, obj: object, rx_s: float) -> JsonLines:
        raise NotImplementedError

    def take_text(self, text: bytes | str, rx_s: float) -> None:
        """One JSON document (a message, or several one per line); never raises."""
        for piece in text.splitlines() if isinstance(text, bytes | str) else ():
            if not piece.strip():
                continue
            try:
                obj = json.loads(piece)
            except (ValueError, RecursionError) as exc:
                self.unusable += 1
                self._count(f"unusable {self.name} message", f"{self.source}: not JSON ({exc})")
                continue
            self.take(obj, rx_s)

    def take(self, obj: object, rx_s: float) -> None:
        """One decoded JSON value received at ``rx_s`` (UNIX seconds); never raises."""
        self.messages += 1
        out = self._convert(obj, rx_s)
        self._seq = (self._seq + 2) % 10  # a joined type 24 takes two ids
        if out.time_problem is not None:
            self.bad_times += 1
            self._count(f"implausible {self.name} time", f"{self.source}: {out.time_problem} (dated on arrival)")
        if out.problem is not None:
            self.unusable += 1
            self._count(f"unusable {self.name} message", f"{self.source}: {out.problem}")
        elif out.lines:
            self.queue.put(self.source, b"\n".join(out.lines))
        elif out.ignored:
            self.ignored += 1

    def close(self) -> None:
        if not self._summarised:
            self._summarised = True
            log.info("%s feed %s: %d messages, %d unusable, %d ignored, %d with an implausible time", self.name,
                     self.source, self.messages, self.unusable, self.ignored, self.bad_times)  # fmt: skip
        self._stop.set()


class _Reconnecting(_JsonFeed):
    """A client thread that (re)connects with backoff: ``retry_s`` doubling up to 30 s, reset by a session that
    delivered data. The first failure and every 10th are logged, and every connection and loss."""

    def __init__(self, queue: AisQueue, counters: Counters | None, source: str, *, retry_s: float) -> None:
        super().__init__(queue, counters, source)
        self.retry_s = retry_s
        self.connects = 0
        self.failures = 0
        self._thread = threading.Thread(target=self._run, name=f"traffic-{self.name}", daemon=True)

    def start(self) -> Self:
        self._thread.start()
        return self

    @property
    def running(self) -> bool:
        """Whether the client thread runs: from :meth:`start` until :meth:`close` has stopped it."""
        return self._thread.is_alive()

    def _session(self) -> None:
        """One connection: returns when the peer goes away; raises OSError (or the client's errors) to retry."""
        raise NotImplementedError

    def _run(self) -> None:
        runtime.reconnect_forever(self, self._session, self._stop, retry_s=self.retry_s, max_retry_s=30.0,
                                  describe=f"{self.name} feed {self.source}", logger=log)  # fmt: skip

    def _connected(self) -> None:
        self.connects += 1
        log.info("%s feed connected: %s (connection %d)", self.name, self.source, self.connects)

    def close(self) -> None:
        super().close()
        if self._thread.is_alive():
            self._thread.join(3.0)


class GpsdAisInput(_Reconnecting):
    """A client of gpsd's JSON protocol (TCP, port 2947 usually): AIS reports in, reconnecting with backoff.

    Asks for unscaled reports (``?WATCH={"enable":true,"json":true,"scaled":false}``: the raw integers, exact)
    and converts each ``"class":"AIS"`` one (:func:`common.ais.json_reports.gpsd_to_nmea`); other classes
    are ignored. gpsd gives no reception time: messages are dated on arrival here.
    """

    name = "gpsd"
    WATCH = b'?WATCH={"enable":true,"json":true,"scaled":false};\n'

    def __init__(self, queue: AisQueue, host: str, port: int, counters: Counters | None = None,
                 *, retry_s: float = 0.5, unix: Callable[[], float] = time.time) -> None:  # fmt: skip
        super().__init__(queue, counters, f"gpsd:{host}:{port}", retry_s=retry_s)
        self.host, self.port, self.unix = host, port, unix
        self._sock: socket.socket | None = None

    def _convert(self, obj: object, rx_s: float) -> JsonLines:
        return gpsd_to_nmea(obj, seq_id=self._seq)

    def _session(self) -> None:
        sock = socket.create_connection((self.host, self.port), timeout=2.0)
        self._sock = sock
        try:
            sock.sendall(self.WATCH)
            self._connected()
            sock.settimeout(0.2)
            pending = b""
            while not self._stop.is_set():
                try:
                    data = sock.recv(65_536)
                except TimeoutError:
                    continue
                if not data:
                    log.info("gpsd %s closed the connection", self.source)
                    return
                pending += data
                head, sep, pending = pending.rpartition(b"\n")
                if sep:
                    self.take_text(head, self.unix())
                if len(pending) > _JSON_MAX_BYTES:
                    self.unusable += 1
                    self._count("unusable gpsd message", f"{self.source}: a line longer than {_JSON_MAX_BYTES} bytes")
                    pending = b""
        finally:
            self._sock = None
            sock.close()

    def close(self) -> None:
        self._stop.set()
        sock = self._sock
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
        super().close()


def check_ws_url(url: str) -> str:
    """``--websocket``: a ``ws://`` or ``wss://`` URL. Raises InvalidArgumentError naming the option otherwise."""
    if not url.startswith(("ws://", "wss://")):
        raise InvalidArgumentError("--websocket", f"expected a ws:// or wss:// URL, got {url!r}")
    return url


class WebSocketAisInput(_Reconnecting):
    """A WebSocket client of an aisstream-style feed (decoded JSON messages, no NMEA), reconnecting with backoff.

    ``subscribe`` (text, e.g. aisstream's ``{"APIKey": ..., "BoundingBoxes": ...}``) is sent on every
    connection. Each message is converted by :func:`common.ais.json_reports.aisstream_to_nmea`, dated by its
    ``MetaData.time_utc`` when plausible. The ``websockets`` library does the protocol (RFC 6455: framing,
    masking, fragmentation, ping/pong, close handshake, TLS for ``wss://``).
    """

    name = "WebSocket"

    def __init__(self, queue: AisQueue, url: str, counters: Counters | None = None, *, subscribe: str | None = None,
                 retry_s: float = 0.5, unix: Callable[[], float] = time.time) -> None:  # fmt: skip
        check_ws_url(url)
        super().__init__(queue, counters, "ws:" + url.split("://", 1)[1].split("/", 1)[0], retry_s=retry_s)
        self.url, self.subscribe, self.unix = url, subscribe, unix
        self._conn: Any = None

    def _convert(self, obj: object, rx_s: float) -> JsonLines:
        return aisstream_to_nmea(obj, rx_s, seq_id=self._seq)

    def _session(self) -> None:
        from websockets.exceptions import ConnectionClosed
        from websockets.sync.client import connect

        with connect(self.url, open_timeout=5.0, close_timeout=1.0, max_size=_JSON_MAX_BYTES) as conn:
            self._conn = conn
            try:
                if self.subscribe is not None:
                    conn.send(self.subscribe)
                self._connected()
                while not self._stop.is_set():
                    try:
                        message = conn.recv(timeout=0.2)
                    except TimeoutError:
                        continue
                    except ConnectionClosed:
                        log.info("WebSocket feed %s closed the connection", self.source)
                        return
                    self.take_text(message, self.unix())
            finally:
                self._conn = None

    def close(self) -> None:
        self._stop.set()
        conn = self._conn
        if conn is not None:
            with contextlib.suppress(Exception):
                conn.close()
        super().close()


class _AisCatcherFeed(_JsonFeed):
    """AIS-catcher's JSON messages, converted by :func:`common.ais.json_reports.aiscatcher_to_nmea` (its
    ``"nmea"`` sentences, dated by its ``rxtime`` when plausible), however they arrive."""

    name = "AIS-catcher"

    def _convert(self, obj: object, rx_s: float) -> JsonLines:
        return aiscatcher_to_nmea(obj, rx_s, seq_id=self._seq)


class AisCatcherUdpInput(_AisCatcherFeed):
    """AIS-catcher's JSON over UDP (``AIS-catcher -u HOST PORT JSON on``): one or more messages a datagram.

    Each is converted by :func:`common.ais.json_reports.aiscatcher_to_nmea` (its ``"nmea"`` sentences, dated by
    its ``rxtime`` when plausible). Raises ServiceError if the port cannot be bound.
    """

    def __init__(self, queue: AisQueue, host: str, port: int, counters: Counters | None = None,
                 *, unix: Callable[[], float] = time.time) -> None:  # fmt: skip
        self._udp = _UdpReceiver(host, port, option="--aiscatcher-udp-port", thread_name="traffic-aiscatcher-udp",
                                 deliver=self._deliver)  # fmt: skip
        self.port = self._udp.port
        super().__init__(queue, counters, f"aiscatcher-udp:{self.port}")
        self.unix = unix

    def _deliver(self, data: bytes) -> None:
        self.take_text(data, self.unix())

    def start(self) -> Self:
        self._udp.start()
        log.info("AIS-catcher JSON over UDP on port %d", self.port)
        return self

    def close(self) -> None:
        super().close()
        self._udp.close()


class AisCatcherHttpInput(_AisCatcherFeed):
    """An HTTP server for AIS-catcher's POSTs (``AIS-catcher -H http://HOST:PORT/ INTERVAL 5``).

    The body is ``{"protocol": "jsonaiscatcher", ..., "msgs": [message, ...]}`` (or one message, or a list);
    each message is converted as over UDP. Answers 200 to a JSON body (bad messages inside it are counted),
    400 to a body that is not JSON, 413 beyond 8 MiB. Raises ServiceError if the port cannot be bound.
    """

    def __init__(self, queue: AisQueue, host: str, port: int, counters: Counters | None = None,
                 *, unix: Callable[[], float] = time.time) -> None:  # fmt: skip
        from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

        feed = self

        class Handler(BaseHTTPRequestHandler):
            timeout = 10.0  # a client that stops sending mid-body frees its thread

            def do_POST(self) -> None:
                try:
                    feed._post(self)
                except OSError as exc:  # the client went away: nothing to answer
                    log.info("AIS-catcher HTTP POST from %s abandoned: %s", self.client_address[0], exc)

            def log_message(self, format: str, *args: Any) -> None:
                log.debug("AIS-catcher HTTP: " + format, *args)

        try:
            self._server = ThreadingHTTPServer((host, port), Handler)
        except OSError as exc:
            raise ServiceError(f"--aiscatcher-http-port: cannot listen on {host}:{port}: {exc.strerror}") from None
        self._server.daemon_threads = True
        self.port: int = self._server.server_address[1]
        super().__init__(queue, counters, f"aiscatcher-http:{self.port}")
        self.unix = unix
        self.posts = 0
        self._thread = threading.Thread(
            target=self._server.serve_forever, kwargs={"poll_interval": 0.2}, name="traffic-aiscatcher-http",
            daemon=True,
        )  # fmt: skip

    def _post(self, handler: Any) -> None:
        rx = self.unix()
        self.posts += 1
        try:
            length = int(handler.headers.get("Content-Length", "0"))
        except ValueError:
            length = -1
        if not 0 <= length <= _HTTP_MAX_BYTES:
            self.unusable += 1
            self._count("unusable AIS-catcher message", f"{self.source}: POST of length {length!r}")
            handler.send_error(413 if length > 0 else 400)
            return
        body = handler.rfile.read(length)
        try:
            doc = json.loads(body)
        except (ValueError, RecursionError) as exc:
            self.unusable += 1
            self._count("unusable AIS-catcher message", f"{self.source}: POST body not JSON ({exc})")
            handler.send_error(400)
            return
        msgs = doc.get("msgs") if isinstance(doc, dict) and "msgs" in doc else doc
        for obj in msgs if isinstance(msgs, list) else [msgs]:
            self.take(obj, rx)
        handler.send_response(200)
        handler.send_header("Content-Length", "0")
        handler.end_headers()

    def start(self) -> Self:
        self._thread.start()
        log.info("AIS-catcher JSON over HTTP POST on port %d", self.port)
        return self

    def close(self) -> None:
        super().close()
        if self._thread.is_alive():
            self._server.shutdown()
            self._thread.join(2.0)
        self._server.server_close()
