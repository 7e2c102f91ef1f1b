"""Signal K over WebSocket: the boat's data in (``sailfleet bridge --signalk URL``), deltas out (``sailfleet signalk``).

:class:`SignalKConnection` is one reconnecting WebSocket client of a Signal K server (the ``websockets``
library does RFC 6455); :class:`SignalKSource` reads a server's self stream into the bridge's assembler through
:class:`common.signalk.DeltaReader`. Both survive the server going away: reconnect after
:data:`RETRY_MIN_S`, doubling up to :data:`RETRY_MAX_S`, back to the minimum after a connection that delivered
data; each connection, each loss, the first failure to connect and every 10th are logged.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Callable
from typing import Any, Final
from urllib.parse import urlsplit

from common.errors import ConfigError
from common.nmea0183.instruments import Reading
from common.signalk import MAX_DELTA_BYTES, DeltaReader
from services import runtime

__all__ = ["RETRY_MAX_S", "RETRY_MIN_S", "SignalKConnection", "SignalKSource", "stream_url"]

log = logging.getLogger("services.bridge")

RETRY_MIN_S: Final = 0.5
RETRY_MAX_S: Final = 30.0
STREAM_PATH: Final = "/signalk/v1/stream"


def stream_url(url: str, query: str) -> str:
    """``ws://HOST:PORT`` -> ``ws://HOST:PORT/signalk/v1/stream?<query>``; a URL with a path is kept as given.

    Raises ConfigError for a URL that is not ``ws://`` or ``wss://`` with a host.
    """
    parts = urlsplit(url)
    if parts.scheme not in ("ws", "wss") or not parts.hostname:
        raise ConfigError(f"{url!r}: expected ws://HOST:PORT or wss://HOST:PORT (a Signal K server)")
    if parts.path in ("", "/"):
        return f"{parts.scheme}://{parts.netloc}{STREAM_PATH}?{query}"
    return url


class SignalKConnection:
    """A reconnecting WebSocket client on a thread of its own.

    ``on_message(text, now_s)`` gets every message (``now_s``: monotonic seconds at reception);
    ``on_connect(conn)`` is called on each new connection before reading (a sender keeps ``conn`` to send).
    ``token``: a Signal K access token sent as ``Authorization: Bearer`` (a server with security enabled).
    ``stop``: the event that ends the connection (a new one if None; :meth:`close` sets it), so a service can
    share its own stop event.
    """

    def __init__(
        self,
        url: str,
        name: str,
        on_message: Callable[[str | bytes, float], None],
        *,
        token: str | None = None,
        retry_s: float = RETRY_MIN_S,
        on_connect: Callable[[Any], None] | None = None,
        stop: threading.Event | None = None,
    ) -> None:
        self.url, self.name, self.token = url, name, token
        self.on_message, self.on_connect = on_message, on_connect
        self.retry_s = retry_s
        self.connects = 0
        self.failures = 0
        self.messages = 0
        self._stop = threading.Event() if stop is None else stop
        self._conn: Any = None
        self._send_lock = threading.Lock()
        self._thread = threading.Thread(target=self.run, name=name, daemon=True)

    def start(self) -> SignalKConnection:
        self._thread.start()
        return self

    @property
    def connected(self) -> bool:
        return self._conn is not None

    def send(self, text: str) -> bool:
        """Send one message; False when not connected or the send failed (the reader reconnects)."""
        conn = self._conn
        if conn is None:
            return False
        try:
            with self._send_lock:
                conn.send(text)
        except Exception:  # a connection closing under us: the reader thread sees it and reconnects
            return False
        return True

    def _session(self) -> None:
        from websockets.exceptions import ConnectionClosed
        from websockets.sync.client import connect

        headers = {"Authorization": f"Bearer {self.token}"} if self.token else None
        with connect(
            self.url, open_timeout=5.0, close_timeout=1.0, max_size=MAX_DELTA_BYTES, additional_headers=headers
        ) as conn:
            self.connects += 1
            log.info("%s connected: %s (connection %d)", self.name, self.url, self.connects)
            if self.on_connect is not None:
                self.on_connect(conn)
            self._conn = conn
            try:
                while not self._stop.is_set():
                    try:
                        message = conn.recv(timeout=0.2)
                    except TimeoutError:
                        continue
                    except ConnectionClosed:
                        log.warning("%s: the server closed the connection; reconnecting", self.name)
                        return
                    self.messages += 1
                    self.on_message(message, time.monotonic())
            finally:
                self._conn = None

    def run(self) -> None:
        """Connect, read and reconnect with backoff until stopped, on the calling thread (:meth:`start` runs it
        on a thread of its own)."""
        runtime.reconnect_forever(self, self._session, self._stop, retry_s=self.retry_s, max_retry_s=RETRY_MAX_S,
                                  describe=f"{self.name} {self.url}", logger=log)  # fmt: skip

    def close(self) -> None:
        self._stop.set()
        conn = self._conn
        if conn is not None:
            with contextlib.suppress(Exception):
                conn.close()
        if self._thread.is_alive():
            self._thread.join(3.0)


class SignalKSource:
    """The boat's own data from a Signal K server's self stream, as readings for the bridge's assembler.

    Subscribes with ``subscribe=self&sendCachedValues=false``: a server's cached values may be hours old (an
    instrument that died), and readings are dated on reception, so only live deltas are taken. Bad messages
    are counted as ``signalk bad delta`` (one per value refused); other vessels' deltas are ignored.
    """

    def __init__(
        self,
        url: str,
        feed: Callable[[list[Reading], float], None],
        counters: runtime.Counters,
        *,
        token: str | None = None,
        retry_s: float = RETRY_MIN_S,
    ) -> None:
        self.url = stream_url(url, "subscribe=self&sendCachedValues=false")
        self.feed = feed
        self.counters = counters
        self.reader = DeltaReader()
        self.readings = 0
        self.ignored = 0
        self._lock = threading.Lock()
        self.connection = SignalKConnection(self.url, "signalk-in", self._on_message, token=token, retry_s=retry_s)

    def _on_message(self, text: str | bytes, now_s: float) -> None:
        with self._lock:
            result = self.reader.feed_text(text, now_s)
        for reason in result.bad:
            self.counters.count("signalk bad delta", f"{self.url}: {reason}")
        if result.ignored:
            self.ignored += 1
        if result.readings:
            self.readings += len(result.readings)
            self.feed(list(result.readings), now_s)

    def start(self) -> SignalKSource:
        self.connection.start()
        return self

    def progress(self) -> str:
        return (
            f"signalk: {self.connection.messages} messages, {self.readings} readings, {self.ignored} ignored, "
            f"{self.connection.connects} connections"
        )

    def close(self) -> None:
        self.connection.close()
