"""The Zenoh adapter of the bus seam (:mod:`services.bus.base`), on eclipse-zenoh 1.10 (Python).

Facts it is built around (docs/messaging.md §8 lists every Zenoh fact the project relies on):

- Callbacks run on Zenoh-owned threads. Every callback is wrapped: a raising callback is logged and Zenoh
  goes on; the wrapper also records that this thread is inside a callback, so ``close()`` of the bus from
  there is refused (it would deadlock) and ``close()`` of a handle from its own callback is deferred to a
  helper thread (undeclaring an entity inside its own callback is forbidden).
- A session with Python callbacks that is never closed hangs the interpreter at exit (its callback threads
  are non-daemon threads, joined before ``atexit`` hooks run): every open bus is also closed by a
  ``threading`` exit hook, which runs before that join, as a last resort besides the context manager.
- A client-mode ``zenoh.open`` fails at once when no router answers. :meth:`ZenohBus.open` retries (each
  attempt waits up to ``ATTEMPT_TIMEOUT_MS`` for a router, with a log line), until connected, until
  ``wait_s`` runs out or until the ``stop`` event is set, so services can start before the router and a
  SIGTERM during the wait still stops them within about one attempt.
- Reconnection after a router restart is Zenoh's own; ``connect/retry`` is set to 100 ms initial,
  500 ms max, factor 2: the first message after a restart comes several times sooner than with Zenoh's
  defaults (docs/benchmarks.md, "From the notes: messaging").
- Every Python callback object gets a Python thread of its own by default, and each sample is handed to it
  (a thread wake-up and a GIL hand-off per message). ``subscribe(..., inline=True)`` uses
  ``zenoh.handlers.Callback(indirect=False)`` instead: the callback runs on Zenoh's receiving thread.
  On 250 boats at 10 Hz in one boat process inline callbacks on per-boat subscriptions cost less CPU per
  frame than callback threads on one wildcard subscription, and need no thread per subscriber
  (docs/benchmarks.md, "Fleet measurements").
- ``inbox`` goes further: its subscriptions' callback is ``queue.SimpleQueue.put`` itself (C code, run
  inline), so Zenoh's receiving thread runs no Python bytecode at all; the owner converts the samples when it
  takes them. With 250 boats in one process the receiving thread's CPU per frame is a third of what an inline Python
  callback costs it (docs/benchmarks.md, "From the notes: the boat service").
- ``get`` uses target ALL and no consolidation, so every matching queryable's reply is returned
  (Zenoh's default would merge replies on the same key).
- Recovery is ``zenoh.ext``'s: a key declared with ``history=N`` gets an ``AdvancedPublisher`` (a cache of
  the last N samples, sequence numbers, a liveliness token so subscribers detect it);
  ``subscribe(..., recover=True)`` an ``AdvancedSubscriber`` with history from late-detected publishers and
  periodic recovery queries (:data:`RECOVERY_QUERY_S`), plus a miss listener counting what could not be
  recovered. Across a router restart every sample published while it was down arrives, in order, without
  duplicates; with Zenoh's heartbeat recovery instead of the periodic queries none comes back until the
  publisher's next sample reveals the gap (docs/benchmarks.md, "From the notes: code comments"). Their entities live
  under ``KEY/@adv/pub/...`` (``@adv`` is a verbatim chunk, so an ACL must name it: services/acl).
"""

from __future__ import annotations

import atexit
import collections
import datetime
import json
import logging
import queue
import re
import socket
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, Final, Literal

import zenoh
import zenoh.ext

from common.errors import BusError, ConfigError
from services.bus.base import (
    JSON,
    TEXT,
    Bus,
    Handle,
    Inbox,
    Latest,
    LivelinessCallback,
    LivelinessEvent,
    QueryHandler,
    Reply,
    Sample,
    SampleCallback,
)

__all__ = [
    "ATTEMPT_TIMEOUT_MS",
    "DEFAULT_ENDPOINT",
    "RECOVERY_QUERY_S",
    "RETRY",
    "ConnectAbortedError",
    "ZenohBus",
    "check_endpoint",
    "config_value",
    "zenoh_config",
]

