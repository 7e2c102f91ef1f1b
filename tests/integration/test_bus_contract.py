"""One contract suite for every bus: the in-memory fake and real Zenoh sessions through a router process.

Each test gets a ``harness`` (parametrized "fake" / "zenoh"): ``harness.bus()`` opens a session, and
``harness.token_owner(key)`` starts another "process" holding a liveliness token that can crash. The
fake's key-expression matcher is also checked against ``zenoh.KeyExpr`` (an independent oracle).
"""

from __future__ import annotations

import contextlib
import itertools
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Protocol

import pytest
import zenoh
from hypothesis import given, settings
from hypothesis import strategies as st

from common.errors import BusError
from common.keys import KeySpace
from common.messages import ActuatorCommand, encode
from services import runtime
from services.bus.base import JSON, TEXT, Bus, LivelinessEvent, Query, Reply, Sample
from services.bus.fake import FakeBus, FakeNetwork
from services.bus.keyexpr import check_key_expr, intersects
from services.bus.zenoh_bus import ZenohBus, zenoh_config
from tests.integration.conftest import ROOT, RouterProcess, free_port, poll, publish_until, wait_for


class Crashable(Protocol):
    def crash(self) -> None: ...


class Harness(Protocol):
    name: str
    keys: KeySpace

    def bus(self) -> Bus: ...

    def token_owner(self, key: str) -> Crashable: ...

    def outage_bus(self) -> Bus:
        """A bus that :meth:`outage` cuts off (zenoh: on a router of the test's own)."""
        ...

    def outage(self) -> contextlib.AbstractContextManager[None]:
        """Inside the block no message crosses between outage buses (zenoh: their router is down)."""
        ...


@dataclass
class _FakeOwner:
    bus: Bus

    def crash(self) -> None:
        self.bus.close()


@dataclass
class FakeHarness:
    keys: KeySpace
    name: str = "fake"
    network: FakeNetwork = field(default_factory=FakeNetwork)

    def bus(self) -> Bus:
        return self.network.connect()

    def token_owner(self, key: str) -> Crashable:
        owner = self.network.connect()
        owner.declare_token(key)
        return _FakeOwner(owner)

    def outage_bus(self) -> Bus:
        return self.network.connect()

    def outage(self) -> contextlib.AbstractContextManager[None]:
        return self.network.outage()


_OWNER_SCRIPT = """
import sys, threading
from services.bus.zenoh_bus import ZenohBus, zenoh_config
bus = ZenohBus.open(zenoh_config(connect=[sys.argv[1]]), wait_s=10)
bus.declare_token(sys.argv[2])
print("ready", flush=True)
threading.Event().wait()
"""


@dataclass
class _ProcessOwner:
    proc: subprocess.Popen[str]

    def crash(self) -> None:
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(5)
        if self.proc.stdout is not None:
            self.proc.stdout.close()


