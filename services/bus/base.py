"""The messaging seam: a small bus interface that every service uses, whatever carries the bytes.

Two implementations share these semantics (one contract test suite runs against both):
:class:`services.bus.zenoh_bus.ZenohBus` (real Zenoh sessions) and :class:`services.bus.fake.FakeBus`
(in memory, for unit tests of service logic).

Semantics every implementation keeps:

- Keys are Zenoh key expressions (``*`` = one chunk, ``**`` = any number of chunks, ``@...`` chunks are
  verbatim and never matched by wildcards). An invalid key raises :class:`common.errors.BusError`.
- Payloads are ``bytes``; the encoding is a MIME string (:data:`JSON` or :data:`TEXT`).
- Callbacks run on a thread that is not yours (a Zenoh thread; in the fake, the publisher's thread). Keep
  them short, never block them on the bus itself, and never close the bus from inside one (set a stop
  event instead). A callback that raises is logged and the bus goes on. A subscription made with
  ``inline=True`` asks for its callback to run on the transport's receiving thread itself (no hand-off to a
  thread of its own): the cheapest delivery, for callbacks that return within a fraction of a millisecond
  and never wait on a lock held for long, since every other message of the session waits for them.
- Inboxes (:meth:`Bus.inbox`): samples of some key expressions queued by the bus, with no user code on the
  receiving side at all, for a thread of the owner's to take in batches. The cheapest way to receive a
  high-rate stream, and the owner sees how much piled up (a boat process conflates its frames with it).
- ``close()`` is idempotent on the bus and on every handle; after the bus is closed every operation
  raises BusError. Closing the bus undeclares everything declared through it.
- Liveliness: a token is alive until its handle is closed, its bus closes or its process dies; a
  liveliness subscriber sees ``alive=True``/``alive=False`` events, and with ``history=True`` also an
  ``alive=True`` event for every token already alive when it subscribes.
- Recovery (``declare_publishers(keys, history=N)`` with ``subscribe(..., recover=True)``): a publisher keeps
  the last ``N`` samples of each such key and numbers them; a recovering subscriber gets, in order and without
  duplicates, what it missed of them (a link cut, a router restart) as soon as the publisher is reachable
  again, and at subscription the samples still cached (history). Samples already gone from the cache are
  counted in :attr:`Bus.missed_samples` (and logged). Plain subscribers and plain publishers are unaffected:
  what is published while no route exists is lost for them.
- Typed subscriptions (:meth:`Bus.subscribe_model`): the sample's kind, its decoding and validation into a
  wire model of :mod:`common.messages` and the counting of what is refused happen once, here, for every
  implementation; the handler receives a validated model (and the sample, for its key and bytes) and an
  exception it raises is counted (``internal error in <what>``) and logged, never propagated.
- Queries: ``get`` collects replies from every matching queryable until all have answered or ``timeout_s``
  expires; replies are not de-duplicated. A queryable handler replies synchronously through ``query.reply``
  (a reply key must intersect the query's key expression, else BusError).
"""

from __future__ import annotations

import abc
import collections
import functools
import logging
import os
import threading
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Final, Literal, NamedTuple, ParamSpec, Protocol, Self, TypeVar

from common.errors import BusError, MessageError
from common.messages import WireModel, decode

__all__ = [
    "JSON",
    "TEXT",
    "BadInput",
    "Bus",
    "Handle",
    "Inbox",
    "Latest",
    "LivelinessCallback",
    "LivelinessEvent",
    "Query",
    "QueryHandler",
    "Reply",
    "Sample",
    "SampleCallback",
    "decode_sample",
    "guarded",
    "survive",
]

log = logging.getLogger(__name__)

JSON: Final = "application/json"
TEXT: Final = "text/plain"


class Sample(NamedTuple):
    """One received publication: the concrete key it was put on, its bytes and encoding.

    A named tuple: one is built for every message received, and it is cheaper to build than a frozen dataclass
    (docs/benchmarks.md, "From the notes: code comments")."""

    key: str
    payload: bytes
    encoding: str = JSON
    kind: Literal["put", "delete"] = "put"


@dataclass(frozen=True, slots=True)
class Reply:
    """One answer to a ``get``: ``ok`` False for an error reply (its payload then explains the error)."""

    key: str
    payload: bytes
    encoding: str = JSON
    ok: bool = True


