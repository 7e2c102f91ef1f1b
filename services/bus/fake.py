"""An in-memory bus with the semantics of :mod:`services.bus.base`, for unit tests of service logic.

A :class:`FakeNetwork` plays the router; every :class:`FakeBus` connected to it plays one session::

    net = FakeNetwork()
    with net.connect() as boat, net.connect() as shore:
        shore.subscribe("sailfleet/@v1/boat/*/status", got.append)
        boat.publish("sailfleet/@v1/boat/b1/status", payload)   # got has the sample when publish returns

Differences from Zenoh, on purpose: delivery is synchronous (callbacks, queryable handlers and liveliness
events run in the caller's thread before ``publish``/``get``/``declare_token``/``close`` return), so unit
tests need no waiting; nothing is ever lost. A slow queryable handler therefore delays ``get`` (and its
replies are dropped if it took longer than ``timeout_s``: Zenoh would not deliver them either).

Link loss is played explicitly: ``with net.outage(): ...`` delivers nothing between two different buses
(each bus still hears itself, as a Zenoh session does); what is published meanwhile is lost for plain
subscribers, and recovering subscribers (``subscribe(..., recover=True)``) get what history publishers
(``declare_publishers(keys, history=N)``) still cache when the outage ends, as Zenoh's advanced
publisher/subscriber do (what the cache no longer holds is counted in ``missed_samples``). Queries and
liveliness are not affected by an outage.

Everything else follows Zenoh: the same key-expression rules and matching (checked against
``zenoh.KeyExpr`` by the tests), a reply key must intersect the query, liveliness with history, a raising
callback is logged and ignored, closing a bus from its own callback is refused. Thread-safe: the
registries are guarded by one lock that is never held while user code runs.
"""

from __future__ import annotations

import collections
import contextlib
import functools
import itertools
import logging
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Final

from common.errors import BusError
from services.bus.base import (
    JSON,
    TEXT,
    Bus,
    Handle,
    LivelinessCallback,
    LivelinessEvent,
    QueryHandler,
    Reply,
    Sample,
    SampleCallback,
)
from services.bus.keyexpr import check_key_expr, intersects

__all__ = ["FakeBus", "FakeNetwork"]

log = logging.getLogger(__name__)


class _InCallback(threading.local):
    def __init__(self) -> None:
        self.buses: list[FakeBus] = []


_in_callback: Final = _InCallback()


def _guarded(bus: FakeBus, what: str, fn: Callable[[], None]) -> None:
    # Run user code: count this thread as inside a callback of ``bus``; log, never propagate, its errors.
    _in_callback.buses.append(bus)
    try:
        fn()
    except Exception:
        log.exception("bus callback for %s raised; the bus goes on", what)
    finally:
        _in_callback.buses.pop()


@dataclass(eq=False)
class _Entity:
    bus: FakeBus
    key_expr: str
    callback: Callable[..., None]
    kind: str  # "sub" | "queryable" | "token" | "live_sub"
    closed: bool = False
    ident: int = field(default_factory=itertools.count().__next__)
    recover: bool = False
    # Recovering subscribers: the last sequence number delivered from each history cache (by cache id).
    seen: dict[int, int] = field(default_factory=dict)

    def close(self) -> None:
        self.bus._network._undeclare(self)


class _FakeQuery:
    """The query a fake queryable handler receives; collects the replies."""

    def __init__(self, key_expr: str, parameters: str, payload: bytes | None) -> None:
        self._key_expr = key_expr
        self._parameters = parameters
        self._payload = payload
        self.replies: list[Reply] = []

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
        check_key_expr(key)
        if not intersects(key, self._key_expr):
            raise BusError(f"reply on {key!r} does not intersect the query {self._key_expr!r}")
        self.replies.append(Reply(key=key, payload=bytes(payload), encoding=encoding, ok=True))

    def reply_err(self, payload: bytes, *, encoding: str = TEXT) -> None:
        self.replies.append(Reply(key=self._key_expr, payload=bytes(payload), encoding=encoding, ok=False))


@dataclass(eq=False)
class _Cache:
    """The history of one key of one bus (``declare_publishers(..., history=N)``): numbered, bounded."""

    bus: FakeBus
    key: str
    samples: collections.deque[tuple[int, Sample]]
    seq: int = 0
    ident: int = field(default_factory=itertools.count().__next__)


