"""Signal K deltas: in (common.signalk.DeltaReader -> the bridge's assembler), out (status/contact deltas),
hostile input (hypothesis), and the WebSocket source surviving its server (a local websockets server)."""

from __future__ import annotations

import json
import math
import threading
import uuid
from collections.abc import Iterator
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st
from websockets.sync.server import Server, ServerConnection, serve

from common.messages import BoatStatus, Contact, ContactBox
from common.nmea0183.instruments import (
    Course,
    Heading,
    InstrumentAssembler,
    MagneticHeading,
    Position,
    Variation,
    Wind,
    WindDirection,
)
from common.nmea0183.wind import true_wind
from common.signalk import PATHS, DeltaReader, boat_uuid, contact_delta, status_delta, vessel_context
from services import runtime
from services.signalk_client import SignalKSource, stream_url

SELF = "vessels.urn:mrn:signalk:uuid:219a04a9-bca1-46e9-b423-ee20579bd95e"
HELLO = {"name": "signalk-server", "version": "2.23.0", "self": SELF, "roles": ["master", "main"]}


def delta(*values: tuple[str, Any], context: str | None = SELF) -> dict[str, Any]:
    out: dict[str, Any] = {"updates": [{"values": [{"path": p, "value": v} for p, v in values]}]}
    if context is not None:
        out["context"] = context
    return out


def test_hello_then_self_deltas_become_readings() -> None:
    reader = DeltaReader()
    assert reader.feed(HELLO, 0.0).readings == ()
    assert reader.self_context == SELF
    pos = reader.feed(delta(("navigation.position", {"latitude": 52.5, "longitude": 5.25})), 0.0)
    assert pos.readings == (Position(52.5, 5.25),)
    assert pos.bad == ()
    course = reader.feed(
        delta(("navigation.courseOverGroundTrue", math.pi / 2), ("navigation.speedOverGround", 3.0)), 0.1
    )
    assert course.readings == (Course(90.0, 3.0),)
    # Radians from Signal K, compass degrees on the wire: -pi/2 is 270.
    assert reader.feed(delta(("navigation.headingTrue", -math.pi / 2)), 0.2).readings == (Heading(270.0),)
    mag = reader.feed(
        delta(("navigation.headingMagnetic", math.radians(10.0)), ("navigation.magneticVariation", math.radians(-2))),
        0.2,
    )
    assert mag.readings[0] == MagneticHeading(pytest.approx(10.0), None, None)  # type: ignore[arg-type]
    assert isinstance(mag.readings[1], Variation)
    assert mag.readings[1].variation_deg == pytest.approx(-2.0)
    # Apparent wind from port (-pi/4 rad) is 315 degrees clockwise from the bow, MWV R's convention.
    wind = reader.feed(
        delta(("environment.wind.angleApparent", -math.pi / 4), ("environment.wind.speedApparent", 7.0)), 0.3
    )
    assert wind.readings == (Wind(pytest.approx(315.0), "R", 7.0),)  # type: ignore[arg-type]
    mwd = reader.feed(
        delta(("environment.wind.directionTrue", math.pi), ("environment.wind.speedTrue", 5.0)), 0.3
    ).readings
    assert WindDirection(180.0, 5.0) in mwd
    assert Wind(180.0, "T", 5.0) not in mwd  # no angleTrueWater was sent


def test_frames_from_signalk_match_the_nmea_route() -> None:
    """The same boat seen as Signal K and as NMEA 0183: one assembler, the same frame (apparent -> true wind)."""
    reader = DeltaReader()
    sk = InstrumentAssembler()
    for reading in reader.feed(
        delta(
            ("navigation.position", {"latitude": 48.25, "longitude": -4.5}),
            ("navigation.courseOverGroundTrue", math.radians(200.0)),
            ("navigation.speedOverGround", 2.5),
            ("navigation.headingTrue", math.radians(190.0)),
            ("environment.wind.angleApparent", math.radians(40.0)),
            ("environment.wind.speedApparent", 9.0),
        ),
        1.0,
    ).readings:
        sk.feed(reading, 1.0)
    frame = sk.frame("vaimos", 1.5, 1000.0).frame
    assert frame is not None
    expected = true_wind(40.0, 9.0, 190.0, 200.0, 2.5)
    assert frame.wind_from_deg == pytest.approx(expected[0], abs=1e-9)
    assert frame.wind_speed_mps == pytest.approx(expected[1], abs=1e-12)
    assert (frame.lat_deg, frame.lon_deg, frame.sog_mps) == (48.25, -4.5, 2.5)
    assert frame.cog_deg == pytest.approx(200.0)
    assert frame.heading_deg == pytest.approx(190.0)
    # The stale rule is the assembler's: 2 s after the readings, no frame.
    assert sk.frame("vaimos", 3.5, 1002.0).stale == ("position", "velocity", "heading", "wind")