log = logging.getLogger(__name__)

DEFAULT_ENDPOINT: Final = "tcp/127.0.0.1:7447"
#: connect/retry of every session we configure: fast reconnection after a router restart.
RETRY: Final = {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 2}
#: How long one zenoh.open attempt waits for a router before we log and try again.
ATTEMPT_TIMEOUT_MS: Final = 1000
_REMIND_S: Final = 10.0
#: How often a recovering subscriber asks each history publisher it knows for samples it has not had yet. A
#: later sample shows a gap by its sequence number (and the gap is fetched at once: a boat's next status, a
#: second after its link is back); this query is what finds the *last* samples of a cut when nothing follows
#: them (a mission sent once). Zenoh's heartbeat alternative (the publisher sends its last sequence number)
#: recovers nothing after a router restart. Its cost grows with the publishers known: at 1,000 history keys a
#: 2 s period costs most of a core, 10 s little more than plain pub/sub (docs/benchmarks.md, "From the notes:
#: messaging").
RECOVERY_QUERY_S: Final = 10.0
# A boat process publishes on two keys per boat (command, status): 1,000 boats must not thrash the cache.
_MAX_PUBLISHERS: Final = 16384

_ENDPOINT_RE: Final = re.compile(
    r"^(?:(?:tcp|udp|tls|quic|ws)/(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):[0-9]{1,5}|unixsock-stream/\S+)(?:[?#]\S*)?$"
)


class ConnectAbortedError(BusError):
    """:meth:`ZenohBus.open` gave up: the stop event was set or ``wait_s`` expired before a router answered."""


def check_endpoint(endpoint: str) -> str:
    """Return ``endpoint`` if it looks like a Zenoh locator (``tcp/HOST:PORT``, ``udp/...``, ``tls/...``,
    ``quic/...``, ``ws/...``, ``unixsock-stream/PATH``), else raise ConfigError naming it.

    Zenoh itself reports a malformed endpoint only as "unable to connect", which would make a service wait
    forever for a router that cannot exist.
    """
    if not isinstance(endpoint, str) or not _ENDPOINT_RE.fullmatch(endpoint):
        raise ConfigError(f"endpoint {endpoint!r}: expected PROTO/HOST:PORT, e.g. {DEFAULT_ENDPOINT}")
    port = re.search(r":([0-9]{1,5})(?:[?#]|$)", endpoint)
    if port is not None and not 0 <= int(port.group(1)) <= 65535:
        raise ConfigError(f"endpoint {endpoint!r}: port must be in [0, 65535]")
    return endpoint


def zenoh_config(
    *,
    mode: Literal["client", "peer", "router"] = "client",
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    config_file: str | Path | None = None,
) -> zenoh.Config:
    """Build a Zenoh configuration.

    Without ``config_file``: ``mode``; ``connect`` endpoints (a client with none connects to
    :data:`DEFAULT_ENDPOINT`); ``listen`` endpoints; multicast scouting off (loopback services find each
    other by endpoint, and parallel test runs must never discover each other's routers); :data:`RETRY`.

    With ``config_file`` (JSON5, zenohd's keys): the file is the base; ``connect``/``listen`` given here
    replace its endpoints; ``mode`` and ``connect/retry`` are set only if the file does not set them.

    Raises:
        ConfigError: an unreadable or invalid file (named), or a malformed endpoint.
    """
    for endpoint in (*connect, *listen):
        check_endpoint(endpoint)
    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise ConfigError(f"Zenoh config {str(path)!r}: no such file")
        try:
            config = zenoh.Config.from_file(str(path))
        except zenoh.ZError as exc:
            raise ConfigError(f"Zenoh config {str(path)!r}: {_short_zerror(exc)}") from None
        if config_value(config, "mode") is None:
            config.insert_json5("mode", json.dumps(mode))
        if config_value(config, "connect/retry") is None:
            config.insert_json5("connect/retry", json.dumps(RETRY))
    else:
        config = zenoh.Config()
        config.insert_json5("mode", json.dumps(mode))
        config.insert_json5("scouting/multicast/enabled", "false")
        config.insert_json5("connect/retry", json.dumps(RETRY))
        if mode == "client" and not connect:
            connect = (DEFAULT_ENDPOINT,)
    try:
        if connect:
            config.insert_json5("connect/endpoints", json.dumps(list(connect)))
        if listen:
            config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    except zenoh.ZError as exc:
        raise ConfigError(f"Zenoh endpoints: {_short_zerror(exc)}") from None
    return config


