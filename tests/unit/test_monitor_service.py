"""services.monitor.service on the in-memory bus: subscriptions, validation and counting, mission queries,
liveliness, recording; and services.replay.service's Replayer (order, prefix rewrite, served missions)."""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

import pytest

from common.keys import KeySpace
from common.messages import encode
from services import runtime
from services.bus import Query, Sample
from services.bus.fake import FakeNetwork
from services.monitor.service import MISSION_QUERY_PERIOD_S, MonitorService, build_parser
from services.monitor.state import FleetState
from services.recording.recorder import RecordedMessage, open_readonly, table_counts
from services.recording.recorder import Recorder as VoyageRecorder
from services.replay.service import Replayer
from tests.unit.test_monitor_state import command, encounter, mission, snapshot, status, verdict

KEYS = KeySpace("t")


def _monitor(net: FakeNetwork, recorder: VoyageRecorder | None = None) -> tuple[MonitorService, FleetState]:
    state = FleetState()
    clock = iter(float(i) for i in range(1, 10_000))
    service = MonitorService(
        net.connect(), KEYS, state, runtime.Counters(logging.getLogger("test")), recorder=recorder,
        clock=lambda: next(clock),
    )  # fmt: skip
    service.start()
    return service, state


def test_valid_messages_reach_the_state_and_the_recorder(tmp_path: Path) -> None:
    net = FakeNetwork()
    with VoyageRecorder(tmp_path / "v.sqlite", prefix="t") as rec:
        service, state = _monitor(net, rec)
        pub = net.connect()
        for i in range(3):
            pub.publish(KEYS.status("b1"), encode(status(t=float(i))))
        pub.publish(KEYS.command("b1"), encode(command()))
        pub.publish(KEYS.mission("b1"), encode(mission()))
        pub.publish(KEYS.safety("b1"), encode(verdict()))
        pub.publish(KEYS.contacts(), encode(snapshot()))
        pub.publish(KEYS.encounters("sim"), encode(encounter()))
        pub.publish(KEYS.encounters("traffic"), encode(encounter()))  # source "sim" on the traffic key: refused
        token = pub.declare_token(KEYS.alive("traffic", "shore1"))
        token.close()
        service.close()
    assert state.received == {"status": 3, "command": 1, "mission": 1, "verdict": 1, "contacts": 1, "encounter": 1}
    assert service.counters.snapshot() == {"EncounterEvent source mismatch": 1}
    assert [e["source"] for e in state.encounters()] == ["sim"]
    assert state.services()[0]["alive"] is False
    conn = open_readonly(tmp_path / "v.sqlite")
    assert table_counts(conn) == {
        "status": 3, "command": 1, "mission": 1, "verdict": 1, "contacts": 1, "encounter": 1, "alive": 2,
    }  # fmt: skip
    assert conn.execute("SELECT DISTINCT key FROM status").fetchall() == [("boat/b1/status",)]
    conn.close()


@pytest.mark.parametrize(
    ("key", "payload", "kind"),
    [
        (KEYS.status("b1"), b"not json", "bad BoatStatus"),
        (KEYS.status("b1"), b'{"boat_id": "b1"}', "bad BoatStatus"),
        (KEYS.status("b2"), encode(status(boat_id="b1")), "BoatStatus boat_id mismatch"),
        (KEYS.safety("b1"), encode(status()), "bad SafetyVerdict"),
        (KEYS.contacts(), b"[]", "bad ContactSnapshot"),
        (KEYS.mission("b1"), b'{"v": 2}', "bad Mission"),
        (KEYS.command("b1"), b"\xff\xfe", "bad ActuatorCommand"),
    ],
)
def test_bad_messages_are_counted_never_raised(key: str, payload: bytes, kind: str) -> None:
    net = FakeNetwork()
    service, state = _monitor(net)
    net.connect().publish(key, payload)
    assert service.counters.get(kind) == 1
    assert state.version == 0
    assert state.boat_ids() == []


def test_deletes_and_bad_keys_are_counted() -> None:
    net = FakeNetwork()
    service, state = _monitor(net)
    net.connect().delete(KEYS.status("b1"))
    service.on_status(status(), Sample(key="elsewhere/x", payload=encode(status())))
    assert service.counters.get("bad BoatStatus") == 1
    assert service.counters.get("status on a bad key") == 1
    assert state.boat_ids() == []