def test_pairs_need_both_halves_fresh_and_null_forgets() -> None:
    reader = DeltaReader(pair_max_age_s=2.0)
    assert reader.feed(delta(("environment.wind.angleApparent", 0.5)), 0.0).readings == ()
    assert len(reader.feed(delta(("environment.wind.speedApparent", 4.0)), 1.0).readings) == 1
    assert reader.feed(delta(("environment.wind.speedApparent", 4.0)), 3.5).readings == ()  # angle 3.5 s old
    reader.feed(delta(("environment.wind.angleApparent", 0.5)), 4.0)
    assert reader.feed(delta(("environment.wind.speedApparent", None)), 4.1).readings == ()
    assert reader.feed(delta(("environment.wind.angleApparent", 0.5)), 4.2).readings == ()
    # A refused half re-dates nothing: a bad speed 1 s after a good pair gives no wind (not the old pair again).
    reader.feed(delta(("environment.wind.speedApparent", 4.0), ("environment.wind.angleApparent", 0.5)), 10.0)
    refused = reader.feed(delta(("environment.wind.speedApparent", "x")), 11.0)
    assert refused.readings == ()
    assert len(refused.bad) == 1
    # A speed over ground without a course: a Course without one (the assembler then uses the heading).
    assert reader.feed(delta(("navigation.speedOverGround", 0.0)), 5.0).readings == (Course(None, 0.0),)


def test_other_vessels_and_replies_are_ignored() -> None:
    reader = DeltaReader()
    reader.feed(HELLO, 0.0)
    other = delta(("navigation.position", {"latitude": 1.0, "longitude": 2.0}), context="vessels.urn:mrn:imo:mmsi:1")
    assert reader.feed(other, 0.0).ignored
    assert reader.feed(delta(("navigation.headingTrue", 1.0), context=None), 0.0).readings == (
        Heading(pytest.approx(math.degrees(1.0))),  # type: ignore[arg-type]
    )
    assert reader.feed({"requestId": "x", "state": "COMPLETED", "statusCode": 200}, 0.0).ignored


@pytest.mark.parametrize(
    ("values", "why"),
    [
        ((("navigation.position", {"latitude": 91.0, "longitude": 0.0}),), "latitude"),
        ((("navigation.position", [1, 2]),), "expected an object"),
        ((("navigation.headingTrue", "1.0"),), "expected a number"),
        ((("navigation.headingTrue", True),), "expected a number"),
        ((("navigation.headingTrue", 7.0),), "out of [-2 pi, 2 pi]"),
        ((("navigation.speedOverGround", -1.0),), "m/s out of"),
        ((("environment.wind.speedApparent", 1e6),), "m/s out of"),
        ((("navigation.magneticVariation", 4.0),), "out of [-pi, pi]"),
    ],
)
def test_bad_values_are_refused_naming_the_path(values: tuple[tuple[str, Any], ...], why: str) -> None:
    result = DeltaReader().feed(delta(*values), 0.0)
    assert result.readings == ()
    assert len(result.bad) == 1
    assert values[0][0] in result.bad[0]
    assert why in result.bad[0]


def test_text_that_is_not_a_delta_is_bad() -> None:
    reader = DeltaReader()
    assert reader.feed_text(b"\xff{", 0.0).bad
    assert reader.feed_text("[1, 2]", 0.0).bad
    assert reader.feed_text('{"updates": 3}', 0.0).bad
    assert reader.feed_text('{"hello": 1}', 0.0).bad
    assert reader.feed_text("[" * 100_000, 0.0).bad  # deep nesting: RecursionError is caught


JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=12), inner, max_size=5),
    max_leaves=20,
)
VALUE = st.fixed_dictionaries({"path": st.sampled_from(PATHS) | st.text(max_size=10), "value": JSON})
DELTA_LIKE = st.fixed_dictionaries(
    {"updates": st.lists(st.fixed_dictionaries({"values": st.lists(VALUE | JSON, max_size=5)}) | JSON, max_size=3)},
    optional={"context": st.sampled_from([SELF, "vessels.self"]) | JSON},
)


@given(st.lists(DELTA_LIKE | JSON, max_size=6), st.floats(0.0, 1e6))
def test_arbitrary_json_never_raises_and_is_counted(messages: list[object], now_s: float) -> None:
    reader = DeltaReader()
    assembler = InstrumentAssembler()
    counters = runtime.Counters(log_interval_s=1e9)
    for message in messages:
        result = reader.feed_text(json.dumps(message), now_s)
        for reason in result.bad:
            counters.count("signalk bad delta", reason)
        for reading in result.readings:
            assembler.feed(reading, now_s)
        if not isinstance(message, dict):
            assert result.bad
            assert counters.get("signalk bad delta") > 0
    assembler.frame("vaimos", now_s, 0.0)  # whatever was accepted makes a valid frame or none