def _refusing_routers(config: zenoh.Config) -> list[str]:
    """The TCP/TLS connect endpoints that accept a TCP connection now (after zenoh.open failed on them).

    Zenoh 1.10 reports a wrong password, an unknown user or missing credentials exactly as an unreachable
    router ("Unable to connect to any of [...]"), and nothing else tells them apart on the client. A router
    that accepts the TCP connection but not the session is the telling sign: a refusal, almost always of
    the credentials (or the session limit, or a TLS certificate mismatch), never a network outage.
    """
    endpoints = config_value(config, "connect/endpoints")
    if not isinstance(endpoints, list):
        return []
    out = []
    for endpoint in endpoints:
        match = re.fullmatch(
            r"(?:tcp|tls)/(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):([0-9]{1,5})(?:[?#]\S*)?", str(endpoint)
        )
        if match is None:
            continue
        host = match.group(1).strip("[]")
        try:
            with socket.create_connection((host, int(match.group(2))), timeout=0.5):
                out.append(str(endpoint))
        except OSError:
            continue
    return out


def _refused_text(endpoints: Sequence[str]) -> str:
    return (
        f"authentication refused by the Zenoh router at {', '.join(endpoints)}: it accepts connections but "
        "refused the session (wrong or missing user/password, or an unknown user; check transport/auth/usrpwd "
        "of the client config and the router's dictionary)"
    )


def config_value(config: zenoh.Config, key: str) -> Any:
    """The value at ``key`` of a Zenoh config as a Python object (None when unset)."""
    return json.loads(config.get_json(key))


def _short_zerror(exc: BaseException) -> str:
    # Zenoh appends " at /root/.cargo/.../file.rs:123." to its messages; users need the first part only.
    return re.sub(r"\s+at /\S+\.rs:\d+\.?", "", str(exc)).strip()


class _Local(threading.local):
    def __init__(self) -> None:
        self.active: list[object] = []  # the buses and handles whose callback this thread is running


_local: Final = _Local()
# Strong references on purpose: a bus dropped without close() must still be closed at exit, not left to the
# garbage collector (a session with Python callbacks that is never closed can hang the interpreter).
_open_buses: Final[set[ZenohBus]] = set()


def _close_all() -> None:
    for bus in list(_open_buses):
        try:
            bus.close()
        except Exception:  # interpreter shutdown: nothing useful left to do with the error
            log.debug("closing a bus at exit failed", exc_info=True)


# zenoh-python runs each Python callback on its own *non-daemon* thread, and the interpreter joins those
# threads before it runs atexit hooks: a plain atexit hook would never run and the process would hang.
# threading's own exit hooks run before that join (concurrent.futures uses the same hook).
_register_thread_atexit = getattr(threading, "_register_atexit", None)
if _register_thread_atexit is not None:
    _register_thread_atexit(_close_all)
atexit.register(_close_all)  # also when no callback thread exists (then the hook above may not be needed)


class _ZHandle:
    """An undeclarable Zenoh entity (subscriber, queryable, token) owned by a :class:`ZenohBus`."""

    __slots__ = ("_bus", "_closed", "_entity", "_lock", "_name")

    def __init__(self, bus: ZenohBus, name: str) -> None:
        self._bus = bus
        self._name = name
        self._entity: Any = None
        self._closed = False
        self._lock = threading.Lock()

    def _attach(self, entity: Any) -> None:
        self._entity = entity

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            entity, self._entity = self._entity, None
        self._bus._forget(self)
        if entity is None or self._bus.closed:
            return  # closing the session undeclared it already
        if self in _local.active:
            # Undeclaring an entity inside its own callback is forbidden by Zenoh: do it just after.
            threading.Thread(target=_undeclare, args=(entity, self._name), daemon=True).start()
        else:
            _undeclare(entity, self._name)