@dataclass(frozen=True, slots=True)
class LivelinessEvent:
    """A liveliness token appeared (``alive=True``) or disappeared (``alive=False``) on ``key``."""

    key: str
    alive: bool


class Query(Protocol):
    """A query received by a queryable handler; reply (zero or more times) before the handler returns."""

    @property
    def key_expr(self) -> str:
        """The key expression the querier asked for (may contain wildcards)."""
        ...

    @property
    def parameters(self) -> str:
        """The selector's parameters (the text after ``?``), empty if none."""
        ...

    @property
    def payload(self) -> bytes | None:
        """Bytes sent with the query, if any."""
        ...

    def reply(self, key: str, payload: bytes, *, encoding: str = JSON) -> None:
        """Send one reply on ``key`` (which must intersect :attr:`key_expr`); raises BusError otherwise."""
        ...

    def reply_err(self, payload: bytes, *, encoding: str = TEXT) -> None:
        """Send an error reply (the querier sees a Reply with ``ok=False``); ``encoding`` not ``zenoh/...``."""
        ...


SampleCallback = Callable[[Sample], None]
M = TypeVar("M", bound=WireModel)
P = ParamSpec("P")
QueryHandler = Callable[[Query], None]
LivelinessCallback = Callable[[LivelinessEvent], None]


class Handle(Protocol):
    """Something declared on a bus (subscriber, queryable, token); ``close()`` undeclares it, idempotent."""

    def close(self) -> None: ...


class Inbox(abc.ABC):
    """Samples queued for their owner (:meth:`Bus.inbox`); ``close()`` undeclares its subscriptions."""

    @abc.abstractmethod
    def take(self, timeout_s: float = 0.0) -> list[Sample]:
        """Every sample queued so far, oldest first (empties the queue). With none queued, waits up to
        ``timeout_s`` seconds for one; returns [] if none came (or the inbox is closed)."""

    @abc.abstractmethod
    def close(self) -> None:
        """Undeclare the subscriptions; samples still queued are dropped. Idempotent."""


class Latest(abc.ABC):
    """The newest sample of a key expression (:meth:`Bus.latest`); ``close()`` undeclares its subscription."""

    @abc.abstractmethod
    def take(self) -> Sample | None:
        """The newest sample since the last take (older ones are gone), or None: nothing new, or closed."""

    @abc.abstractmethod
    def close(self) -> None:
        """Undeclare the subscription. Idempotent."""


class _CallbackLatest(Latest):
    """:meth:`Bus.latest` for any bus: an inline subscription that keeps the newest sample."""

    def __init__(self) -> None:
        self._sample: Sample | None = None
        self._lock = threading.Lock()
        self.handle: Handle | None = None

    def put(self, sample: Sample) -> None:
        with self._lock:
            self._sample = sample

    def take(self) -> Sample | None:
        with self._lock:
            sample, self._sample = self._sample, None
        return sample

    def close(self) -> None:
        if self.handle is not None:
            self.handle.close()
        with self._lock:
            self._sample = None


class _CallbackInbox(Inbox):
    """:meth:`Bus.inbox` for any bus: inline subscriptions that append to a deque under a condition."""

    def __init__(self) -> None:
        self._items: collections.deque[Sample] = collections.deque()
        self._cond = threading.Condition()
        self.handles: list[Handle] = []

    def put(self, sample: Sample) -> None:
        with self._cond:
            self._items.append(sample)
            self._cond.notify()

    def take(self, timeout_s: float = 0.0) -> list[Sample]:
        with self._cond:
            if not self._items and timeout_s > 0.0:
                self._cond.wait(timeout_s)
            out = list(self._items)
            self._items.clear()
        return out

    def close(self) -> None:
        for handle in self.handles:
            handle.close()
        with self._cond:
            self._items.clear()


class BadInput(Protocol):
    """Where refused input is counted by kind (:class:`services.runtime.Counters` is one): ``count`` returns the
    kind's count so far and logs ``detail`` (rate-limited)."""

    def count(self, kind: str, detail: str = "") -> int: ...


