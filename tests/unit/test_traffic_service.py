"""The traffic service on the in-memory bus: time base, period timer, publication, shards, inputs, bad input."""

from __future__ import annotations

import logging
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

import pytest

from common.errors import ServiceError
from common.keys import KeySpace
from common.messages import ContactSnapshot, Mission, SafetyVerdict, SensorFrame, decode, encode
from common.traffic import CycleResult, EngineParams, TrafficEngine, shard_of
from common.traffic.timebase import ObservedClock
from services import runtime
from services.bus import Query, Sample
from services.bus.fake import FakeBus, FakeNetwork
from services.traffic import service as traffic_service
from services.traffic.inputs import AisCatcherUdpInput, AisQueue, TcpAisInput, UdpAisInput, parse_host_port
from services.traffic.service import TrafficService, build_parser
from tests.unit.test_traffic_engine import ais, mission, status

KEYS = KeySpace("test")


class Wall:
    """A hand-driven monotonic clock."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


class Fleet:
    """Boats' side of the fake bus: statuses, missions (queryable), sensors; records verdicts."""

    def __init__(self, net: FakeNetwork, boat_ids: list[str]) -> None:
        self.bus = net.connect()
        self.missions = {b: mission(b, ((0.0, 1000.0 * n), (6000.0, 1000.0 * n))) for n, b in enumerate(boat_ids)}
        self.verdicts: dict[str, list[SafetyVerdict]] = {b: [] for b in boat_ids}
        self.advice: list[SafetyVerdict] = []
        self.snapshots: list[ContactSnapshot] = []
        self.bus.declare_queryable(KEYS.all_boats("mission"), self._answer)
        self.bus.subscribe(KEYS.all_boats("safety"), self._on_safety)
        self.bus.subscribe(
            f"{KEYS.root}/traffic/advice/*/*", lambda s: self.advice.append(decode(SafetyVerdict, s.payload))
        )
        self.bus.subscribe(KEYS.contacts(), lambda s: self.snapshots.append(decode(ContactSnapshot, s.payload)))

    def _answer(self, query: Query) -> None:
        for boat_id, m in self.missions.items():
            query.reply(KEYS.mission(boat_id), encode(m))

    def _on_safety(self, sample: Sample) -> None:
        v = decode(SafetyVerdict, sample.payload)
        self.verdicts[v.boat_id].append(v)

    def report(self, t: float) -> None:
        for n, boat_id in enumerate(self.verdicts):
            st = status(t, 4.0 * t % 5000.0, 1000.0 * n, boat_id=boat_id)
            self.bus.publish(KEYS.status(boat_id), encode(st))


def make_service(net: FakeNetwork, wall: Wall, **params: object) -> TrafficService:
    shard = params.pop("shard", (0, 1))
    service_id = params.pop("service_id", f"s{shard[0]}")  # type: ignore[index]
    warmup_s = params.pop("warmup_s", 0.0)
    svc = TrafficService(
        net.connect(),
        KEYS,
        TrafficEngine(EngineParams(shard=shard, **params)),  # type: ignore[arg-type]
        runtime.Counters(),
        service_id=str(service_id),
        wall=wall,
        warmup_s=float(warmup_s),  # type: ignore[arg-type]
    )
    svc.start()
    return svc


@pytest.fixture
def net() -> FakeNetwork:
    return FakeNetwork()


def test_clock_follows_observations_and_stops_with_them() -> None:
    clock = ObservedClock(extrapolate_s=2.0)
    assert clock.now(0.0) is None
    for k in range(6):
        clock.observe(20.0 * k, float(k))  # a 20x simulation: 20 s per wall second
    assert clock.rate == pytest.approx(20.0)
    assert clock.now(5.5) == pytest.approx(110.0)
    assert clock.now(100.0) == pytest.approx(140.0)  # extrapolation capped at 2 wall seconds
    assert not clock.observe(50.0, 6.0)  # older than the newest: no move


