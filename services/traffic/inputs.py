"""AIS inputs of the traffic service: Zenoh ``ais/nmea/**``, NMEA over UDP, and an optional TCP feed.

Every input only *queues* raw bytes with the wall time (monotonic seconds) they arrived and a source name;
the service's one engine thread drains the queue, stamps each chunk on the fleet's time base and feeds the
contact table (:meth:`services.traffic.engine.TrafficEngine.ingest_nmea`). So a Zenoh callback or a socket
thread never waits for a cycle, and the engine needs no lock.

The queue is bounded (``maxlen`` chunks): when the engine falls behind, the oldest chunks are dropped and
counted (the newest position of a vessel matters, not a backlog of old ones).
"""

from __future__ import annotations

import collections
import contextlib
import logging
import math
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from common.errors import InvalidArgumentError, ServiceError
from common.keys import KeySpace
from services.bus.base import Bus, Handle, Sample

__all__ = [
    "AisChunk",
    "AisQueue",
    "TcpAisInput",
    "UdpAisInput",
    "fix_second",
    "parse_host_port",
    "resolve_second",
    "subscribe_zenoh_ais",
]

log = logging.getLogger(__name__)

_UDP_MAX_BYTES = 65_535
_TCP_MAX_LINE_BYTES = 4096  # an NMEA sentence is at most 82 characters; tag blocks and receiver extras add some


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


# Bit offset of the 6-bit "time stamp" (UTC second) field: ITU-R M.1371-5, messages 1-3 (after type 6, repeat 2,
# MMSI 30, status 4, turn 8, SOG 10, accuracy 1, lon 28, lat 27, COG 12, heading 9), 18/19 (reserved 8 for
# status + turn), 9 (SAR aircraft: altitude 12, SOG 10, accuracy 1, lon 28, lat 27, COG 12) and 21 (aid to
# navigation: aid type 5, name 120, accuracy 1, lon 28, lat 27, dimensions 30, EPFD 4).
_SECOND_BIT = {"1": 137, "2": 137, "3": 137, "9": 128, "B": 133, "C": 133, "E": 253}


def fix_second(line: bytes) -> int | None:
    """The UTC second (0-59) of a one-sentence position report (types 1, 2, 3, 9, 18, 19, 21), else None.

    A cheap peek at the armoured payload (no checksum test, no decoding): the contact table does the real
    work; this only tells the service when the position was measured, modulo a minute. 60-63 ("not
    available", manual, dead reckoning, inoperative) and anything malformed give None.
    """
    start = line.find(b"!")
    if start < 0:
        return None
    fields = line[start:].split(b",")
    if len(fields) < 7 or fields[1] != b"1" or not fields[5]:
        return None
    payload = fields[5]
    bit = _SECOND_BIT.get(chr(payload[0]))
    if bit is None or len(payload) * 6 < bit + 6:
        return None
    value = 0
    for ch in payload[bit // 6 : bit // 6 + 2]:
        v = ch - 48
        if v > 40:
            v -= 8
        if not 0 <= v < 64:
            return None
        value = (value << 6) | v
    second = (value >> (12 - bit % 6 - 6)) & 0x3F
    return second if second < 60 else None


def resolve_second(second: int, t_s: float) -> float:
    """The instant ``S`` with ``S mod 60 == second`` nearest to ``t_s`` (exact when |t_s - truth| < 30 s)."""
    base = math.floor(t_s)
    s = base - ((base - second) % 60)  # the latest such second <= t_s
    return float(s + 60 if t_s - s > 30.0 else s)


def subscribe_zenoh_ais(bus: Bus, keys: KeySpace, queue: AisQueue) -> Handle:
    """Subscribe to ``{root}/ais/nmea/**``; the source is the key's part after ``ais/nmea/``."""
    head = f"{keys.root}/ais/nmea/"

    def on_sample(sample: Sample) -> None:
        if sample.kind != "put":
            return
        source = sample.key[len(head) :] if sample.key.startswith(head) else sample.key
        queue.put("zenoh:" + source, sample.payload)

    return bus.subscribe(keys.all_ais(), on_sample)


def parse_host_port(name: str, text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[v6]:PORT`` too) -> (host, port).

    Raises:
        InvalidArgumentError: naming ``name``.
    """
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) < 65536:
        raise InvalidArgumentError(name, f"expected HOST:PORT, got {text!r}")
    return host.strip("[]"), int(port)


class UdpAisInput:
    """Listens for NMEA datagrams (one or more lines each) on ``host:port`` in a thread.

    ``port=0`` binds an ephemeral port (see :attr:`port`). 10110 is the usual NMEA-over-UDP port; tests bind
    127.0.0.1. Raises ServiceError if the port cannot be bound.
    """

    def __init__(self, queue: AisQueue, host: str = "127.0.0.1", port: int = 10110) -> None:
        self.queue = queue
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
        family, _, _, _, address = infos[0]
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 * 1024 * 1024)
            self._sock.bind(address)
        except OSError as exc:
            self._sock.close()
            raise ServiceError(f"--udp-port: cannot bind UDP {host}:{port}: {exc.strerror}") from None
        self._sock.settimeout(0.2)
        self.port: int = self._sock.getsockname()[1]
        self.host = host
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="traffic-udp", daemon=True)
        self.datagrams = 0

    def start(self) -> UdpAisInput:
        self._thread.start()
        log.info("AIS over UDP on %s:%d", self.host, self.port)
        return self

    def _run(self) -> None:
        source = f"udp:{self.port}"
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
            self.queue.put(source, data)

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        self._sock.close()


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