def test_outgoing_deltas() -> None:
    status = BoatStatus(
        boat_id="vaimos", mmsi=227000001, t=12.0, lat_deg=48.1, lon_deg=-4.5, heading_deg=270.0, sog_mps=2.0,
        cog_deg=265.0, mode="follow", leg_index=0, cross_track_m=1.0, tack=1, anchor_until=None,
    )  # fmt: skip
    out = status_delta(status, 1_767_225_600.25)
    assert out["context"] == "vessels.urn:mrn:imo:mmsi:227000001"
    update = out["updates"][0]
    assert update["timestamp"] == "2026-01-01T00:00:00.250Z"
    values = {v["path"]: v["value"] for v in update["values"]}
    assert values["navigation.position"] == {"latitude": 48.1, "longitude": -4.5}
    assert values["navigation.courseOverGroundTrue"] == pytest.approx(math.radians(265.0))
    assert values["navigation.headingTrue"] == pytest.approx(3 * math.pi / 2)
    assert values[""] == {"name": "vaimos", "mmsi": "227000001"}
    # Read back by our own reader: the same values.
    back = DeltaReader().feed(out, 0.0).readings
    assert Position(48.1, -4.5) in back
    assert Course(pytest.approx(265.0), 2.0) in back  # type: ignore[arg-type]

    anonymous = status_delta(status.model_copy(update={"mmsi": None}), 0.0)
    urn = anonymous["context"].removeprefix("vessels.urn:mrn:signalk:uuid:")
    assert uuid.UUID(urn).version == 5
    assert urn == boat_uuid("vaimos") != boat_uuid("other")
    assert vessel_context(None, "vaimos") == anonymous["context"]

    box = ContactBox(
        origin_lat_deg=0.5, origin_lon_deg=0.5, t0=90.0, a_mps=((0.0, 0.0), (0.0, 0.0)), b_m=((0.0, 0.0), (0.0, 0.0))
    )
    contact = Contact(mmsi=2573305, lat_deg=0.5, lon_deg=0.5, sog_mps=None, cog_deg=None, age_s=10.0, box=box)
    cd = contact_delta(contact, 100.0)
    assert cd["context"] == "vessels.urn:mrn:imo:mmsi:002573305"
    assert cd["updates"][0]["timestamp"] == "1970-01-01T00:01:30.000Z"
    assert [v["path"] for v in cd["updates"][0]["values"]] == ["navigation.position", ""]


def test_stream_url() -> None:
    assert (
        stream_url("ws://boat.local:3000", "subscribe=self") == "ws://boat.local:3000/signalk/v1/stream?subscribe=self"
    )
    assert stream_url("wss://h/custom?x=1", "q") == "wss://h/custom?x=1"
    with pytest.raises(ValueError, match="ws://HOST:PORT"):
        stream_url("http://h:3000", "q")


# -- the WebSocket source against a local server that goes away ----------------------------------------------
class FlakyServer:
    """A websockets server: sends the hello and one delta per connection, closes the first connection."""

    def __init__(self) -> None:
        self.connections = 0
        self.paths: list[str] = []
        self.server: Server = serve(self._handler, "127.0.0.1", 0)
        self.port = self.server.socket.getsockname()[1]
        self._thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self._thread.start()

    def _handler(self, conn: ServerConnection) -> None:
        self.connections += 1
        assert conn.request is not None
        self.paths.append(conn.request.path)
        conn.send(json.dumps(HELLO))
        conn.send("not json")
        conn.send(json.dumps(delta(("navigation.headingTrue", 0.1 * self.connections))))
        if self.connections == 1:
            return  # closes the connection: the source must come back
        with __import__("contextlib").suppress(Exception):
            conn.recv()  # hold the connection open until the client leaves

    @staticmethod
    def free_port() -> int:
        """A loopback TCP port nobody listens on (a moment ago)."""
        import socket

        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port: int = s.getsockname()[1]
            return port

    def close(self) -> None:
        self.server.shutdown()
        self._thread.join(2.0)


@pytest.fixture
def flaky() -> Iterator[FlakyServer]:
    server = FlakyServer()
    yield server
    server.close()