def test_a_cycle_every_period_on_the_time_base(net: FakeNetwork) -> None:
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    svc = make_service(net, wall)
    times = []
    for k in range(31):  # statuses every 10 s of simulation time, 20x (0.5 wall s apart)
        fleet.report(10.0 * k)
        wall.now += 0.5
        if svc.step() is not None:
            assert svc.last is not None
            times.append(svc.last.stats.t_s)
    assert times == pytest.approx([0.0, 60.0, 120.0, 180.0, 240.0, 300.0], abs=10.0)
    vs = fleet.verdicts["b1"]
    assert len(vs) == len(times)
    assert all(v.valid_until == pytest.approx(v.t + 150.0) for v in vs)
    assert len(fleet.snapshots) == len(times)


def test_a_cycle_under_way_is_abandoned_when_the_service_stops(
    net: FakeNetwork, caplog: pytest.LogCaptureFixture
) -> None:
    stop = threading.Event()

    class StoppedDuringCycle(TrafficEngine):
        def cycle(self, t_s: float, *, cancelled: Callable[[], bool] = lambda: False) -> CycleResult:
            stop.set()  # SIGINT arrives while the cycle runs
            return super().cycle(t_s, cancelled=cancelled)

    fleet = Fleet(net, ["b1"])
    svc = TrafficService(
        net.connect(), KEYS, StoppedDuringCycle(EngineParams()), runtime.Counters(), service_id="s0",
        wall=Wall(), warmup_s=0.0,
    )  # fmt: skip
    svc.start()
    fleet.report(100.0)
    with caplog.at_level(logging.INFO, logger="services.traffic"):
        svc.run(stop)  # returns: the cycle gave up at once
    assert "cycle at t=100.0 abandoned" in caplog.text
    assert svc.cycles == 0
    assert fleet.verdicts["b1"] == []
    assert svc.counters.snapshot() == {}  # not a failed cycle


def test_the_first_cycle_waits_for_the_contacts(net: FakeNetwork) -> None:
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    svc = make_service(net, wall, warmup_s=15.0)
    fired = []
    for k in range(5):
        fleet.report(100.0 + 5.0 * k)
        wall.now += 0.25
        if svc.step() is not None:
            fired.append(100.0 + 5.0 * k)
    assert fired == [115.0]


def test_ais_on_zenoh_is_used_and_named_as_threat(net: FakeNetwork) -> None:
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    svc = make_service(net, wall)
    fleet.report(100.0)
    fleet.bus.publish(
        KEYS.ais_nmea("rx1"), ais(228000002, 1200.0, -1500.0, 0.0, 5.0, 100.0).encode(), encoding="text/plain"
    )
    svc.step()
    (v,) = fleet.verdicts["b1"]
    assert v.action == "anchor"
    assert v.threats == (228000002,)
    (snap,) = fleet.snapshots
    assert [c.mmsi for c in snap.contacts] == [228000002]


def test_advisory_mode_leaves_the_safety_keys_alone(net: FakeNetwork) -> None:
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    svc = make_service(net, wall)
    svc.advisory = True
    fleet.report(100.0)
    svc.step()
    assert fleet.verdicts["b1"] == []
    assert [v.boat_id for v in fleet.advice] == ["b1"]
    assert KEYS.advice("s0", "b1") == "test/@v1/traffic/advice/s0/b1"


def test_two_shards_serve_every_boat_exactly_once(net: FakeNetwork) -> None:
    wall = Wall()
    boats = [f"boat{i}" for i in range(8)]
    fleet = Fleet(net, boats)
    shards = [make_service(net, wall, shard=(i, 2)) for i in range(2)]
    fleet.report(100.0)
    for svc in shards:
        svc.step()
    for boat_id in boats:
        (v,) = fleet.verdicts[boat_id]
        assert v.boat_id == boat_id
    served = [{v.boat_id for v in s.last.verdicts} if s.last else set() for s in shards]
    assert served[0].isdisjoint(served[1])
    assert served[0] | served[1] == set(boats)
    assert served[0] == {b for b in boats if shard_of(b, 2) == 0}


