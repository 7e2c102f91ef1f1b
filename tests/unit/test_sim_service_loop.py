"""The simulator's service loop on the in-memory bus: publications, commands applied, bad input, stopping."""

from __future__ import annotations

import threading
from typing import Any

import pytest

from common.keys import KeySpace
from common.messages import ActuatorCommand, SensorFrame, SimTruth, decode, encode
from common.scenario import parse_scenario
from common.simcore import CoreOptions, SimCore
from services.bus.base import TEXT, Sample
from services.bus.fake import FakeNetwork
from services.runtime import Counters
from services.sim.service import SimService, UdpSink
from tests.unit.test_sim_core import SCENARIO, StubModel

KEYS = KeySpace()


def _service(duration_s: float, stop: threading.Event | None = None) -> tuple[SimService, list[StubModel], Any]:
    models: list[StubModel] = []

    def factory(*args: Any) -> StubModel:
        models.append(StubModel(*args))
        return models[0]

    counters = Counters()
    core = SimCore(parse_scenario(SCENARIO), options=CoreOptions(speed=1e9), counters=counters, model_factory=factory)
    net = FakeNetwork()
    bus = net.connect()
    service = SimService(
        core, bus, KEYS, speed=float("inf"), duration_s=duration_s, counters=counters, stop=stop or threading.Event()
    )
    bus.subscribe(KEYS.all_boats("command"), service.on_command)
    return service, models, net


def test_loop_publishes_frames_ais_truth_and_applies_commands() -> None:
    service, models, net = _service(5.0)
    frames: list[SensorFrame] = []
    ais: list[Sample] = []
    truths: list[SimTruth] = []
    boat = net.connect()

    def on_frame(sample: Sample) -> None:
        frame = decode(SensorFrame, sample.payload)
        frames.append(frame)
        if frame.boat_id == "a":  # a controller that always answers rudder 0.1
            cmd = ActuatorCommand(boat_id="a", t=frame.t, rudder_rad=0.1, sail_max_rad=0.4, mode="follow")
            boat.publish(KEYS.command("a"), encode(cmd))

    boat.subscribe(KEYS.all_boats("sensors"), on_frame)
    boat.subscribe(KEYS.all_ais(), ais.append)
    boat.subscribe(KEYS.truth(), lambda s: truths.append(decode(SimTruth, s.payload)))
    summary = service.run()
    assert summary.ticks == 50
    assert len(frames) == 100  # 2 boats x 50 ticks
    assert models[0].rudder[0] == [0.0, 0.0]  # before any command: fail-safe
    assert models[0].rudder[-1] == [0.1, 0.0]
    assert [round(t.t, 6) for t in truths] == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert truths[-1].boats[0].command == "fresh"
    assert ais
    assert all(s.encoding == TEXT and s.payload.endswith(b"\r\n") for s in ais)
    assert all(line.startswith(b"!AIVDM,") for s in ais for line in s.payload.splitlines())


def test_bad_commands_on_the_bus_are_counted_and_the_loop_goes_on() -> None:
    service, models, net = _service(1.0)
    boat = net.connect()
    boat.publish(KEYS.command("a"), b"not json")
    boat.publish(KEYS.command("zz"), b"{}")
    boat.publish(f"{KEYS.root}/boat/a/command/extra", b"{}")  # not a command key of our space
    boat.publish(KEYS.command("a"), b'{"boat_id":"a","t":0,"rudder_rad":1e9,"sail_max_rad":0,"mode":"follow"}')
    summary = service.run()
    assert summary.ticks == 10
    counts = service.counters.snapshot()
    assert counts == {"bad ActuatorCommand": 2, "command for unknown boat": 1}
    assert models[0].rudder[-1] == [0.0, 0.0]


def test_stop_event_ends_the_loop() -> None:
    stop = threading.Event()
    stop.set()
    service, _, _ = _service(100.0, stop)
    assert service.run().ticks == 0


def test_udp_sink_splits_on_line_boundaries() -> None:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(5.0)
        sink = UdpSink("127.0.0.1", rx.getsockname()[1])
        lines = [f"!AIVDM,1,1,,A,{'0' * 60},0*00" for _ in range(40)]  # 40 x 78 bytes: three datagrams
        sink.send(lines)
        sink.close()
        got = [rx.recv(65536) for _ in range(sink.datagrams)]
    assert sink.datagrams == 3
    assert all(len(d) <= 1400 and d.endswith(b"\r\n") for d in got)
    assert b"".join(got).decode().splitlines() == lines


@pytest.mark.parametrize("bad", ["nohost", "h:0", "h:99999", ":10110"])
def test_udp_target_argument_rejected(bad: str) -> None:
    from services.sim.service import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["--scenario", "x", "--udp", bad])


def test_frames_of_a_tick_are_spread_over_the_tick() -> None:
    service, _, net = _service(1.0)
    now = [0.0]
    service.clock = lambda: now[0]

    def sleep(s: float) -> None:
        now[0] += s

    service.sleep = sleep
    seen: list[float] = []
    net.connect().subscribe(KEYS.all_boats("sensors"), lambda s: seen.append(now[0]))
    frames = [("a", b"{}"), ("b", b"{}")] * 50
    service.publish_frames(frames, until_s=0.1)
    assert len(seen) == 100
    # 50 slices over 80 % of the 0.1 s left: two frames every 1.6 ms, the last slice before 0.08 s.
    assert seen[0] == 0.0
    assert seen[-1] == pytest.approx(0.08 * 49 / 50)
    assert seen[2] == pytest.approx(0.0016)
    # Late (no time left) or spreading off: one burst.
    seen.clear()
    service.publish_frames(frames, until_s=-1.0)
    assert set(seen) == {seen[0]}
    service.spread = False
    seen.clear()
    service.publish_frames(frames, until_s=now[0] + 1.0)
    assert set(seen) == {seen[0]}


def test_loop_publishes_one_encounter_event_per_scripted_encounter() -> None:
    """Boat a sails East at 2 m/s from the origin (stub model); SHIP A overtakes it on the same line (5 m/s from
    1 km astern: through it at t = 333 s), SHIP B crosses from 1 km North heading South at 2 m/s (CPA 707 m at
    t = 250 s, crossing a's heading line 1 km astern of it). Boat b, 28 km away, meets nobody."""
    from common.messages import EncounterEvent

    service, _, net = _service(700.0)
    events: list[EncounterEvent] = []
    listener = net.connect()
    listener.subscribe(KEYS.all_encounters(), lambda s: events.append(decode(EncounterEvent, s.payload)))
    service.run()
    by_ship = {e.b.id: e for e in events}
    assert len(events) == 2, events
    assert set(by_ship) == {"228100001", "228100002"}
    overtaking, crossing = by_ship["228100001"], by_ship["228100002"]
    assert overtaking.source == "sim"
    assert overtaking.rank == "collision"
    assert overtaking.distance_m == pytest.approx(0.0, abs=0.5)
    assert overtaking.t_cpa == pytest.approx(1000.0 / 3.0, abs=0.2)
    assert overtaking.a.other_passed == "alongside"
    assert crossing.rank == "encounter"
    assert crossing.distance_m == pytest.approx(500.0 * 2**0.5, abs=0.5)
    assert crossing.t_cpa == pytest.approx(250.0, abs=0.2)
    assert crossing.a.other_passed == "astern"
    assert crossing.a.bearing_deg == pytest.approx(225.0, abs=0.5)  # NW of a heading East: abaft its port beam
    assert crossing.b.name == "SHIP B"
    assert crossing.t > crossing.t_cpa
    assert service.encounters_published == 2
