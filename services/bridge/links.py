"""The bridge's byte links: serial port (pyserial), UDP, TCP client; lines in, sentences out.

Spec syntax (``--nmea``, ``--autopilot-out``, ``--actuator-out``)::

    serial:/dev/ttyUSB0[:BAUD]     a serial port (default 4800 baud, NMEA 0183's; 38400 for "high speed" buses)
    udp:HOST:PORT                  input: listen on HOST:PORT; output: send datagrams to HOST:PORT
    tcp:HOST:PORT                  a TCP client of HOST:PORT (a multiplexer or instrument server); reconnects

A serial port or TCP connection named both as input and output is opened once and used both ways (one cable to
an instrument bus that also carries the autopilot). Every link survives its peer: a serial port that vanishes
(USB unplugged) or a TCP server that goes away is reopened every :data:`RETRY_S` seconds, logged once per
outage. Lines longer than :data:`MAX_PENDING` bytes without a newline are dropped (counted by the caller as
bad framing, via an over-long line).
"""

from __future__ import annotations

import logging
import socket
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

import serial

from common.ais.encode import join_lines
from common.errors import ConfigError, InvalidArgumentError
from services.args import parse_host_port

__all__ = ["RETRY_S", "Link", "LinkSpec", "open_link", "parse_spec"]

log = logging.getLogger("services.bridge")

RETRY_S: Final = 1.0
MAX_PENDING: Final = 4096
_READ_TIMEOUT_S: Final = 0.2
DEFAULT_BAUD: Final = 4800
#: Above any UART a boat carries (USB adapters top out at a few Mbaud): a larger number is a typo.
MAX_BAUD: Final = 12_000_000


@dataclass(frozen=True, slots=True)
class LinkSpec:
    kind: str  # "serial" | "udp" | "tcp"
    target: str  # device path or host
    number: int  # baud rate or port

    def __str__(self) -> str:
        return f"{self.kind}:{self.target}:{self.number}"


def parse_spec(text: str) -> LinkSpec:
    """Parse ``serial:DEV[:BAUD]``, ``udp:HOST:PORT`` or ``tcp:HOST:PORT``. Raises ConfigError naming the problem."""
    kind, _, rest = text.partition(":")
    if kind == "serial":
        last = rest.rsplit(":", 1)[-1]
        digits = last.isascii() and last.isdigit() and len(last) <= 8
        dev, _, baud = rest.rpartition(":") if digits else (rest, "", "")
        if not dev or (baud and not 0 < int(baud) <= MAX_BAUD):
            raise ConfigError(f"{text!r}: expected serial:DEVICE[:BAUD], BAUD in [1, {MAX_BAUD}]")
        return LinkSpec("serial", dev, int(baud) if baud else DEFAULT_BAUD)
    if kind in ("udp", "tcp"):
        try:
            host, port = parse_host_port(f"{kind}:HOST:PORT", rest)
        except InvalidArgumentError as exc:
            raise ConfigError(f"{text!r}: {exc}") from None
        return LinkSpec(kind, host, port)
    raise ConfigError(f"{text!r}: expected serial:DEVICE[:BAUD], udp:HOST:PORT or tcp:HOST:PORT")