def test_a_stopped_replica_is_noticed(net: FakeNetwork, caplog: pytest.LogCaptureFixture) -> None:
    wall = Wall()
    a = make_service(net, wall, shard=(0, 2))
    other = net.connect()
    token = runtime.declare_alive(other, KEYS, "traffic", "s1")
    assert a.replicas == {"s1"}
    with caplog.at_level("WARNING"):
        token.close()
    assert a.replicas == set()
    assert "s1 stopped" in caplog.text


def test_bad_statuses_are_rejected_and_counted(net: FakeNetwork) -> None:
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    svc = make_service(net, wall)
    fleet.report(100.0)
    fleet.bus.publish(KEYS.status("b1"), b'{"boat_id": "b1", "lat_deg": 91}')
    fleet.bus.publish(KEYS.status("b1"), b"\xff\x00 not json")
    jump = status(101.0, 40_000.0, 0.0)  # 40 km in a second
    fleet.bus.publish(KEYS.status("b1"), encode(jump))
    wrong_key = status(102.0, boat_id="b1")
    fleet.bus.publish(KEYS.status("b2"), encode(wrong_key))
    svc.step()
    assert svc.counters.get("bad BoatStatus") == 2
    assert svc.counters.get("implausible BoatStatus") == 2
    assert svc.engine.boats["b1"].status.t == 100.0
    assert len(fleet.verdicts["b1"]) == 1


def test_missions_come_from_the_boats_queryable(net: FakeNetwork) -> None:
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    svc = make_service(net, wall)
    fleet.report(100.0)
    svc.step()
    assert isinstance(svc.engine.boats["b1"].mission, Mission)
    # A mission put on the key replaces it.
    new = mission("b1", ((0.0, 0.0), (0.0, 3000.0)))
    fleet.bus.publish(KEYS.mission("b1"), encode(new))
    svc.drain()
    assert svc.engine.boats["b1"].mission == new


def test_ais_before_any_status_is_dropped_and_counted(net: FakeNetwork) -> None:
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    svc = make_service(net, wall)
    fleet.bus.publish(KEYS.ais_nmea("rx1"), ais(228000002, 0.0, 0.0, 0.0, 5.0, 100.0).encode(), encoding="text/plain")
    assert svc.step() is None
    assert svc.counters.get("AIS before the time base") == 1


# ------------------------------------------------------------------------------------------ inputs


def _wait(condition: object, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():  # type: ignore[operator]
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)


def test_udp_input_queues_datagrams() -> None:
    queue = AisQueue()
    udp = UdpAisInput(queue, "127.0.0.1", 0).start()
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(b"!AIVDM,1,1,,A,x,0*00\r\n", ("127.0.0.1", udp.port))
            _wait(lambda: len(queue) == 1)
    finally:
        udp.close()
    (chunk,) = queue.drain()
    assert chunk.source == f"udp:{udp.port}"
    assert chunk.data.startswith(b"!AIVDM")


@pytest.mark.parametrize(
    ("make", "option"),
    [
        (lambda port: UdpAisInput(AisQueue(), "127.0.0.1", port), "--udp-port"),
        (lambda port: AisCatcherUdpInput(AisQueue(), "127.0.0.1", port), "--aiscatcher-udp-port"),
    ],
)
def test_udp_inputs_refuse_a_taken_port_naming_the_option(make: Callable[[int], object], option: str) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))  # no SO_REUSEADDR: nobody else may bind it
        with pytest.raises(ServiceError, match=f"^{option}: cannot bind UDP 127.0.0.1:"):
            make(taken.getsockname()[1])


def test_udp_inputs_stop_promptly_and_count_datagrams() -> None:
    queue = AisQueue()
    udp = UdpAisInput(queue, "127.0.0.1", 0).start()
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for _ in range(3):
                s.sendto(b"!AIVDM,1,1,,A,x,0*00\r\n", ("127.0.0.1", udp.port))
            _wait(lambda: udp.datagrams == 3)
    finally:
        started = time.monotonic()
        udp.close()
    assert time.monotonic() - started < 1.5  # the receive timeout, not the 2 s join limit
    assert len(queue) == 3