def test_source_reconnects_and_counts_bad_messages(flaky: FlakyServer) -> None:
    got: list[float] = []
    counters = runtime.Counters(log_interval_s=1e9)
    done = threading.Event()

    def feed(readings: list[Any], now_s: float) -> None:
        got.extend(r.heading_deg for r in readings)
        if len(got) >= 2:
            done.set()

    source = SignalKSource(f"ws://127.0.0.1:{flaky.port}", feed, counters, retry_s=0.05).start()
    try:
        assert done.wait(10.0), f"readings {got}, connections {flaky.connections}"
    finally:
        source.close()
    assert got[:2] == [pytest.approx(math.degrees(0.1)), pytest.approx(math.degrees(0.2))]
    assert source.connection.connects >= 2
    assert counters.get("signalk bad delta") >= 2
    assert flaky.paths[0] == "/signalk/v1/stream?subscribe=self&sendCachedValues=false"


# -- the publisher's logic on the fake bus ------------------------------------------------------------------
def test_publisher_keeps_the_latest_per_vessel_and_skips_fleet_contacts() -> None:
    from common.keys import KeySpace
    from common.messages import ContactSnapshot, encode
    from services.bus.fake import FakeBus
    from services.signalk.service import SignalKPublisher

    keys = KeySpace()
    bus = FakeBus()
    counters = runtime.Counters(log_interval_s=1e9)
    publisher = SignalKPublisher(bus, keys, counters, wall=lambda: 1000.0)
    publisher.subscribe()
    status = BoatStatus(
        boat_id="vaimos", mmsi=227000001, t=1.0, lat_deg=48.0, lon_deg=-4.0, heading_deg=0.0, sog_mps=1.0,
        cog_deg=0.0, mode="follow", leg_index=0, cross_track_m=0.0, tack=1, anchor_until=None,
    )  # fmt: skip
    for lat in (48.0, 48.5):  # two statuses before a flush: only the latest is sent
        bus.publish(keys.status("vaimos"), encode(status.model_copy(update={"lat_deg": lat})))
    box = ContactBox(
        origin_lat_deg=0.5, origin_lon_deg=0.5, t0=90.0, a_mps=((0.0, 0.0), (0.0, 0.0)), b_m=((0.0, 0.0), (0.0, 0.0))
    )
    own = Contact(mmsi=227000001, lat_deg=0.5, lon_deg=0.5, sog_mps=None, cog_deg=None, age_s=1.0, box=box)
    other = own.model_copy(update={"mmsi": 227000002})
    bus.publish(keys.contacts(), encode(ContactSnapshot(t=1.0, contacts=(own, other))))
    bus.publish(keys.status("vaimos"), b"[1]")
    bus.publish(keys.contacts(), b"{}")
    assert counters.get("bad BoatStatus") == 1
    assert counters.get("bad ContactSnapshot") == 1

    assert publisher.flush(lambda _text: False) == 0  # the server away: kept for later
    sent: list[dict[str, Any]] = []

    def send(text: str) -> bool:
        sent.append(json.loads(text))
        return True

    assert publisher.flush(send) == 2
    contexts = {d["context"]: d for d in sent}
    assert set(contexts) == {"vessels.urn:mrn:imo:mmsi:227000001", "vessels.urn:mrn:imo:mmsi:227000002"}
    values = contexts["vessels.urn:mrn:imo:mmsi:227000001"]["updates"][0]["values"]
    assert values[0]["value"] == {"latitude": 48.5, "longitude": -4.0}
    assert publisher.flush(lambda _text: True) == 0


def test_bridge_takes_one_source() -> None:
    from services.bridge.service import build_parser

    parser = build_parser()
    args = parser.parse_args(["--id", "vaimos", "--signalk", "ws://127.0.0.1:3000"])
    assert args.signalk == "ws://127.0.0.1:3000"
    assert args.nmea is None
    for argv in (
        ["--id", "v"],
        ["--id", "v", "--signalk", "ws://h:1", "--nmea", "udp:127.0.0.1:10110"],
        ["--id", "v", "--signalk", "http://h:1"],
    ):
        with pytest.raises(SystemExit):
            parser.parse_args(argv)


def test_connection_backs_off_while_the_server_is_away() -> None:
    from services.signalk_client import RETRY_MAX_S, SignalKConnection

    delays: list[float] = []

    class Stop(threading.Event):
        def wait(self, timeout: float | None = None) -> bool:
            if timeout is not None:
                delays.append(timeout)
            if len(delays) >= 10:
                self.set()
            return self.is_set()

    port = FlakyServer.free_port()
    conn = SignalKConnection(
        f"ws://127.0.0.1:{port}/signalk/v1/stream", "t", lambda _t, _n: None, retry_s=0.5, stop=Stop()
    )
    conn.run()  # on this thread: returns once stopped
    assert delays[:8] == [0.5, 1.0, 2.0, 4.0, 8.0, 16.0, RETRY_MAX_S, RETRY_MAX_S]
    assert conn.failures == 10
    assert conn.connects == 0