class FakeNetwork:
    """The shared medium of a group of :class:`FakeBus` sessions (a router, in memory)."""

    def __init__(self) -> None:
        self._lock = threading.RLock()
        self._entities: dict[int, _Entity] = {}
        self._caches: dict[int, _Cache] = {}
        self._down = False

    @property
    def down(self) -> bool:
        """True during :meth:`outage`."""
        return self._down

    @contextlib.contextmanager
    def outage(self) -> Iterator[None]:
        """Nothing crosses between buses inside the block; recovering subscribers catch up when it ends."""
        with self._lock:
            self._down = True
        try:
            yield
        finally:
            with self._lock:
                self._down = False
            self._recover()

    def _recover(self) -> None:
        for sub in self._matching_recovering():
            for cache in self._caches_matching(sub.key_expr):
                sub.bus._deliver_history(sub, cache)

    def _matching_recovering(self) -> list[_Entity]:
        with self._lock:
            return [e for e in self._entities.values() if e.kind == "sub" and e.recover]

    def _caches_matching(self, key_expr: str) -> list[_Cache]:
        with self._lock:
            return [c for c in self._caches.values() if intersects(c.key, key_expr)]

    def connect(self) -> FakeBus:
        """A new session on this network."""
        return FakeBus(self)

    def _declare(self, entity: _Entity) -> None:
        with self._lock:
            self._entities[entity.ident] = entity

    def _matching(self, kind: str, key_expr: str) -> list[_Entity]:
        with self._lock:
            return [e for e in self._entities.values() if e.kind == kind and intersects(e.key_expr, key_expr)]

    def _undeclare(self, entity: _Entity) -> None:
        with self._lock:
            if entity.closed:
                return
            entity.closed = True
            del self._entities[entity.ident]
        if entity.kind == "token":
            self._liveliness(LivelinessEvent(key=entity.key_expr, alive=False))

    def _liveliness(self, event: LivelinessEvent) -> None:
        for sub in self._matching("live_sub", event.key):
            if not sub.closed:
                _guarded(sub.bus, sub.key_expr, functools.partial(sub.callback, event))

    def _entities_of(self, bus: FakeBus) -> list[_Entity]:
        with self._lock:
            return [e for e in self._entities.values() if e.bus is bus]

    def _drop_caches_of(self, bus: FakeBus) -> None:
        with self._lock:
            for ident in [i for i, c in self._caches.items() if c.bus is bus]:
                del self._caches[ident]