def test_tcp_input_reads_lines_and_reconnects() -> None:
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.bind(("127.0.0.1", 0))
    server.listen(2)
    port = server.getsockname()[1]
    queue = AisQueue()
    feed = TcpAisInput(queue, "127.0.0.1", port, retry_s=0.05).start()
    try:
        for n in range(2):  # the feed closes after each line: the client reconnects
            conn, _ = server.accept()
            with conn:
                conn.sendall(b"!AIVDM,part")
                conn.sendall(f"ial,{n}\r\n!AIVDM,incomplete".encode())
            _wait(lambda n=n: queue.received == n + 1)
    finally:
        feed.close()
        server.close()
    chunks = queue.drain()
    assert [c.data for c in chunks] == [b"!AIVDM,partial,0\r", b"!AIVDM,partial,1\r"]
    assert feed.connects >= 2


def _frame(boat_id: str, t: float, wind_from_deg: float = 270.0) -> bytes:
    st = status(t, boat_id=boat_id)
    return encode(
        SensorFrame(
            boat_id=boat_id, t=t, lat_deg=st.lat_deg, lon_deg=st.lon_deg, heading_deg=90.0,
            wind_from_deg=wind_from_deg, wind_speed_mps=6.0, sog_mps=4.0, cog_deg=90.0,
        )
    )  # fmt: skip


def _verdict(boat_id: str, t: float) -> bytes:
    return encode(
        SafetyVerdict(
            boat_id=boat_id, t=t, horizon_s=600.0, proven_safe=True, action="normal", anchor_until=None,
            evade_course_deg=None, threats=(), valid_until=t + 150.0,
        )
    )  # fmt: skip


