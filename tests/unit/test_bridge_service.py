"""The bridge's logic on the fake bus: frames when fresh, stale transitions, the watchdog, the autopilot's input."""

from __future__ import annotations

import logging

import pytest

from common.keys import KeySpace
from common.messages import ActuatorCommand, BoatStatus, Mission, SensorFrame, Waypoint, decode, encode
from common.nmea0183 import FAILSAFE_SENTENCE, InstrumentAssembler, encode_sentence, parse_actuator
from services import runtime
from services.bridge.links import LinkSpec, parse_spec
from services.bridge.service import BridgeConfig, BridgeService, build_parser
from services.bus.base import Sample
from services.bus.fake import FakeNetwork

KEYS = KeySpace()
RMC = encode_sentence("GPRMC", ["120000", "A", "4500.0000", "N", "00300.0000", "W", "4.0", "90.0", "010126", "", ""])
HDT = encode_sentence("HEHDT", ["80.0", "T"]).encode()
MWV = encode_sentence("WIMWV", ["45.0", "R", "12.0", "N", "A"]).encode()


class FakeLink:
    def __init__(self) -> None:
        self.sent: list[str] = []

    def write(self, sentences: list[str]) -> bool:
        self.sent += sentences
        return True


@pytest.fixture
def setup() -> tuple[BridgeService, list[SensorFrame], FakeLink, FakeLink, runtime.Counters]:
    net = FakeNetwork()
    bus, shore = net.connect(), net.connect()
    frames: list[SensorFrame] = []
    shore.subscribe(KEYS.sensors("b1"), lambda s: frames.append(decode(SensorFrame, s.payload)))
    counters = runtime.Counters(logging.getLogger("test"))
    actuator, autopilot = FakeLink(), FakeLink()
    service = BridgeService(
        "b1",
        bus,
        KEYS,
        InstrumentAssembler(),
        counters,
        config=BridgeConfig(rate_hz=10.0, actuator_rate_hz=10.0, autopilot_rate_hz=10.0, watchdog_s=2.0),
        actuator=actuator,  # type: ignore[arg-type]
        autopilot=autopilot,  # type: ignore[arg-type]
        wall=lambda: 1_700_000_000.0,
    )
    service.subscribe()
    return service, frames, actuator, autopilot, counters


def _feed(service: BridgeService, now: float) -> None:
    for line in (RMC.encode(), HDT, MWV):
        service.on_line(line, now)


def test_frames_only_when_fresh_and_stale_counted_per_transition(setup) -> None:
    service, frames, _, _, counters = setup
    service.tick(0.0)
    assert frames == []
    assert service.stale_counts.get("stale position") == 1
    _feed(service, 0.05)
    service.tick(0.1)
    assert len(frames) == 1
    assert frames[0].t == 1_700_000_000.0
    assert frames[0].sog_mps == pytest.approx(4.0 * 1852 / 3600)
    for k in range(2, 21):  # 2 s of ticks with no new sentence
        service.tick(0.1 * k)
    assert service.stale_counts.get("stale position") == 1  # 2.05 s is not yet past 2 s from 0.05
    for k in range(21, 40):
        service.tick(0.1 * k)
    assert service.stale_counts.get("stale position") == 2  # one more transition, however many ticks
    assert service.frames_skipped >= 18
    assert counters.total == 0  # stale is not bad input


def test_bad_sentences_are_counted_by_kind(setup) -> None:
    service, _, _, _, counters = setup
    service.on_line(b"$HEHDT,80.0,T*00", 0.0)
    service.on_line(b"\xff\xfe", 0.0)
    service.on_line(encode_sentence("HEHDT", ["999", "T"]).encode(), 0.0)
    service.on_line(b"$GPGSV,3,1,12*" + b"%02X" % 0, 0.0)  # bad checksum too
    service.on_line(encode_sentence("GPZDA", ["1", "2"]).encode(), 0.0)  # ignored, not bad
    assert counters.snapshot() == {"nmea bad checksum": 2, "nmea bad framing": 1, "nmea bad field": 1}


def test_watchdog_failsafe_before_between_and_after_commands(setup) -> None:
    service, _, actuator, _, counters = setup
    service.tick(0.0)
    assert actuator.sent == [FAILSAFE_SENTENCE]
    cmd = ActuatorCommand(boat_id="b1", t=5.0, rudder_rad=0.2, sail_max_rad=0.4, mode="follow")
    service.on_command(cmd, Sample(KEYS.command("b1"), encode(cmd)), now_s=0.1)
    service.tick(0.1)
    assert parse_actuator(actuator.sent[-1]) == (0.2, 0.4, "follow")
    service.tick(2.1)
    assert parse_actuator(actuator.sent[-1]).mode == "follow"  # 2.0 s old: still within the watchdog
    service.tick(2.2)
    assert actuator.sent[-1] == FAILSAFE_SENTENCE
    other = cmd.model_copy(update={"boat_id": "b2"})
    service.on_command(other, Sample(KEYS.command("b1"), encode(other)), now_s=2.3)
    service.bus.publish(KEYS.command("b1"), b"{not json")  # refused by the typed subscription
    service.tick(2.3)
    assert actuator.sent[-1] == FAILSAFE_SENTENCE
    assert counters.get("bad ActuatorCommand") == 2


def test_autopilot_needs_status_and_mission_and_goes_invalid_when_old(setup) -> None:
    service, _, _, autopilot, _ = setup
    service.tick(0.0)
    assert autopilot.sent == []
    mission = Mission(
        boat_id="b1",
        mission_id="m",
        waypoints=(Waypoint(lat_deg=45.0, lon_deg=-3.0), Waypoint(lat_deg=45.0, lon_deg=-2.9)),
    )
    status = BoatStatus(
        boat_id="b1",
        mmsi=None,
        t=1.0,
        lat_deg=45.0,
        lon_deg=-2.95,
        heading_deg=90.0,
        sog_mps=2.0,
        cog_deg=90.0,
        mode="follow",
        leg_index=0,
        cross_track_m=3.0,
        tack=1,
        anchor_until=None,
    )
    service.on_mission(mission, Sample(KEYS.mission("b1"), encode(mission)))
    service.on_status(status, Sample(KEYS.status("b1"), encode(status)), now_s=0.0)
    service.tick(0.2)
    assert [s[3:6] for s in autopilot.sent] == ["XTE", "APB", "RMB"]
    assert autopilot.sent[1].startswith("$GPAPB,A,A,0.002,R,N,")
    service.tick(2.5)  # the status is older than the watchdog: the line is not known to be followed
    assert autopilot.sent[-2].startswith("$GPAPB,V,V,")


def test_link_specs() -> None:
    assert parse_spec("serial:/dev/ttyUSB0") == LinkSpec("serial", "/dev/ttyUSB0", 4800)
    assert parse_spec("serial:/dev/ttyUSB0:38400") == LinkSpec("serial", "/dev/ttyUSB0", 38400)
    assert parse_spec("udp:0.0.0.0:10110") == LinkSpec("udp", "0.0.0.0", 10110)
    assert parse_spec("tcp:[::1]:2000") == LinkSpec("tcp", "::1", 2000)
    for bad in ("serial:", "udp:host", "tcp:host:99999", "file:/x"):
        with pytest.raises(ValueError, match="expected"):
            parse_spec(bad)
    args = build_parser().parse_args(["--id", "b1", "--nmea", "udp:127.0.0.1:1", "--max-age", "wind=3"])
    assert args.max_age == [("wind", 3.0)]
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--id", "b1", "--nmea", "udp:127.0.0.1:1", "--max-age", "depth=3"])