def decode_sample(model_type: type[M], sample: Sample, counters: BadInput, *, kind: str = "") -> M | None:
    """``sample`` decoded and validated into ``model_type``, or None when refused: a delete (the fleet's keys
    carry states and events, never removals) or a payload the model refuses, counted under ``kind`` (default
    ``"bad <Model>"``) with the reason, naming the field, and the key. Never raises for bad input."""
    if sample.kind == "delete":
        counters.count(kind or f"bad {model_type.__name__}", f"delete on {sample.key}")
        return None
    try:
        return decode(model_type, sample.payload)
    except MessageError as exc:
        counters.count(kind or f"bad {model_type.__name__}", f"{exc} on {sample.key}")
        return None


def survive(counters: BadInput, what: str, exc: BaseException, logger: logging.Logger | None = None) -> int:
    """Count (kind ``"internal error in <what>"``) and log an exception raised while processing one input,
    so that the loop or callback that caught it goes on; return the count of that kind.

    The first of a kind is logged with its traceback (ERROR); later ones go through the counters' rate-limited
    log, with the place where they were raised. For the ``except Exception`` of a service loop: one bad input
    or one bug met by one input must never stop a service (its boats would all lose their commands or verdicts).
    """
    kind = f"internal error in {what}"
    tb = exc.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    where = "" if tb is None else f" at {os.path.basename(tb.tb_frame.f_code.co_filename)}:{tb.tb_lineno}"
    n = counters.count(kind, f"{type(exc).__name__}: {exc}{where}"[:500])
    if n == 1:
        (logger or log).error("%s raised (the service goes on)", what, exc_info=exc)
    return n


def guarded(callback: Callable[P, None], counters: BadInput, what: str) -> Callable[P, None]:
    """``callback`` wrapped so that an ``Exception`` it raises goes to :func:`survive` (counted and logged)
    instead of propagating: for bus callbacks and the per-input steps of a service's loop."""

    @functools.wraps(callback)
    def run(*args: P.args, **kwargs: P.kwargs) -> None:
        try:
            callback(*args, **kwargs)
        except Exception as exc:
            survive(counters, what, exc)

    return run