class Link:
    """One link: :meth:`read_lines` (blocking up to a fraction of a second) and :meth:`write` (never raises)."""

    def __init__(self, spec: LinkSpec, *, listen: bool) -> None:
        self.spec = spec
        self.listen = listen  # udp: bind (input) rather than send (output)
        self._lock = threading.Lock()
        self._pending = b""
        self._serial: serial.Serial | None = None
        self._sock: socket.socket | None = None
        self._udp_target: tuple[str, int] | tuple[str, int, int, int] | tuple[int, bytes] | None = None
        self._down_logged = False
        self._closed = False
        self.write_errors = 0
        self.overlong = 0

    # -- opening ------------------------------------------------------------------------------------------
    def _ensure_open(self) -> bool:
        if self._closed:
            return False
        if self._serial is not None or self._sock is not None:
            return True
        try:
            self._open()
        except (OSError, serial.SerialException) as exc:
            if not self._down_logged:
                log.warning("%s: cannot open (%s); retrying every %.0f s", self.spec, exc, RETRY_S)
                self._down_logged = True
            return False
        if self._down_logged:
            log.info("%s: open again", self.spec)
        else:
            log.info("%s: open", self.spec)
        self._down_logged = False
        return True

    def _open(self) -> None:
        spec = self.spec
        if spec.kind == "serial":
            self._serial = serial.Serial(spec.target, spec.number, timeout=_READ_TIMEOUT_S, write_timeout=0.5)
        elif spec.kind == "udp":
            family, _, _, _, address = socket.getaddrinfo(spec.target, spec.number, type=socket.SOCK_DGRAM)[0]
            sock = socket.socket(family, socket.SOCK_DGRAM)
            if self.listen:
                # Shared with a chart plotter listening on the same broadcast port (OpenCPN on 10110): both get
                # every broadcast datagram. (For unicast the later socket gets them: do not point two at one port.)
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                sock.bind(address)
                sock.settimeout(_READ_TIMEOUT_S)
            else:
                self._udp_target = address
            self._sock = sock
        else:
            sock = socket.create_connection((spec.target, spec.number), timeout=2.0)
            sock.settimeout(_READ_TIMEOUT_S)
            self._sock = sock

    def _drop(self, why: str) -> None:
        if not self._down_logged and not self._closed:
            log.warning("%s: lost (%s); reopening every %.0f s", self.spec, why, RETRY_S)
            self._down_logged = True
        if self._serial is not None:
            self._serial.close()
            self._serial = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        self._pending = b""

    # -- reading ------------------------------------------------------------------------------------------
    def read_lines(self, wait: Callable[[float], bool]) -> list[bytes]:
        """Lines received (without CR LF) within a fraction of a second; [] on timeout or while the link is down
        (then ``wait(RETRY_S)`` is called, which returns True when the caller is stopping)."""
        with self._lock:
            is_open = self._ensure_open()
        if not is_open:
            wait(RETRY_S)
            return []
        try:
            chunk = self._read_chunk()
        except (OSError, serial.SerialException, AttributeError, TypeError) as exc:
            # AttributeError/TypeError: pyserial's read on a port closed by another thread (close() while reading).
            with self._lock:
                self._drop(str(exc) or type(exc).__name__)
            wait(RETRY_S)
            return []
        if chunk is None:
            with self._lock:
                self._drop("closed by the peer")
            wait(RETRY_S)
            return []
        if not chunk:
            return []
        data = self._pending + chunk
        *lines, self._pending = data.split(b"\n")
        if len(self._pending) > MAX_PENDING:
            self.overlong += 1
            lines.append(self._pending[:200])  # framed as an over-long line, so it is counted as bad framing
            self._pending = b""
        return [line.rstrip(b"\r") for line in lines if line.strip()]

    def _read_chunk(self) -> bytes | None:
        """Bytes read (b"" on timeout), None when the peer closed the connection."""
        if self._serial is not None:
            n = max(1, self._serial.in_waiting)
            data: bytes = self._serial.read(n)
            return data
        sock = self._sock
        assert sock is not None
        try:
            if self.spec.kind == "udp":
                datagram, _ = sock.recvfrom(65_535)
                # A datagram holds whole sentences: one without a final newline still ends its last line.
                return datagram if datagram.endswith(b"\n") else datagram + b"\n"
            data = sock.recv(65_536)
        except TimeoutError:
            return b""
        return data if data else None

    # -- writing ------------------------------------------------------------------------------------------
    def write(self, sentences: list[str]) -> bool:
        """Send sentences (CR LF after each); False, counted in ``write_errors``, if the link is down."""
        if not sentences:
            return True
        data = join_lines(sentences).encode("ascii")
        with self._lock:
            if not self._ensure_open():
                self.write_errors += 1
                return False
            try:
                if self._serial is not None:
                    self._serial.write(data)
                elif self.spec.kind == "udp" and not self.listen:
                    assert self._sock is not None
                    assert self._udp_target is not None
                    self._sock.sendto(data, self._udp_target)
                else:
                    assert self._sock is not None
                    self._sock.sendall(data)
            except (OSError, serial.SerialException) as exc:
                self.write_errors += 1
                if self.spec.kind != "udp":  # UDP: nobody listening is not a broken link
                    self._drop(str(exc) or type(exc).__name__)
                return False
        return True

    def close(self) -> None:
        """Close for good (idempotent)."""
        with self._lock:
            self._closed = True
            self._drop("closed")


def open_link(spec: LinkSpec, *, listen: bool) -> Link:
    """A link for ``spec`` (opened lazily, reopened after failures)."""
    return Link(spec, listen=listen)