def _undeclare(entity: Any, name: str) -> None:
    try:
        entity.undeclare()
    except zenoh.ZError as exc:  # the session was closed meanwhile: nothing left to undeclare
        log.debug("undeclare %s: %s", name, _short_zerror(exc))


class _Advanced:
    """An advanced subscriber and its miss listener, undeclared together."""

    __slots__ = ("listener", "subscriber")

    def __init__(self, subscriber: Any, listener: Any) -> None:
        self.subscriber = subscriber
        self.listener = listener

    def undeclare(self) -> None:
        try:
            self.listener.undeclare()
        finally:
            self.subscriber.undeclare()


class _ZQuery:
    """Our :class:`services.bus.base.Query` over a ``zenoh.Query`` (valid only during the handler call)."""

    __slots__ = ("_key_expr", "_parameters", "_payload", "_query")

    def __init__(self, query: zenoh.Query) -> None:
        self._query = query
        self._key_expr = str(query.key_expr)
        self._parameters = str(query.parameters)
        raw = query.payload
        self._payload = None if raw is None else raw.to_bytes()

    @property
    def key_expr(self) -> str:
        return self._key_expr

    @property
    def parameters(self) -> str:
        return self._parameters

    @property
    def payload(self) -> bytes | None:
        return self._payload

    def reply(self, key: str, payload: bytes, *, encoding: str = JSON) -> None:
        try:
            self._query.reply(key, payload, encoding=encoding)
        except zenoh.ZError as exc:
            raise BusError(f"reply on {key!r} to query {self._key_expr!r}: {_short_zerror(exc)}") from None

    def reply_err(self, payload: bytes, *, encoding: str = TEXT) -> None:
        try:
            self._query.reply_err(payload, encoding=encoding)
        except zenoh.ZError as exc:
            raise BusError(f"error reply to query {self._key_expr!r}: {_short_zerror(exc)}") from None


_DELETE: Final = zenoh.SampleKind.DELETE


def _to_sample(sample: zenoh.Sample) -> Sample:
    # Positional and with the enum looked up once: this runs for every message received.
    return Sample(
        str(sample.key_expr),
        sample.payload.to_bytes(),
        str(sample.encoding),
        "delete" if sample.kind == _DELETE else "put",
    )


class _ZInbox(Inbox):
    """:meth:`ZenohBus.inbox`: zenoh samples queued by ``SimpleQueue.put`` on Zenoh's thread, converted in take."""

    def __init__(self) -> None:
        self.queue: queue.SimpleQueue[zenoh.Sample] = queue.SimpleQueue()
        self.handles: list[_ZHandle] = []

    def take(self, timeout_s: float = 0.0) -> list[Sample]:
        q = self.queue
        try:
            first = q.get(timeout=timeout_s) if timeout_s > 0.0 else q.get_nowait()
        except queue.Empty:
            return []
        out = [_to_sample(first)]
        for _ in range(q.qsize()):  # what is queued now; later arrivals wait for the next take
            try:
                out.append(_to_sample(q.get_nowait()))
            except queue.Empty:
                break
        return out

    def close(self) -> None:
        for handle in self.handles:
            handle.close()
        while True:
            try:
                self.queue.get_nowait()
            except queue.Empty:
                return


class _ZLatest(Latest):
    """:meth:`ZenohBus.latest`: a subscriber with a ``RingChannel(1)``; Zenoh overwrites, ``take`` polls."""

    def __init__(self, handle: _ZHandle) -> None:
        self.handle = handle

    def take(self) -> Sample | None:
        subscriber = self.handle._entity
        if subscriber is None:  # closed
            return None
        try:
            sample = subscriber.try_recv()
        except zenoh.ZError:  # the session was closed meanwhile
            return None
        return None if sample is None else _to_sample(sample)

    def close(self) -> None:
        self.handle.close()