class Bus(abc.ABC):
    """A connection to the fleet's message bus. Use as a context manager so it is closed on every exit path.

    Every method raises :class:`common.errors.BusError` when the bus is closed or a key is invalid.
    """

    @abc.abstractmethod
    def publish(self, key: str, payload: bytes, *, encoding: str = JSON) -> None:
        """Put ``payload`` on the concrete ``key`` (no wildcards). Fire and forget: no subscriber, no error."""

    def declare_publishers(self, keys: Iterable[str], *, encoding: str = JSON, history: int = 0) -> None:
        """Get ready to publish on the concrete ``keys`` with ``encoding``, now rather than at each key's first
        :meth:`publish`: a process that starts publishing on hundreds of keys at once (the simulator's first
        tick, a boat process's first commands) otherwise declares them all in the middle of its first frames.
        Publishing works the same with or without it.

        ``history`` > 0: keep the last ``history`` samples of each key for recovering subscribers (see the
        module docstring); the memory is bounded by ``history`` samples per key. 0 (default): plain.

        This default only checks that the bus is open (an invalid key raises at its first publish); the fake
        also checks the keys, the Zenoh bus declares (and keeps) a publisher per key.

        Raises:
            BusError: a closed bus, a negative ``history``; with the fake and Zenoh buses also a key that is
                invalid or not concrete.
        """
        if self.closed:
            raise BusError("bus is closed")
        if history < 0:
            raise BusError(f"history must be >= 0 (got {history})")
        del keys, encoding

    @abc.abstractmethod
    def subscribe(
        self, key_expr: str, callback: SampleCallback, *, inline: bool = False, recover: bool = False
    ) -> Handle:
        """Call ``callback(sample)`` for every publication on a key intersecting ``key_expr``.

        ``inline``: run the callback on the receiving thread (see the module docstring); for short callbacks
        on high-rate keys. Delivery order and semantics are the same either way.

        ``recover``: also receive, in order, what publishers declared with ``history`` published while this
        subscriber could not hear them, and at subscription what they still cache (see the module docstring).
        """

    def subscribe_model(
        self,
        key_expr: str,
        model_type: type[M],
        handler: Callable[[M, Sample], None],
        *,
        counters: BadInput,
        what: str = "",
        kind: str = "",
        inline: bool = False,
        recover: bool = False,
    ) -> Handle:
        """:meth:`subscribe` with the messages decoded: ``handler(model, sample)`` for every publication on
        ``key_expr`` that decodes and validates as ``model_type``; ``sample`` gives its key and its bytes.

        What is refused never reaches the handler and is counted in ``counters`` under ``kind`` (default
        ``"bad <Model>"``, e.g. ``"bad SensorFrame"``) with the reason, naming the field, and the key
        (:func:`decode_sample`): a payload the model refuses, and a delete. An exception the handler raises is
        counted as ``"internal error in <what>"`` (default ``what``: ``"the <Model> handler"``) and logged with
        its traceback the first time (:func:`survive`); the next message is handled. ``inline`` and
        ``recover`` are :meth:`subscribe`'s.

        Raises:
            BusError: an invalid key expression or a closed bus.
        """
        name = what or f"the {model_type.__name__} handler"

        def on_sample(sample: Sample) -> None:
            try:
                message = decode_sample(model_type, sample, counters, kind=kind)
                if message is not None:
                    handler(message, sample)
            except Exception as exc:
                survive(counters, name, exc)

        return self.subscribe(key_expr, on_sample, inline=inline, recover=recover)

    @property
    def missed_samples(self) -> int:
        """Samples that recovering subscriptions of this bus know they missed for good (gone from the cache)."""
        return 0

    def inbox(self, key_exprs: Sequence[str]) -> Inbox:
        """Queue every publication on a key intersecting one of ``key_exprs`` for :meth:`Inbox.take`.

        This default works on any bus (inline subscriptions appending to a queue); an implementation may do
        better (the Zenoh bus queues without running any Python code on its receiving thread).

        Raises:
            BusError: an invalid key expression or a closed bus (nothing stays declared then).
        """
        inbox = _CallbackInbox()
        try:
            for key_expr in key_exprs:
                inbox.handles.append(self.subscribe(key_expr, inbox.put, inline=True))
        except BaseException:
            inbox.close()
            raise
        return inbox

    def latest(self, key_expr: str) -> Latest:
        """Keep only the newest publication on ``key_expr`` for :meth:`Latest.take` (a state read now and then,
        published far more often: a boat's wind for the traffic service's cycle).

        This default works on any bus (an inline subscription storing the newest sample); the Zenoh bus keeps
        it in a ring of one inside Zenoh, so no Python code runs for the samples nobody takes.

        Raises:
            BusError: an invalid key expression or a closed bus.
        """
        latest = _CallbackLatest()
        latest.handle = self.subscribe(key_expr, latest.put, inline=True)
        return latest

    @abc.abstractmethod
    def declare_queryable(self, key_expr: str, handler: QueryHandler) -> Handle:
        """Answer ``get`` requests whose key expression intersects ``key_expr`` by calling ``handler(query)``."""

    @abc.abstractmethod
    def get(self, selector: str, *, timeout_s: float = 1.0, payload: bytes | None = None) -> list[Reply]:
        """Query every matching queryable; return all replies received within ``timeout_s`` seconds.

        ``selector`` is a key expression, optionally followed by ``?parameters``. Blocks the calling thread
        (never call it from a bus callback).
        """

    @abc.abstractmethod
    def declare_token(self, key: str) -> Handle:
        """Declare a liveliness token on ``key``; it stays alive until closed or until this bus/process ends."""

    @abc.abstractmethod
    def subscribe_liveliness(self, key_expr: str, callback: LivelinessCallback, *, history: bool = True) -> Handle:
        """Call ``callback(event)`` when a token matching ``key_expr`` appears or disappears.

        With ``history`` the tokens already alive are reported first (as ``alive=True`` events).
        """

    @abc.abstractmethod
    def alive_tokens(self, key_expr: str, *, timeout_s: float = 1.0) -> list[str]:
        """Keys of the liveliness tokens matching ``key_expr`` alive now (sorted, without duplicates)."""

    @abc.abstractmethod
    def close(self) -> None:
        """Undeclare everything and disconnect. Idempotent. Raises BusError if called from a bus callback."""

    @property
    @abc.abstractmethod
    def closed(self) -> bool:
        """True once :meth:`close` has been called."""

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