@dataclass
class ZenohHarness:
    keys: KeySpace
    router: RouterProcess
    name: str = "zenoh"
    procs: list[subprocess.Popen[str]] = field(default_factory=list)
    buses: list[ZenohBus] = field(default_factory=list)
    private: RouterProcess | None = None

    def bus(self) -> Bus:
        bus = ZenohBus.open(zenoh_config(connect=[self.router.endpoint]), wait_s=10.0)
        self.buses.append(bus)
        return bus

    def outage_bus(self) -> Bus:
        if self.private is None:
            self.private = RouterProcess(free_port()).start()
        bus = ZenohBus.open(zenoh_config(connect=[self.private.endpoint]), wait_s=10.0)
        self.buses.append(bus)
        return bus

    @contextlib.contextmanager
    def outage(self) -> Iterator[None]:
        assert self.private is not None, "outage() needs outage_bus() first"
        self.private.kill()
        try:
            yield
        finally:
            self.private.start()

    def token_owner(self, key: str) -> Crashable:
        proc = subprocess.Popen(
            [sys.executable, "-c", _OWNER_SCRIPT, self.router.endpoint, key],
            stdout=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        self.procs.append(proc)
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "ready"
        return _ProcessOwner(proc)


_test_ids = itertools.count()


@pytest.fixture(params=["fake", "zenoh"])
def harness(request: pytest.FixtureRequest) -> Iterator[Harness]:
    # One router per module (zenoh); every test has its own key prefix so tests cannot see each other.
    keys = KeySpace(f"contract/t{next(_test_ids)}")
    if request.param == "fake":
        yield FakeHarness(keys)
        return
    h = ZenohHarness(keys, router=request.getfixturevalue("shared_router"))
    try:
        yield h
    finally:
        try:
            for bus in h.buses:
                bus.close()
        finally:
            if h.private is not None:
                h.private.terminate_quietly()
        for proc in h.procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait(5)
            if proc.stdout is not None:
                proc.stdout.close()


class Inbox:
    """A thread-safe list of what a callback received."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.items: list[Sample] = []

    def __call__(self, sample: Sample) -> None:
        with self._lock:
            self.items.append(sample)

    def payloads(self, key: str | None = None) -> list[bytes]:
        with self._lock:
            return [s.payload for s in self.items if key is None or s.key == key]

    def keys(self) -> set[str]:
        with self._lock:
            return {s.key for s in self.items}


def probe(pub: Bus, key: str, inbox: Inbox, timeout_s: float = 10.0) -> None:
    """Publish on ``key`` until ``inbox`` sees it: the subscription has reached the publisher's side."""

    def seen() -> bool:
        pub.publish(key, b"probe")
        return b"probe" in inbox.payloads(key)

    wait_for(seen, timeout_s, f"subscription to see {key}")


# -- publish / subscribe ------------------------------------------------------------------------------------
def test_publish_reaches_subscriber_with_key_payload_and_encoding(harness: Harness) -> None:
    KS = harness.keys
    a, b = harness.bus(), harness.bus()
    inbox = Inbox()
    b.subscribe(KS.status("b1"), inbox)
    probe(a, KS.status("b1"), inbox)
    a.publish(KS.status("b1"), b'{"x":1}')
    a.publish(KS.status("b1"), b"$AIVDM", encoding=TEXT)
    wait_for(lambda: len(inbox.payloads()) >= 3 and inbox.items[-1].payload == b"$AIVDM", what="two samples")
    samples = [s for s in inbox.items if s.payload != b"probe"]
    assert [(s.key, s.payload, s.encoding, s.kind) for s in samples] == [
        (KS.status("b1"), b'{"x":1}', JSON, "put"),
        (KS.status("b1"), b"$AIVDM", TEXT, "put"),
    ]


def test_declared_publishers_publish_as_before_and_bad_keys_are_refused(harness: Harness) -> None:
    KS = harness.keys
    a, b = harness.bus(), harness.bus()
    inbox = Inbox()
    b.subscribe(KS.all_boats("command"), inbox)
    a.declare_publishers([KS.command("b1"), KS.command("b2")])
    a.declare_publishers([KS.command("b1")])  # again: nothing changes
    probe(a, KS.command("b1"), inbox)
    a.publish(KS.command("b2"), b'{"x":2}')
    a.publish(KS.command("b1"), b"$AIVDM", encoding=TEXT)  # another encoding than the declared one
    wait_for(lambda: len([s for s in inbox.items if s.payload != b"probe"]) >= 2, what="two samples")
    samples = [(s.key, s.payload, s.encoding) for s in inbox.items if s.payload != b"probe"]
    assert samples == [(KS.command("b2"), b'{"x":2}', JSON), (KS.command("b1"), b"$AIVDM", TEXT)]
    for bad in ("a//b", KS.all_boats("command")):
        with pytest.raises(BusError):
            a.declare_publishers([bad])
    a.close()
    with pytest.raises(BusError):
        a.declare_publishers([KS.command("b3")])


def test_latest_keeps_only_the_newest_sample_of_its_key(harness: Harness) -> None:
    KS = harness.keys
    a, b = harness.bus(), harness.bus()
    latest = b.latest(KS.sensors("b1"))
    assert latest.take() is None

    def reached() -> bool:
        a.publish(KS.sensors("b1"), b"probe")
        return latest.take() is not None

    wait_for(reached, what="the latest subscription to see the publisher")
    while latest.take() is not None:  # probes still in flight
        pass
    for i in range(200):
        a.publish(KS.sensors("b1"), str(i).encode())
    a.publish(KS.sensors("b2"), b"another key")
    a.publish(KS.sensors("b1"), b"end", encoding=TEXT)
    taken: list[bytes] = []

    def newest_taken() -> bool:
        sample = latest.take()
        if sample is not None:
            assert (sample.key, sample.kind) == (KS.sensors("b1"), "put")
            taken.append(sample.payload)
        return taken[-1:] == [b"end"]

    wait_for(newest_taken, what="the newest sample")
    assert b"another key" not in taken
    assert len(taken) < 150  # not a queue (201 sent): what was overwritten before a take is gone
    numbers = [int(p) for p in taken[:-1] if p != b"probe"]
    assert numbers == sorted(numbers)
    assert latest.take() is None  # taken once
    latest.close()
    latest.close()
    a.publish(KS.sensors("b1"), b"after close")
    assert latest.take() is None
    with pytest.raises(BusError):
        b.latest("a//b")


def test_order_is_kept_and_nothing_is_lost_on_one_key(harness: Harness) -> None:
    KS = harness.keys
    a, b = harness.bus(), harness.bus()
    inbox = Inbox()
    b.subscribe(KS.sensors("b1"), inbox)
    probe(a, KS.sensors("b1"), inbox)
    sent = [str(i).encode() for i in range(500)]
    for payload in sent:
        a.publish(KS.sensors("b1"), payload)
    wait_for(lambda: len(inbox.payloads()) >= len(sent) + 1, what="500 samples")
    assert [p for p in inbox.payloads() if p != b"probe"] == sent


# -- recovery: history publishers and recovering subscribers ----------------------------------------------
def _numbered(inbox: Inbox) -> list[int]:
    return [int(p) for p in inbox.payloads() if p.isdigit()]


def test_a_recovering_subscriber_gets_the_history_still_cached(harness: Harness) -> None:
    KS = harness.keys
    pub, late, plain = harness.bus(), harness.bus(), harness.bus()
    pub.declare_publishers([KS.status("b1")], history=5)
    for i in range(8):
        pub.publish(KS.status("b1"), str(i).encode())
    got, none = Inbox(), Inbox()
    late.subscribe(KS.all_boats("status"), got, recover=True)
    wait_for(lambda: len(_numbered(got)) >= 5, what="the 5 cached samples")
    assert _numbered(got) == [3, 4, 5, 6, 7]  # the bound: the 5 newest, oldest first
    # A plain subscriber made now (the 8 samples are long delivered) gets no history, only what follows.
    plain.subscribe(KS.status("b1"), none)
    probe(pub, KS.status("b1"), none)
    pub.publish(KS.status("b1"), b"8")
    wait_for(lambda: 8 in _numbered(got) and 8 in _numbered(none), what="a live sample after the history")
    assert _numbered(got) == [3, 4, 5, 6, 7, 8]
    assert _numbered(none) == [8]
    assert late.missed_samples == 0
    with pytest.raises(BusError):
        pub.declare_publishers([KS.status("b2")], history=-1)


def test_nothing_published_during_an_outage_is_lost_for_a_recovering_subscriber(harness: Harness) -> None:
    KS = harness.keys
    key = KS.status("b1")
    pub, rec_bus, plain_bus = harness.outage_bus(), harness.outage_bus(), harness.outage_bus()
    pub.declare_publishers([key], history=100)
    rec, plain = Inbox(), Inbox()
    rec_bus.subscribe(key, rec, recover=True)
    plain_bus.subscribe(key, plain)
    probe(pub, key, plain)
    wait_for(lambda: b"probe" in rec.payloads(), what="the recovering subscriber to hear the publisher")
    for i in range(5):
        pub.publish(key, str(i).encode())
    wait_for(lambda: len(_numbered(rec)) == 5 and len(_numbered(plain)) == 5, what="samples before the outage")
    with harness.outage():
        for i in range(5, 25):
            pub.publish(key, str(i).encode())
    wait_for(lambda: len(_numbered(rec)) >= 25, 30.0, "the outage's samples to be recovered")
    assert _numbered(rec) == list(range(25))  # every one, in order, no duplicate
    assert not set(_numbered(plain)) & set(range(5, 25))  # plain pub/sub lost them
    assert rec_bus.missed_samples == 0
    # Live traffic goes on for both after the outage.
    publish_until(pub, key, b"after", lambda: b"after" in plain.payloads() and b"after" in rec.payloads())


def test_what_the_cache_no_longer_holds_is_counted_as_missed(harness: Harness) -> None:
    KS = harness.keys
    key = KS.status("b1")
    pub, rec_bus = harness.outage_bus(), harness.outage_bus()
    pub.declare_publishers([key], history=3)
    rec = Inbox()
    rec_bus.subscribe(key, rec, recover=True)
    probe(pub, key, rec)
    pub.publish(key, b"0")
    wait_for(lambda: _numbered(rec) == [0], what="a sample before the outage")
    with harness.outage():
        for i in range(1, 11):
            pub.publish(key, str(i).encode())
    wait_for(lambda: rec_bus.missed_samples >= 7 and len(_numbered(rec)) >= 4, 30.0, "the gap to be counted")
    assert _numbered(rec) == [0, 8, 9, 10]
    assert rec_bus.missed_samples == 7


def test_inline_and_threaded_subscriptions_receive_the_same_samples(harness: Harness) -> None:
    KS = harness.keys
    a, b = harness.bus(), harness.bus()
    threaded, inline = Inbox(), Inbox()
    b.subscribe(KS.sensors("b1"), threaded)
    b.subscribe(KS.sensors("b1"), inline, inline=True)
    probe(a, KS.sensors("b1"), threaded)
    probe(a, KS.sensors("b1"), inline)
    sent = [str(i).encode() for i in range(300)]
    for payload in sent:
        a.publish(KS.sensors("b1"), payload)
    wait_for(lambda: len(threaded.payloads()) >= 302 and len(inline.payloads()) >= 302, what="300 samples twice")
    assert [p for p in inline.payloads() if p != b"probe"] == sent
    assert [p for p in threaded.payloads() if p != b"probe"] == sent


def test_an_inbox_queues_its_keys_samples_in_order_until_taken(harness: Harness) -> None:
    KS = harness.keys
    a, b = harness.bus(), harness.bus()
    inbox = b.inbox([KS.sensors("b1"), KS.all_boats("mission")])
    assert inbox.take() == []
    started = time.monotonic()
    assert inbox.take(timeout_s=0.05) == []  # waits, then gives up
    assert time.monotonic() - started >= 0.04
    # The subscriptions take a moment to reach the publisher's side through a router.
    publish_until(a, KS.sensors("b1"), b"probe", lambda: inbox.take(timeout_s=0.05))
    while inbox.take(timeout_s=0.2):  # probes still in flight
        pass
    a.publish(KS.status("b1"), b"not in the inbox")
    for i in range(200):
        a.publish(KS.sensors("b1"), str(i).encode())
        if i % 50 == 0:
            a.publish(KS.mission(f"b{i}"), b'{"m":1}', encoding=TEXT)
    got: list[Sample] = []

    def all_taken() -> bool:
        got.extend(inbox.take(timeout_s=0.05))
        return len(got) >= 204

    wait_for(all_taken, what="204 queued samples")
    assert [s.payload for s in got if s.key == KS.sensors("b1")] == [str(i).encode() for i in range(200)]
    assert [(s.key, s.encoding, s.kind) for s in got if s.key != KS.sensors("b1")] == [
        (KS.mission(f"b{i}"), TEXT, "put") for i in range(0, 200, 50)
    ]
    assert {s.encoding for s in got if s.key == KS.sensors("b1")} == {JSON}
    assert all(s.key != KS.status("b1") for s in got)
    # Closed: nothing more is queued, take returns nothing, close again is harmless.
    inbox.close()
    a.publish(KS.sensors("b1"), b"after close")
    assert inbox.take(timeout_s=0.2) == []
    inbox.close()


def test_an_inbox_with_an_invalid_key_expression_raises_and_leaves_nothing_declared(harness: Harness) -> None:
    KS = harness.keys
    b = harness.bus()
    with pytest.raises(BusError, match="invalid key expression"):
        b.inbox([KS.sensors("b1"), "bad//key"])


def test_a_bus_hears_itself(harness: Harness) -> None:
    # Several services (or boats) may share one process and one bus: local delivery must work.
    KS = harness.keys
    bus = harness.bus()
    inbox = Inbox()
    bus.subscribe(KS.status("self"), inbox)
    bus.declare_queryable(KS.mission("self"), lambda q: q.reply(KS.mission("self"), b"mine"))
    events = Events()
    bus.subscribe_liveliness(KS.all_alive(), events)
    bus.declare_token(KS.alive("boat", "self"))
    publish_until(bus, KS.status("self"), b"hello", lambda: b"hello" in inbox.payloads(), what="own publication")
    assert [r.payload for r in wait_for(lambda: bus.get(KS.mission("self")), what="own queryable")] == [b"mine"]
    wait_for(lambda: events.has(KS.alive("boat", "self"), True), what="own token")


def test_wildcard_subscriptions_select_by_key_expression(harness: Harness) -> None:
    KS = harness.keys
    a, b = harness.bus(), harness.bus()
    statuses, boat1, everything = Inbox(), Inbox(), Inbox()
    b.subscribe(KS.all_boats("status"), statuses)
    b.subscribe(KS.one_boat("b1"), boat1)
    b.subscribe(KS.everything(), everything)
    probe(a, KS.status("b1"), statuses)
    probe(a, KS.status("b1"), boat1)
    keys = [KS.status("b1"), KS.status("b2"), KS.sensors("b1"), KS.ais_nmea("rx"), KS.contacts(), "other/x"]
    for key in keys:
        a.publish(key, b"data")
    wait_for(lambda: len(everything.keys()) == 5, what="everything subscriber")
    wait_for(lambda: len(statuses.keys()) == 2, what="status subscriber")
    wait_for(lambda: len(boat1.keys()) == 2, what="boat1 subscriber")
    assert statuses.keys() == {KS.status("b1"), KS.status("b2")}
    assert boat1.keys() == {KS.status("b1"), KS.sensors("b1")}
    assert everything.keys() == set(keys) - {"other/x"}


def test_two_subscribers_on_one_key_both_receive_and_a_closed_one_stops(harness: Harness) -> None:
    KS = harness.keys
    a, b = harness.bus(), harness.bus()
    first, second = Inbox(), Inbox()
    h1 = b.subscribe(KS.command("b1"), first)
    b.subscribe(KS.command("b1"), second)
    probe(a, KS.command("b1"), first)
    probe(a, KS.command("b1"), second)
    h1.close()
    h1.close()  # idempotent
    n_before = len(first.payloads())
    for _ in range(20):
        a.publish(KS.command("b1"), b"after")
    wait_for(lambda: second.payloads().count(b"after") == 20, what="second subscriber")
    assert len(first.payloads()) == n_before


def test_a_raising_callback_does_not_kill_the_bus(harness: Harness) -> None:
    KS = harness.keys
    a, b = harness.bus(), harness.bus()
    good = Inbox()
    calls: list[bytes] = []

    def bad(sample: Sample) -> None:
        calls.append(sample.payload)
        raise RuntimeError("callback bug")

    b.subscribe(KS.safety("b1"), bad)
    b.subscribe(KS.safety("b1"), good)
    probe(a, KS.safety("b1"), good)
    for i in range(10):
        a.publish(KS.safety("b1"), str(i).encode())
    wait_for(lambda: len([p for p in good.payloads() if p != b"probe"]) == 10, what="good subscriber")
    wait_for(lambda: len([p for p in calls if p != b"probe"]) == 10, what="raising callback called every time")
    a.publish(KS.safety("b1"), b"still alive")
    wait_for(lambda: b"still alive" in good.payloads(), what="bus after errors")


def test_callbacks_may_publish_and_close_their_own_handle(harness: Harness) -> None:
    KS = harness.keys
    a, b = harness.bus(), harness.bus()
    replies = Inbox()
    a.subscribe(KS.status("echo"), replies)
    once: list[Sample] = []
    handles: list[object] = []

    def echo_once(sample: Sample) -> None:
        b.publish(KS.status("echo"), sample.payload)  # re-entrant publish from a callback
        once.append(sample)
        handles[0].close()  # type: ignore[attr-defined]  # closing its own handle inside its callback

    handles.append(b.subscribe(KS.command("echo"), echo_once))
    publish_until(a, KS.command("echo"), b"ping", replies.payloads, what="echo reply")
    n = len(once)
    for _ in range(5):
        a.publish(KS.command("echo"), b"again")
    probe_inbox = Inbox()
    b.subscribe(KS.command("echo"), probe_inbox)
    probe(a, KS.command("echo"), probe_inbox)
    assert len(once) == n


def test_closing_the_bus_from_its_own_callback_is_refused(harness: Harness) -> None:
    KS = harness.keys
    a, b = harness.bus(), harness.bus()
    outcome: list[BaseException | None] = []

    def close_me(sample: Sample) -> None:
        try:
            b.close()
            outcome.append(None)
        except BusError as exc:
            outcome.append(exc)

    b.subscribe(KS.mission("b1"), close_me)
    publish_until(a, KS.mission("b1"), b"x", lambda: outcome, what="callback")
    assert isinstance(outcome[0], BusError)
    assert not b.closed


# -- queries --------------------------------------------------------------------------------------------------
def test_get_collects_replies_from_every_matching_queryable(harness: Harness) -> None:
    KS = harness.keys
    a, b, c = harness.bus(), harness.bus(), harness.bus()
    seen: list[tuple[str, str, bytes | None]] = []

    def status_of(boats: list[str]) -> Callable[[Query], None]:
        def handler(query: Query) -> None:
            seen.append((query.key_expr, query.parameters, query.payload))
            for boat in boats:
                key = KS.status(boat)
                if intersects(key, query.key_expr):
                    query.reply(key, f'{{"boat":"{boat}"}}'.encode())

        return handler

    b.declare_queryable(KS.all_boats("status"), status_of(["b1", "b2"]))
    c.declare_queryable(KS.status("b3"), status_of(["b3"]))

    def three_replies() -> list[Reply]:
        replies = a.get(KS.all_boats("status"), timeout_s=2.0)
        return replies if len(replies) == 3 else []

    replies = wait_for(three_replies, what="3 replies")
    assert sorted((r.key, r.payload, r.ok) for r in replies) == [
        (KS.status(f"b{i}"), f'{{"boat":"b{i}"}}'.encode(), True) for i in (1, 2, 3)
    ]
    one = a.get(KS.status("b2") + "?latest=1", timeout_s=2.0, payload=b"q")
    assert [r.key for r in one] == [KS.status("b2")]
    assert (KS.status("b2"), "latest=1", b"q") in seen


def test_get_without_queryable_returns_nothing(harness: Harness) -> None:
    KS = harness.keys
    a = harness.bus()
    assert a.get(KS.status("nobody"), timeout_s=0.3) == []


def test_reply_outside_the_query_is_refused_and_error_replies_arrive(harness: Harness) -> None:
    KS = harness.keys
    a, b = harness.bus(), harness.bus()
    refused: list[BaseException] = []

    def handler(query: Query) -> None:
        try:
            query.reply(KS.status("other"), b"wrong key")
        except BusError as exc:
            refused.append(exc)
        query.reply_err(b"no mission loaded")

    b.declare_queryable(KS.mission("b1"), handler)
    replies = wait_for(lambda: a.get(KS.mission("b1"), timeout_s=2.0), what="error reply")
    assert [(r.ok, r.payload) for r in replies] == [(False, b"no mission loaded")]
    assert refused
    assert isinstance(refused[0], BusError)


def test_a_raising_queryable_still_lets_the_query_finish(harness: Harness) -> None:
    KS = harness.keys
    a, b = harness.bus(), harness.bus()

    def broken(query: Query) -> None:
        raise RuntimeError("handler bug")

    b.declare_queryable(KS.mission("b9"), broken)
    b.declare_queryable(KS.all_boats("mission"), lambda q: q.reply(KS.mission("b9"), b"ok"))
    replies = wait_for(lambda: a.get(KS.mission("b9"), timeout_s=2.0), what="reply")
    assert [r.payload for r in replies] == [b"ok"]


def test_replies_after_the_timeout_are_not_returned(harness: Harness) -> None:
    KS = harness.keys
    a, b = harness.bus(), harness.bus()
    release = threading.Event()

    def slow(query: Query) -> None:
        release.wait(1.0)  # longer than the querier's timeout
        query.reply(KS.status("slow"), b"late")

    b.declare_queryable(KS.status("slow"), slow)
    b.declare_queryable(KS.all_boats("status"), lambda q: q.reply(KS.status("slow"), b"fast"))
    wait_for(lambda: any(r.payload == b"fast" for r in a.get(KS.status("slow"), timeout_s=1.5)), what="both queryables")
    start = time.monotonic()
    replies = a.get(KS.status("slow"), timeout_s=0.3)
    assert [(r.payload, r.ok) for r in replies] == [(b"fast", True)]  # no "late", no timeout marker
    assert time.monotonic() - start < 1.5


def test_concurrent_publishers_lose_nothing_at_low_rate(harness: Harness) -> None:
    KS = harness.keys
    a, b = harness.bus(), harness.bus()
    inbox = Inbox()
    b.subscribe(KS.all_boats("sensors"), inbox)
    for i in range(4):
        probe(a, KS.sensors(f"t{i}"), inbox)

    def publish(i: int) -> None:
        for j in range(100):
            a.publish(KS.sensors(f"t{i}"), f"{i}:{j}".encode())

    threads = [threading.Thread(target=publish, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wait_for(lambda: len([p for p in inbox.payloads() if p != b"probe"]) == 400, what="400 samples")
    for i in range(4):  # per key, order is kept
        assert [p for p in inbox.payloads(KS.sensors(f"t{i}")) if p != b"probe"] == [
            f"{i}:{j}".encode() for j in range(100)
        ]


# -- liveliness ---------------------------------------------------------------------------------------------
class Events:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.items: list[LivelinessEvent] = []

    def __call__(self, event: LivelinessEvent) -> None:
        with self._lock:
            self.items.append(event)

    def has(self, key: str, alive: bool) -> bool:
        with self._lock:
            return LivelinessEvent(key=key, alive=alive) in self.items


def test_liveliness_history_alive_and_dead(harness: Harness) -> None:
    KS = harness.keys
    a, b = harness.bus(), harness.bus()
    early = a.declare_token(KS.alive("boat", "early"))
    events = Events()
    b.subscribe_liveliness(KS.all_alive(), events, history=True)
    wait_for(lambda: events.has(KS.alive("boat", "early"), True), what="history of an existing token")
    late = a.declare_token(KS.alive("sim", "late"))
    wait_for(lambda: events.has(KS.alive("sim", "late"), True), what="a new token")
    # A liveliness query collects replies for up to 1 s: under a loaded CI machine one attempt can miss one.
    both = [KS.alive("boat", "early"), KS.alive("sim", "late")]
    wait_for(lambda: b.alive_tokens(KS.all_alive()) == both, what="both tokens by query")
    wait_for(lambda: b.alive_tokens(KS.all_alive("sim")) == [KS.alive("sim", "late")], what="the sim token by query")
    late.close()
    late.close()
    wait_for(lambda: events.has(KS.alive("sim", "late"), False), what="an undeclared token")
    a.close()
    wait_for(lambda: events.has(KS.alive("boat", "early"), False), what="the token of a closed bus")
    assert early is not None
    wait_for(lambda: b.alive_tokens(KS.all_alive()) == [], what="no token left")


def test_liveliness_without_history_sees_only_changes(harness: Harness) -> None:
    KS = harness.keys
    a, b = harness.bus(), harness.bus()
    a.declare_token(KS.alive("boat", "old"))
    wait_for(lambda: b.alive_tokens(KS.all_alive()), what="token visible")
    events = Events()
    b.subscribe_liveliness(KS.all_alive(), events, history=False)
    probe_liveliness(a, KS, events)
    a.declare_token(KS.alive("boat", "new"))
    wait_for(lambda: events.has(KS.alive("boat", "new"), True), what="new token")
    assert not events.has(KS.alive("boat", "old"), True)


def probe_liveliness(owner: Bus, keys: KeySpace, events: Events, timeout_s: float = 10.0) -> None:
    """Declare probe tokens until ``events`` sees one: the liveliness subscription is in place everywhere."""
    ids = itertools.count()

    def seen() -> bool:
        key = keys.alive("probe", f"p{next(ids)}")
        token = owner.declare_token(key)
        try:
            return bool(poll(lambda: events.has(key, True), 0.3, interval_s=0.01))
        finally:
            token.close()

    wait_for(seen, timeout_s, "liveliness subscription")


def test_a_crashed_owner_is_reported_dead(harness: Harness) -> None:
    KS = harness.keys
    b = harness.bus()
    events = Events()
    b.subscribe_liveliness(KS.all_alive("boat"), events)
    owner = harness.token_owner(KS.alive("boat", "doomed"))
    wait_for(lambda: events.has(KS.alive("boat", "doomed"), True), what="owner alive")
    owner.crash()
    wait_for(lambda: events.has(KS.alive("boat", "doomed"), False), timeout_s=10.0, what="owner dead")


# -- lifecycle and validation -------------------------------------------------------------------------------
def test_close_is_idempotent_and_everything_after_it_raises(harness: Harness) -> None:
    KS = harness.keys
    bus = harness.bus()
    handle = bus.subscribe(KS.status("b1"), lambda s: None)
    with bus:
        assert not _is_closed(bus)
    assert _is_closed(bus)
    bus.close()
    handle.close()
    for call in (
        lambda: bus.publish(KS.status("b1"), b"x"),
        lambda: bus.subscribe(KS.status("b1"), lambda s: None),
        lambda: bus.declare_queryable(KS.status("b1"), lambda q: None),
        lambda: bus.get(KS.status("b1"), timeout_s=0.1),
        lambda: bus.declare_token(KS.alive("boat", "b1")),
        lambda: bus.subscribe_liveliness(KS.all_alive(), lambda e: None),
        lambda: bus.alive_tokens(KS.all_alive(), timeout_s=0.1),
    ):
        with pytest.raises(BusError):
            call()


def _is_closed(bus: Bus) -> bool:
    return bus.closed


@pytest.mark.parametrize("bad", ["", "a//b", "/a", "a/", "a?b", "a#b", "a/**/**", "a/b*"])
def test_invalid_key_expressions_raise_bus_error(harness: Harness, bad: str) -> None:
    bus = harness.bus()
    with pytest.raises(BusError):
        bus.subscribe(bad, lambda s: None)
    with pytest.raises(BusError):
        bus.publish(bad, b"x")


@pytest.mark.parametrize("wild", ["a/*", "a/**", "a/b$*"])
def test_publish_and_tokens_need_concrete_keys(harness: Harness, wild: str) -> None:
    bus = harness.bus()
    with pytest.raises(BusError):
        bus.publish(wild, b"x")
    with pytest.raises(BusError):
        bus.declare_token(wild)
    bus.subscribe(wild, lambda s: None)  # fine as a selector


# -- the fake's matcher against zenoh.KeyExpr (independent oracle) -----------------------------------------
CHUNKS = ["a", "b", "ab", "*", "**", "@v1", "@v2", "a$*", "$*b", "a$*b", "x"]

_exprs = st.lists(st.sampled_from(CHUNKS), min_size=1, max_size=5).map("/".join)


def _zenoh_valid(expr: str) -> bool:
    try:
        zenoh.KeyExpr(expr)
    except zenoh.ZError:
        return False
    return True


def _fake_valid(expr: str) -> bool:
    try:
        check_key_expr(expr)
    except BusError:
        return False
    return True


@settings(max_examples=500, deadline=None)
@given(_exprs, _exprs)
def test_fake_matcher_agrees_with_zenoh(a: str, b: str) -> None:
    assert _fake_valid(a) == _zenoh_valid(a), a
    if not (_zenoh_valid(a) and _zenoh_valid(b)):
        return
    assert intersects(a, b) == zenoh.KeyExpr(a).intersects(b), (a, b)
    assert intersects(a, b) == intersects(b, a)


@pytest.mark.parametrize(
    ("a", "b", "expected"),
    [
        ("a/**", "a", True),
        ("a/**/b", "a/b", True),
        ("a/**/b", "a/x/y/b", True),
        ("**", "@v1", False),
        ("a/*/c", "a/@v1/c", False),
        ("a/@v1/**", "a/@v1", True),
        ("a$*", "ab", True),
        ("a$*", "$*b", True),
        ("a$*b", "ab$*", True),
        ("a$*", "b$*", False),
        ("*/**", "a", True),
        ("*/**", "a/b/c", True),
        ("a/*", "a", False),
        ("sailfleet/@v1/boat/*/status", "sailfleet/@v1/boat/b1/status", True),
    ],
)
def test_fake_matcher_pinned_cases(a: str, b: str, expected: bool) -> None:
    assert zenoh.KeyExpr(a).intersects(b) is expected  # the oracle agrees with the table
    assert intersects(a, b) is expected


_FORGETFUL_SCRIPT = """
import sys
from services.bus.zenoh_bus import ZenohBus, zenoh_config
bus = ZenohBus.open(zenoh_config(connect=[sys.argv[1]]), wait_s=10)
bus.subscribe("forgetful/x", lambda s: None)
bus.subscribe_liveliness("forgetful/**", lambda e: None)
bus.declare_token("forgetful/alive")
print("ready", flush=True)
# falls off the end without bus.close(): the atexit hook must close the session
"""


def test_a_process_that_forgets_to_close_still_exits(shared_router: RouterProcess) -> None:
    proc = subprocess.run(
        [sys.executable, "-c", _FORGETFUL_SCRIPT, shared_router.endpoint],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
        check=False,
    )
    assert proc.stdout.strip() == "ready", proc.stderr
    assert proc.returncode == 0, proc.stderr


# -- typed subscriptions (Bus.subscribe_model, implemented once in base.Bus) --------------------------------
def _put_delete(bus: Bus, key: str) -> None:
    """A delete on ``key``, as another program's Zenoh session may put one (services never do)."""
    if isinstance(bus, ZenohBus):
        bus.session.delete(key)
    else:
        assert isinstance(bus, FakeBus)
        bus.delete(key)


def _command(t: float) -> ActuatorCommand:
    return ActuatorCommand(boat_id="b1", t=t, rudder_rad=0.1, sail_max_rad=0.3, mode="follow")


def test_a_typed_subscription_hands_models_and_counts_what_it_refuses(harness: Harness) -> None:
    key = harness.keys.command("b1")
    sub, pub = harness.bus(), harness.bus()
    counters = runtime.Counters(log_interval_s=0.0)
    got: list[tuple[ActuatorCommand, str]] = []
    lock = threading.Lock()

    def on_command(command: ActuatorCommand, sample: Sample) -> None:
        with lock:
            got.append((command, sample.key))
        if command.t == 2.0:
            raise RuntimeError("injected")

    sub.subscribe_model(harness.keys.all_boats("command"), ActuatorCommand, on_command, counters=counters)
    publish_until(pub, key, encode(_command(1.0)), lambda: got, what="the first command")
    pub.publish(key, b'{"boat_id": "b1"}')  # fields missing
    _put_delete(pub, key)
    pub.publish(key, encode(_command(2.0)))  # the handler raises on this one
    pub.publish(key, encode(_command(3.0)))
    wait_for(lambda: any(c.t == 3.0 for c, _ in got), what="the last command")
    wait_for(lambda: counters.get("bad ActuatorCommand") == 2, what="two refusals counted")
    with lock:
        assert all(isinstance(c, ActuatorCommand) and k == key for c, k in got)
        assert {c.t for c, _ in got} == {1.0, 2.0, 3.0}
    assert counters.get("internal error in the ActuatorCommand handler") == 1
    assert set(counters.snapshot()) == {"bad ActuatorCommand", "internal error in the ActuatorCommand handler"}