class ZenohBus(Bus):
    """A :class:`services.bus.base.Bus` over one Zenoh session. Make one with :meth:`open`."""

    def __init__(self, session: zenoh.Session, *, congestion: Literal["drop", "block"] = "drop") -> None:
        self._session = session
        self._congestion = zenoh.CongestionControl.BLOCK if congestion == "block" else zenoh.CongestionControl.DROP
        self._lock = threading.Lock()
        self._closed = False
        # Strong references: a dropped handle stays declared until closed (a Zenoh token dies when dropped).
        self._handles: set[_ZHandle] = set()
        self._publishers: collections.OrderedDict[str, tuple[Any, str]] = collections.OrderedDict()
        self._history: dict[str, int] = {}  # keys declared with history > 0
        self._missed = 0
        self._next_miss_log = 0.0
        self._missed_lock = threading.Lock()
        _open_buses.add(self)

    @classmethod
    def open(
        cls,
        config: zenoh.Config,
        *,
        stop: threading.Event | None = None,
        wait_s: float | None = None,
        describe: str = "",
        congestion: Literal["drop", "block"] = "drop",
    ) -> ZenohBus:
        """Open a session with ``config``, waiting for a router if none answers yet.

        Each attempt waits up to :data:`ATTEMPT_TIMEOUT_MS` (unless the config sets ``connect/timeout_ms``).
        ``wait_s`` None waits forever; ``stop`` (set by SIGINT/SIGTERM) ends the wait. ``describe`` names
        the endpoints in the log line ("waiting for a Zenoh router at ...").

        ``congestion`` is what ``publish`` does when a queue towards a slow subscriber is full: ``"drop"``
        (Zenoh's default, ours too: the newest sensor frame or command matters, and a slow monitor must never
        stall a boat or the simulator) or ``"block"`` (no loss, the publisher waits).

        Raises:
            ConnectAbortedError: ``stop`` was set or ``wait_s`` expired before a router answered.
            BusError: Zenoh refused the configuration (the message says why).
        """
        if config_value(config, "connect/timeout_ms") is None:
            config.insert_json5("connect/timeout_ms", str(ATTEMPT_TIMEOUT_MS))
        start = time.monotonic()
        next_note = start
        while True:
            if stop is not None and stop.is_set():
                raise ConnectAbortedError(f"stopped before a Zenoh router answered{describe and ' at ' + describe}")
            try:
                session = zenoh.open(config)
            except zenoh.ZError as exc:
                text = _short_zerror(exc)
                if "Unable to connect" not in text:
                    raise BusError(f"cannot open a Zenoh session: {text}") from None
                now = time.monotonic()
                if wait_s is not None and now - start >= wait_s:
                    refused = _refusing_routers(config)
                    if refused:
                        raise ConnectAbortedError(_refused_text(refused)) from None
                    raise ConnectAbortedError(f"no Zenoh router answered within {wait_s:g} s: {text}") from None
                if now >= next_note:
                    refused = _refusing_routers(config)
                    if refused:
                        log.error("%s; retrying", _refused_text(refused))
                    else:
                        log.warning("waiting for a Zenoh router%s (%s); retrying", describe and " at " + describe, text)
                    next_note = now + _REMIND_S
                # The config may make zenoh.open fail at once (timeout 0): do not spin.
                if stop is not None:
                    stop.wait(0.1)
                else:
                    time.sleep(0.1)
                continue
            if time.monotonic() - start > 1.0:
                log.info("connected to a Zenoh router after %.1f s", time.monotonic() - start)
            return cls(session, congestion=congestion)

    @property
    def session(self) -> zenoh.Session:
        """The underlying session, for what the seam does not cover (tests, benchmarks, the router)."""
        return self._session

    @property
    def closed(self) -> bool:
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise BusError("bus is closed")

    def _forget(self, handle: _ZHandle) -> None:
        self._handles.discard(handle)

    @staticmethod
    def _key(key_expr: str, *, concrete: bool = False) -> zenoh.KeyExpr:
        try:
            ke = zenoh.KeyExpr(key_expr)
        except (zenoh.ZError, TypeError) as exc:
            raise BusError(f"invalid key expression {key_expr!r}: {_short_zerror(exc)}") from None
        if concrete and "*" in key_expr:
            raise BusError(f"invalid key {key_expr!r}: wildcards are not allowed here")
        return ke

    def _guard(self, handle: _ZHandle, what: str, fn: Callable[[Any], None]) -> Callable[[Any], None]:
        def run(arg: Any) -> None:
            _local.active.append(self)
            _local.active.append(handle)
            try:
                fn(arg)
            except Exception:
                log.exception("bus callback for %s raised; the bus goes on", what)
            finally:
                del _local.active[-2:]

        return run

    def _declare(self, name: str, declare: Callable[[_ZHandle], Any]) -> _ZHandle:
        handle = _ZHandle(self, name)
        with self._lock:
            self._check_open()
            try:
                handle._attach(declare(handle))
            except zenoh.ZError as exc:
                raise BusError(f"declare {name}: {_short_zerror(exc)}") from None
            self._handles.add(handle)
        return handle

    @property
    def missed_samples(self) -> int:
        return self._missed

    def _on_miss(self, what: str, miss: Any) -> None:
        # Logged at once, then at most once per _REMIND_S: a fleet-wide gap (a burst dropped for 1,000 boats)
        # is hundreds of miss events.
        now = time.monotonic()
        with self._missed_lock:
            self._missed += int(miss.nb)
            total = self._missed
            if now < self._next_miss_log:
                return
            self._next_miss_log = now + _REMIND_S
        log.warning("%s: %d sample(s) missed for good (not recovered); %d so far on this bus", what, miss.nb, total)

    def declare_publishers(self, keys: Iterable[str], *, encoding: str = JSON, history: int = 0) -> None:
        self._check_open()
        if history < 0:
            raise BusError(f"history must be >= 0 (got {history})")
        for key in keys:
            if history > 0 and self._history.get(key) != history:
                self._key(key, concrete=True)
                with self._lock:
                    self._history[key] = history
                    old = self._publishers.pop(key, None)
                if old is not None:
                    _undeclare(old[0], "publisher")
            if key not in self._publishers:
                self._publisher(key, encoding)

    def publish(self, key: str, payload: bytes, *, encoding: str = JSON) -> None:
        entry = self._publishers.get(key)
        if entry is None:
            entry = self._publisher(key, encoding)
        publisher, declared = entry
        try:
            if encoding == declared:
                # The publisher's own encoding: no per-put encoding, a put several times cheaper (docs/benchmarks.md,
                # "From the notes: the boat service").
                publisher.put(payload)
            else:
                publisher.put(payload, encoding=encoding)
        except RuntimeError:
            # Another thread evicted and undeclared this publisher while we used it ("Already borrowed" from
            # the binding): the sample is not lost, it goes out through the session instead.
            self._session_put(key, payload, encoding)
        except zenoh.ZError as exc:
            self._check_open()
            raise BusError(f"publish on {key!r}: {_short_zerror(exc)}") from None

    def _session_put(self, key: str, payload: bytes, encoding: str) -> None:
        try:
            self._session.put(self._key(key, concrete=True), payload, encoding=encoding)
        except zenoh.ZError as exc:
            self._check_open()
            raise BusError(f"publish on {key!r}: {_short_zerror(exc)}") from None

    def _publisher(self, key: str, encoding: str) -> tuple[Any, str]:
        # Declared publishers are cached per key, with the encoding of their first put as their own: a put
        # through one is cheaper than session.put, and cheaper still without an encoding to convert.
        ke = self._key(key, concrete=True)
        with self._lock:
            self._check_open()
            entry = self._publishers.get(key)
            if entry is None:
                history = self._history.get(key, 0)
                try:
                    publisher: Any
                    if history > 0:
                        publisher = zenoh.ext.declare_advanced_publisher(
                            self._session,
                            ke,
                            encoding=encoding,
                            congestion_control=self._congestion,
                            cache=zenoh.ext.CacheConfig(history),
                            # Sequence numbers only: recovering subscribers ask (RECOVERY_QUERY_S), no heartbeat.
                            sample_miss_detection=zenoh.ext.MissDetectionConfig(
                                heartbeat=None, sporadic_heartbeat=None
                            ),
                            publisher_detection=True,
                        )
                    else:
                        publisher = self._session.declare_publisher(
                            ke, encoding=encoding, congestion_control=self._congestion
                        )
                except zenoh.ZError as exc:
                    raise BusError(f"declare publisher {key!r}: {_short_zerror(exc)}") from None
                entry = self._publishers[key] = (publisher, encoding)
                if len(self._publishers) > _MAX_PUBLISHERS:
                    # History publishers are never evicted: their cache is what recovering subscribers ask.
                    for old_key in self._publishers:
                        if old_key not in self._history:
                            oldest, _enc = self._publishers.pop(old_key)
                            _undeclare(oldest, "publisher")
                            break
            return entry

    def subscribe(
        self, key_expr: str, callback: SampleCallback, *, inline: bool = False, recover: bool = False
    ) -> Handle:
        ke = self._key(key_expr)

        def on_sample(sample: zenoh.Sample) -> None:
            callback(_to_sample(sample))

        if recover:
            return self._declare(
                f"recovering subscriber {key_expr!r}", lambda h: self._advanced(h, ke, on_sample, inline)
            )
        return self._declare(
            f"subscriber {key_expr!r}",
            lambda h: self._session.declare_subscriber(
                # indirect=False: called from Zenoh's receiving thread, not handed to a Python thread of its own.
                ke,
                zenoh.handlers.Callback(self._guard(h, key_expr, on_sample), indirect=not inline),
            ),
        )

    def _advanced(
        self, handle: _ZHandle, ke: zenoh.KeyExpr, on_sample: Callable[[zenoh.Sample], None], inline: bool
    ) -> _Advanced:
        what = str(ke)
        subscriber = zenoh.ext.declare_advanced_subscriber(
            self._session,
            ke,
            zenoh.handlers.Callback(self._guard(handle, what, on_sample), indirect=not inline),
            # History from publishers detected late, i.e. also when a publisher is reachable again after a
            # cut. All their cache (no bound here: each publisher bounds its own).
            history=zenoh.ext.HistoryConfig(detect_late_publishers=True),
            # The stub says float; the 1.10.2 binding refuses one ("cannot be converted to 'PyDelta'").
            recovery=zenoh.ext.RecoveryConfig(
                heartbeat=None,
                periodic_queries=datetime.timedelta(seconds=RECOVERY_QUERY_S),  # type: ignore[arg-type]
            ),
        )
        try:
            listener = subscriber.sample_miss_listener(lambda miss: self._on_miss(what, miss))
        except BaseException:
            subscriber.undeclare()  # type: ignore[no-untyped-call]
            raise
        return _Advanced(subscriber, listener)

    def inbox(self, key_exprs: Sequence[str]) -> Inbox:
        inbox = _ZInbox()
        put = inbox.queue.put
        try:
            for key_expr in key_exprs:
                ke = self._key(key_expr)
                inbox.handles.append(
                    self._declare(
                        f"inbox subscriber {key_expr!r}",
                        # The C-level put, called inline: it cannot raise (an unbounded queue), needs no guard.
                        lambda h, ke=ke: self._session.declare_subscriber(  # type: ignore[misc]
                            ke, zenoh.handlers.Callback(put, indirect=False)
                        ),
                    )
                )
        except BaseException:
            inbox.close()
            raise
        return inbox

    def latest(self, key_expr: str) -> Latest:
        ke = self._key(key_expr)
        handle = self._declare(
            f"latest subscriber {key_expr!r}",
            lambda h: self._session.declare_subscriber(ke, zenoh.handlers.RingChannel(1)),
        )
        return _ZLatest(handle)

    def declare_queryable(self, key_expr: str, handler: QueryHandler) -> Handle:
        ke = self._key(key_expr)

        def on_query(query: zenoh.Query) -> None:
            try:
                handler(_ZQuery(query))
            finally:
                # Finalize now: a reference kept elsewhere (a traceback, a list) would otherwise keep the
                # query open and the querier would wait for its timeout.
                query.drop()  # type: ignore[no-untyped-call]

        return self._declare(
            f"queryable {key_expr!r}",
            lambda h: self._session.declare_queryable(ke, self._guard(h, key_expr, on_query)),
        )

    def get(self, selector: str, *, timeout_s: float = 1.0, payload: bytes | None = None) -> list[Reply]:
        self._check_open()
        if self in _local.active:
            raise BusError("get() called from inside a bus callback: it would block a Zenoh thread")
        key_expr = selector.partition("?")[0]
        self._key(key_expr)
        try:
            replies = self._session.get(
                selector,
                target=zenoh.QueryTarget.ALL,
                consolidation=zenoh.ConsolidationMode.NONE,
                timeout=timeout_s,
                payload=payload,
            )
            out: list[Reply] = []
            for reply in replies:
                sample = reply.ok
                if sample is not None:
                    out.append(Reply(str(sample.key_expr), sample.payload.to_bytes(), str(sample.encoding)))
                else:
                    err = reply.err
                    if err is None:
                        continue
                    payload_err, encoding = err.payload.to_bytes(), str(err.encoding)
                    if payload_err == b"Timeout" and encoding.startswith("zenoh/"):
                        # Zenoh's own marker (from the querier's or a replier's session) that some queryable
                        # did not answer in time: not a reply. Our reply_err never uses a zenoh/ encoding.
                        continue
                    out.append(Reply(key_expr, payload_err, encoding, ok=False))
        except zenoh.ZError as exc:
            self._check_open()
            raise BusError(f"get {selector!r}: {_short_zerror(exc)}") from None
        return out

    def declare_token(self, key: str) -> Handle:
        ke = self._key(key, concrete=True)
        return self._declare(f"liveliness token {key!r}", lambda h: self._session.liveliness().declare_token(ke))

    def subscribe_liveliness(self, key_expr: str, callback: LivelinessCallback, *, history: bool = True) -> Handle:
        ke = self._key(key_expr)

        def on_sample(sample: zenoh.Sample) -> None:
            callback(LivelinessEvent(key=str(sample.key_expr), alive=sample.kind == zenoh.SampleKind.PUT))

        return self._declare(
            f"liveliness subscriber {key_expr!r}",
            lambda h: self._session.liveliness().declare_subscriber(
                ke, self._guard(h, key_expr, on_sample), history=history
            ),
        )

    def alive_tokens(self, key_expr: str, *, timeout_s: float = 1.0) -> list[str]:
        self._check_open()
        if self in _local.active:
            raise BusError("alive_tokens() called from inside a bus callback: it would block a Zenoh thread")
        ke = self._key(key_expr)
        try:
            keys = {str(r.ok.key_expr) for r in self._session.liveliness().get(ke, timeout=timeout_s) if r.ok}
        except zenoh.ZError as exc:
            self._check_open()
            raise BusError(f"liveliness get {key_expr!r}: {_short_zerror(exc)}") from None
        return sorted(keys)

    def close(self) -> None:
        if self in _local.active:
            raise BusError("close() called from inside one of this bus's callbacks; set a stop event instead")
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._publishers.clear()
            self._handles.clear()
        _open_buses.discard(self)
        try:
            self._session.close()  # type: ignore[no-untyped-call]  # undeclares every entity of the session
        except zenoh.ZError as exc:
            log.warning("closing the Zenoh session: %s", _short_zerror(exc))