def test_boats_found_by_status_or_token_are_read_on_keys_of_their_own(
    net: FakeNetwork, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Sensors and other replicas' verdicts are subscribed per boat, once the boat is found: by its first
    status (b1) or its liveliness token (b2, before any status). A status reaches the engine once."""
    wall = Wall()
    boats = net.connect()
    boats.declare_token(KEYS.alive("boat", "b2"))
    subscribed: list[str] = []
    subscribe = FakeBus.subscribe

    def recording(self: FakeBus, key_expr: str, callback: Any, *, inline: bool = False, recover: bool = False) -> Any:
        subscribed.append(key_expr)
        return subscribe(self, key_expr, callback, inline=inline, recover=recover)

    monkeypatch.setattr(FakeBus, "subscribe", recording)
    svc = make_service(net, wall, warmup_s=1000.0)
    boats.publish(KEYS.sensors("b1"), _frame("b1", 99.0))  # b1 is not known yet: not read
    boats.publish(KEYS.status("b1"), encode(status(100.0, boat_id="b1")))
    svc.step()  # b1 found; b2 was found by its token
    for b in ("b1", "b2"):
        boats.publish(KEYS.status(b), encode(status(101.0, boat_id=b)))
        boats.publish(KEYS.sensors(b), _frame(b, 101.0))
        boats.publish(KEYS.safety(b), _verdict(b, 101.0))
    svc.step()
    for b in ("b1", "b2"):
        fleet_boat = svc.engine.boats[b]
        assert fleet_boat.status.t == 101.0
        assert fleet_boat.verdict is not None
        assert fleet_boat.verdict.t == 101.0
    svc.take_winds()
    assert svc.engine.boats["b1"].wind_t_s == 101.0
    assert svc.engine.boats["b2"].wind_t_s == 101.0
    assert svc.counters.snapshot() == {}  # no status seen twice as "older", nothing bad
    # No wildcard on the high-rate keys (Zenoh matches every sample of a wildcard against all declarations).
    wild = [k for k in subscribed if "*" in k]
    assert wild == [KEYS.all_boats("status"), KEYS.all_boats("mission"), KEYS.all_ais()]
    assert {KEYS.sensors("b1"), KEYS.safety("b1"), KEYS.status("b2"), KEYS.sensors("b2")} <= set(subscribed)


def test_verdict_publishers_only_for_boats_with_a_verdict_and_bounded(
    net: FakeNetwork, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A history publisher (never undeclared) only for a boat this replica gave a verdict, at most
    MAX_VERDICT_PUBLISHERS of them: boats of another shard and made-up ids take none, and beyond the bound the
    verdicts still go out, without history, counted."""
    declared: list[tuple[str, int]] = []
    declare = FakeBus.declare_publishers

    def recording(self: FakeBus, keys: Any, *, encoding: str = "application/json", history: int = 0) -> None:
        keys = list(keys)
        declared.extend((k, history) for k in keys)
        declare(self, keys, encoding=encoding, history=history)

    monkeypatch.setattr(FakeBus, "declare_publishers", recording)
    monkeypatch.setattr(traffic_service, "MAX_VERDICT_PUBLISHERS", 2)
    wall = Wall()
    boats = [f"boat{i}" for i in range(8)]
    mine = [b for b in boats if shard_of(b, 2) == 0]
    assert len(mine) > 2
    fleet = Fleet(net, boats)
    for n in range(50):  # ids heard of by their tokens only: no status, no verdict
        fleet.bus.declare_token(KEYS.alive("boat", f"ghost{n}"))
    svc = make_service(net, wall, shard=(0, 2))
    for cycle in range(2):
        fleet.report(100.0 + 60.0 * cycle)
        wall.now += 60.0
        assert svc.step() is not None
    with_history = [k for k, h in declared if h == traffic_service.VERDICT_HISTORY]
    assert len(with_history) == 2  # declared once, kept for the second cycle
    assert set(with_history) <= {KEYS.safety(b) for b in mine}
    for b in boats:
        assert len(fleet.verdicts[b]) == (2 if b in mine else 0)  # every boat of the shard still told
    assert svc.counters.get("verdict without history") == 2 * (len(mine) - 2)


def test_queue_drops_the_oldest_when_full() -> None:
    queue = AisQueue(maxlen=3)
    for n in range(5):
        queue.put("x", bytes([n]))
    assert [c.data for c in queue.drain()] == [b"\x02", b"\x03", b"\x04"]
    assert queue.dropped == 2


def test_command_line() -> None:
    args = build_parser().parse_args(["--period-s", "30", "--shard", "1/3", "--udp-port", "0", "--slices", "8"])
    assert (args.period_s, args.shard, args.udp_port, args.slices) == (30.0, (1, 3), 0, 8)
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--shard", "3/3"])
    assert parse_host_port("--tcp", "[::1]:5000") == ("::1", 5000)


def test_main_exits_1_when_no_router_answers_in_time() -> None:
    from services.traffic import main

    assert main(["--connect", "tcp/127.0.0.1:1", "--connect-wait-s", "0.2", "--log-level", "ERROR"]) == 1


def test_boats_without_wind_are_counted_and_the_status_wind_is_used(net: FakeNetwork) -> None:
    # docs/traffic.md §3.10: no SensorFrame and no wind in the status -> boxed by the rated wind, counted.
    wall = Wall()
    fleet = Fleet(net, ["b1", "b2"])
    svc = make_service(net, wall)
    for k in range(3):
        t = 10.0 * k
        fleet.bus.publish(KEYS.status("b1"), encode(status(t, 4.0 * t, 0.0, boat_id="b1")))
        with_wind = status(t, 4.0 * t, 1000.0, boat_id="b2", wind_from_deg=0.0, wind_speed_mps=5.0)
        fleet.bus.publish(KEYS.status("b2"), encode(with_wind))
        wall.now += 0.5
        svc.step()
    assert svc.last is not None
    assert svc.last.stats.without_wind == ("b1",)
    assert svc.counters.get("boat without wind") >= 1
    assert svc.engine.boats["b2"].wind_speed_mps == pytest.approx(5.0)


def test_liveliness_tokens_not_ending_in_an_id_are_counted_and_never_logged_as_names(net: FakeNetwork) -> None:
    wall = Wall()
    other = net.connect()
    svc = make_service(net, wall)
    other.declare_token(f"{KEYS.root}/alive/boat/b 1")  # a space: Zenoh allows it, our ids do not
    other.declare_token(f"{KEYS.root}/alive/traffic/r\u202eplica")  # a right-to-left override
    svc.step()
    assert svc.counters.get("bad liveliness token") == 2
    assert not svc.replicas
    assert "b 1" not in svc.engine.boats


def test_encounter_events_from_the_statuses_and_the_ais_contacts(net: FakeNetwork) -> None:
    """b1 sails East at 4 m/s along y = 0 and b2 West at 4 m/s along y = 200 m: they pass abeam, 200 m apart,
    at t = 625 s; the cycles (every 60 s) see them 480 m apart, and the segment between two cycles finds the
    CPA. A ship heard on AIS heading North through (3000, -5000) never comes within 1 km: no event."""
    from common.encounters import EncounterParams
    from common.messages import EncounterEvent

    wall = Wall()
    fleet = Fleet(net, ["b1", "b2"])
    events: list[EncounterEvent] = []
    fleet.bus.subscribe(KEYS.all_encounters(), lambda s: events.append(decode(EncounterEvent, s.payload)))
    svc = TrafficService(
        net.connect(), KEYS, TrafficEngine(EngineParams()), runtime.Counters(), service_id="s0", wall=wall,
        warmup_s=0.0, encounters=EncounterParams(),
    )  # fmt: skip
    svc.start()
    for k in range(131):
        t = 10.0 * k
        b1 = status(t, 4.0 * t, 0.0, boat_id="b1", heading_deg=90.0, cog_deg=90.0)
        b2 = status(t, 5000.0 - 4.0 * t, 200.0, boat_id="b2", heading_deg=270.0, cog_deg=270.0)
        fleet.bus.publish(KEYS.status("b1"), encode(b1))
        fleet.bus.publish(KEYS.status("b2"), encode(b2))
        if k % 6 == 0:
            ship = ais(228000002, 3000.0, -5000.0 + 3.0 * t, 0.0, 3.0, t)
            fleet.bus.publish(KEYS.ais_nmea("rx1"), ship.encode(), encoding="text/plain")
        wall.now += 0.5
        svc.step()
    assert svc.cycles >= 20
    assert len(events) == 1, events
    (e,) = events
    assert e.source == "traffic"
    assert (e.a.id, e.b.id, e.b.kind) == ("b1", "b2", "boat")
    assert e.rank == "encounter"
    assert e.distance_m == pytest.approx(200.0, abs=2.0)
    assert e.t_cpa == pytest.approx(625.0, abs=1.0)
    assert e.a.other_passed == "alongside"
    assert e.a.bearing_deg == pytest.approx(270.0, abs=1.0)  # b2 abeam to port of b1 heading East
    assert e.relative_speed_mps == pytest.approx(8.0, abs=0.1)
    assert svc.encounters_published == 1


def test_deletes_and_bad_missions_are_counted_and_a_valid_mission_reaches_the_engine(net: FakeNetwork) -> None:
    svc = make_service(net, Wall())
    other = net.connect()
    other.publish(KEYS.status("b1"), encode(status(100.0, boat_id="b1")))
    svc.step()  # b1 found: its own status and safety subscriptions
    assert "b1" in svc.engine.needs_mission()
    other.delete(KEYS.status("b1"))
    other.delete(KEYS.safety("b1"))
    other.delete(KEYS.mission("b1"))
    other.publish(KEYS.mission("b1"), b'{"boat_id": "b1"}')
    other.publish(KEYS.mission("b1"), encode(mission("b1")))
    svc.step()
    assert svc.counters.get("bad BoatStatus") == 1
    assert svc.counters.get("bad SafetyVerdict") == 1
    assert svc.counters.get("bad Mission") == 2
    assert "b1" not in svc.engine.needs_mission()