class FakeBus(Bus):
    """One in-memory session (see the module docstring). ``FakeBus()`` makes its own network."""

    def __init__(self, network: FakeNetwork | None = None) -> None:
        self._network = network if network is not None else FakeNetwork()
        self._closed = False
        self._caches: dict[str, _Cache] = {}
        self._missed = 0
        self._missed_lock = threading.Lock()

    @property
    def missed_samples(self) -> int:
        return self._missed

    @property
    def network(self) -> FakeNetwork:
        """The network this bus is connected to (``network.connect()`` makes a peer)."""
        return self._network

    @property
    def closed(self) -> bool:
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise BusError("bus is closed")

    def declare_publishers(self, keys: Iterable[str], *, encoding: str = JSON, history: int = 0) -> None:
        self._check_open()
        if history < 0:
            raise BusError(f"history must be >= 0 (got {history})")
        for key in keys:
            check_key_expr(key, concrete=True)
            if history > 0:
                old = self._caches.get(key)
                kept = old.samples if old is not None else ()
                cache = _Cache(self, key, collections.deque(kept, maxlen=history), old.seq if old else 0)
                if old is not None:
                    cache.ident = old.ident
                self._caches[key] = cache
                with self._network._lock:
                    self._network._caches[cache.ident] = cache

    def publish(self, key: str, payload: bytes, *, encoding: str = JSON) -> None:
        self._check_open()
        check_key_expr(key, concrete=True)
        sample = Sample(key=key, payload=bytes(payload), encoding=encoding)
        cache = self._caches.get(key)
        seq = 0
        with self._network._lock:
            down = self._network._down
            if cache is not None:
                cache.seq += 1
                seq = cache.seq
                cache.samples.append((seq, sample))
        for sub in self._network._matching("sub", key):
            if sub.closed or (down and sub.bus is not self):
                continue
            if cache is not None and sub.recover:
                with self._network._lock:
                    if sub.seen.get(cache.ident, 0) >= seq:
                        continue
                    sub.seen[cache.ident] = seq
            _guarded(sub.bus, sub.key_expr, functools.partial(sub.callback, sample))

    def delete(self, key: str) -> None:
        """Put a delete on the concrete ``key`` (``Sample.kind == "delete"``, no payload), as another program's
        Zenoh session may: services never delete, and the tests check what they do with one."""
        self._check_open()
        check_key_expr(key, concrete=True)
        sample = Sample(key=key, payload=b"", kind="delete")
        down = self._network._down
        for sub in self._network._matching("sub", key):
            if not sub.closed and not (down and sub.bus is not self):
                _guarded(sub.bus, sub.key_expr, functools.partial(sub.callback, sample))

    def _deliver_history(self, sub: _Entity, cache: _Cache) -> None:
        """Deliver to a recovering subscriber what ``cache`` holds that it has not had yet; count the gap."""
        with self._network._lock:
            if sub.closed:
                return
            last = sub.seen.get(cache.ident)
            todo = [(seq, sample) for seq, sample in cache.samples if last is None or seq > last]
            if not todo:
                return
            if last is not None and todo[0][0] > last + 1:
                with self._missed_lock:
                    self._missed += todo[0][0] - last - 1
            sub.seen[cache.ident] = todo[-1][0]
        for _seq, sample in todo:
            _guarded(sub.bus, sub.key_expr, functools.partial(sub.callback, sample))

    def _declare(self, key_expr: str, callback: Callable[..., None], kind: str) -> _Entity:
        self._check_open()
        check_key_expr(key_expr, concrete=kind == "token")
        entity = _Entity(bus=self, key_expr=key_expr, callback=callback, kind=kind)
        self._network._declare(entity)
        return entity

    def subscribe(
        self, key_expr: str, callback: SampleCallback, *, inline: bool = False, recover: bool = False
    ) -> Handle:
        # Every fake callback already runs on the publisher's thread: ``inline`` changes nothing here.
        entity = self._declare(key_expr, callback, "sub")
        if recover:
            entity.recover = True
            for cache in self._network._caches_matching(key_expr):
                # History: what the cache holds now (a cache of another bus only when the network is up).
                if cache.bus is self or not self._network._down:
                    self._deliver_history(entity, cache)
        return entity

    def declare_queryable(self, key_expr: str, handler: QueryHandler) -> Handle:
        return self._declare(key_expr, handler, "queryable")

    def get(self, selector: str, *, timeout_s: float = 1.0, payload: bytes | None = None) -> list[Reply]:
        self._check_open()
        key_expr, _, parameters = selector.partition("?")
        check_key_expr(key_expr)
        replies: list[Reply] = []
        for queryable in self._network._matching("queryable", key_expr):
            if queryable.closed:
                continue
            query = _FakeQuery(key_expr, parameters, None if payload is None else bytes(payload))
            start = time.monotonic()
            _guarded(queryable.bus, queryable.key_expr, functools.partial(queryable.callback, query))
            # As if every handler ran in parallel (as in Zenoh): a handler slower than the timeout is not heard.
            if time.monotonic() - start <= timeout_s:
                replies.extend(query.replies)
        return replies

    def declare_token(self, key: str) -> Handle:
        entity = self._declare(key, lambda: None, "token")
        self._network._liveliness(LivelinessEvent(key=key, alive=True))
        return entity

    def subscribe_liveliness(self, key_expr: str, callback: LivelinessCallback, *, history: bool = True) -> Handle:
        entity = self._declare(key_expr, callback, "live_sub")
        if history:
            for key in self.alive_tokens(key_expr):
                _guarded(self, key_expr, functools.partial(callback, LivelinessEvent(key=key, alive=True)))
        return entity

    def alive_tokens(self, key_expr: str, *, timeout_s: float = 1.0) -> list[str]:
        self._check_open()
        check_key_expr(key_expr)
        return sorted({t.key_expr for t in self._network._matching("token", key_expr)})

    def close(self) -> None:
        if self in _in_callback.buses:
            raise BusError("close() called from inside one of this bus's callbacks; set a stop event instead")
        if self._closed:
            return
        self._closed = True
        self._network._drop_caches_of(self)
        for entity in self._network._entities_of(self):
            self._network._undeclare(entity)