def test_missions_are_queried_at_start_and_for_boats_seen_without_one() -> None:
    net = FakeNetwork()
    boats = net.connect()
    known = {"b1": mission("b1", "m-b1")}

    def answer(query: Query) -> None:
        for boat_id, m in known.items():
            key = KEYS.mission(boat_id)
            if query.key_expr in {key, KEYS.all_boats("mission")}:
                query.reply(key, encode(m))

    boats.declare_queryable(KEYS.all_boats("mission"), answer)
    service, state = _monitor(net)
    assert service.query_missions() == 1
    boat = state.boat("b1")
    assert boat is not None
    assert boat["mission"]["mission_id"] == "m-b1"
    boats.publish(KEYS.status("b2"), encode(status("b2")))
    assert state.boats_without_mission() == ["b2"]
    assert service.query_missing_missions(now_s=100.0) == 0  # b2 has no mission yet
    known["b2"] = mission("b2", "m-b2")
    assert service.query_missing_missions(now_s=100.0 + MISSION_QUERY_PERIOD_S / 2) == 0  # not again so soon
    assert service.query_missing_missions(now_s=100.0 + MISSION_QUERY_PERIOD_S) == 1
    assert state.boats_without_mission() == []


def test_liveliness_history_and_bad_keys() -> None:
    net = FakeNetwork()
    other = net.connect()
    other.declare_token(KEYS.alive("boat", "b1"))
    other.declare_token("t/@v1/alive/odd")  # not alive/{role}/{id}
    service, state = _monitor(net)
    assert [s["key"] for s in state.services()] == [KEYS.alive("boat", "b1")]
    assert service.counters.get("liveliness on a bad key") == 1


def test_extra_reports_counters_and_recorder(tmp_path: Path) -> None:
    net = FakeNetwork()
    with VoyageRecorder(tmp_path / "v.sqlite") as rec:
        service, _ = _monitor(net, rec)
        net.connect().publish(KEYS.status("b1"), b"{}")
        extra = service.extra()
    assert extra["bad_input"] == {"bad BoatStatus": 1}
    assert extra["recorder"]["run"] == rec.run
    assert extra["prefix"] == "t"


def test_parser_defaults() -> None:
    args = build_parser().parse_args([])
    assert args.http == "127.0.0.1:8080"
    assert args.db is None
    assert args.prefix == "sailfleet"
    assert args.connect == []


# -- replay ---------------------------------------------------------------------------------------------------
def test_replayer_publishes_in_order_under_another_prefix() -> None:
    net = FakeNetwork()
    got: list[Sample] = []
    net.connect().subscribe("replay/@v1/**", got.append)
    messages = [
        RecordedMessage("status", 10.0 + i * 0.01, "boat/b1/status", encode(status(t=float(i)))) for i in range(5)
    ]
    messages.insert(2, RecordedMessage("contacts", 10.015, "traffic/contacts", encode(snapshot())))
    replayer = Replayer(net.connect(), KeySpace("replay"), speed=float("inf"))
    assert replayer.run(messages, threading.Event()) == 6
    assert [s.payload for s in got] == [m.raw for m in messages]
    assert [s.key for s in got] == [f"replay/@v1/{m.key}" for m in messages]
    assert replayer.published == {"status": 5, "contacts": 1}


def test_replayer_paces_by_receive_time() -> None:
    net = FakeNetwork()
    stamps: list[float] = []
    net.connect().subscribe("replay/@v1/**", lambda s: stamps.append(time.monotonic()))
    messages = [RecordedMessage("status", 100.0 + i, "boat/b1/status", encode(status(t=float(i)))) for i in range(3)]
    replayer = Replayer(net.connect(), KeySpace("replay"), speed=10.0)  # 1 s apart -> 0.1 s apart
    replayer.run(messages, threading.Event())
    # Never early (deadlines from the start; a late wake-up does not delay the next message): 0, 0.1, 0.2 s.
    offsets = [s - stamps[0] for s in stamps]
    assert offsets[1] >= 0.1 - 0.005, offsets
    assert offsets[2] >= 0.2 - 0.005, offsets
    assert offsets[2] < 2.0, offsets  # and not paced at the recorded 1 s gaps


def test_replayer_stops_on_the_event_and_serves_missions_as_of_its_position() -> None:
    net = FakeNetwork()
    m1 = mission("b1", "early")
    m2 = mission("b1", "late")
    replayer = Replayer(net.connect(), KEYS, speed=1.0, missions=[(5.0, m1, encode(m1)), (50.0, m2, encode(m2))])
    bus = net.connect()
    bus.declare_queryable(KEYS.all_boats("mission"), replayer.on_mission_query)
    querier = net.connect()
    assert querier.get(KEYS.all_boats("mission")) == []  # nothing played yet
    stop = threading.Event()
    stop.set()
    messages = [RecordedMessage("status", 10.0, "boat/b1/status", encode(status())),
                RecordedMessage("status", 60.0, "boat/b1/status", encode(status(t=2.0)))]  # fmt: skip
    assert replayer.run(messages, stop) == 1  # the first is due at once, the second never waited for
    replies = querier.get(KEYS.mission("b1"))
    assert [r.payload for r in replies] == [encode(m1)]
    replayer.finish()
    assert [r.payload for r in querier.get(KEYS.all_boats("mission"))] == [encode(m2)]
