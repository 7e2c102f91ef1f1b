"""The monitor shows each traffic service's health (traffic/health/{id}): state, JSON, counting, the page."""

from __future__ import annotations

import json
import logging
from pathlib import Path

from common.keys import KeySpace
from common.messages import TrafficHealth, encode
from common.traffic import EngineParams, TrafficEngine
from services import runtime
from services.bus.fake import FakeNetwork
from services.monitor.service import MonitorService
from services.monitor.state import FleetState
from services.monitor.web import MonitorHttpServer
from services.traffic.service import TrafficService
from tests.unit.test_monitor_web import _get
from tests.unit.test_traffic_service import Fleet, Wall

KEYS = KeySpace("test")
STATIC = Path(__file__).resolve().parents[2] / "services" / "monitor" / "static"


def health(service_id: str = "shore1", *, cycles: int = 3, without_verdict: int = 0, t: float = 120.0) -> TrafficHealth:
    return TrafficHealth(
        service_id=service_id, t=t, wall_t=1.7e9, time_base="observed", period_s=60.0, cycles=cycles,
        failed_cycles=0, last_cycle_t=t, last_cycle_wall_t=1.7e9, last_cycle_ms=12.5, boats=2,
        boats_without_verdict=without_verdict, boats_without_wind=1, contacts=4, stale_contacts=1,
        counters={"bad BoatStatus": 2},
    )  # fmt: skip


def _monitor(net: FakeNetwork) -> tuple[MonitorService, FleetState]:
    state = FleetState()
    service = MonitorService(
        net.connect(), KEYS, state, runtime.Counters(logging.getLogger("test")), clock=lambda: 1.7e9 + 1.0
    )
    service.start()
    return service, state


def test_the_traffic_services_health_reaches_the_state() -> None:
    net = FakeNetwork()
    monitor, state = _monitor(net)
    wall = Wall()
    fleet = Fleet(net, ["b1", "b2"])
    traffic = TrafficService(
        net.connect(), KEYS, TrafficEngine(EngineParams(period_s=10.0, horizon_s=600.0)), runtime.Counters(),
        service_id="shore1", wall=wall, warmup_s=0.0,
    )  # fmt: skip
    traffic.start()
    for k in range(25):
        fleet.report(100.0 + k)
        wall.now += 1.0
        traffic.step()
    shown = state.snapshot()["traffic_health"]
    assert list(shown) == ["shore1"]
    h = shown["shore1"]
    assert (h["cycles"], h["boats"], h["boats_without_verdict"], h["boats_without_wind"]) == (3, 2, 0, 2)
    assert h["rx_s"] == 1.7e9 + 1.0
    assert state.traffic_health() == shown
    assert monitor.counters.total == 0


def test_a_newer_health_replaces_the_older_one_per_service() -> None:
    net = FakeNetwork()
    _, state = _monitor(net)
    pub = net.connect()
    pub.publish(KEYS.traffic_health("a"), encode(health("a", cycles=1)))
    pub.publish(KEYS.traffic_health("a"), encode(health("a", cycles=2)))
    pub.publish(KEYS.traffic_health("b"), encode(health("b", cycles=7)))
    assert {k: v["cycles"] for k, v in state.traffic_health().items()} == {"a": 2, "b": 7}


def test_bad_health_is_counted_never_raised() -> None:
    net = FakeNetwork()
    monitor, state = _monitor(net)
    pub = net.connect()
    pub.publish(KEYS.traffic_health("a"), b"{not json")
    pub.publish(KEYS.traffic_health("a"), encode(health("b")))
    pub.publish(KEYS.traffic_health("a"), json.dumps({**health("a").model_dump(), "cycles": -1}).encode())
    assert monitor.counters.get("bad TrafficHealth") == 2
    assert monitor.counters.get("TrafficHealth service_id mismatch") == 1
    assert state.traffic_health() == {}
    assert state.version == 0


def test_the_health_is_in_the_json_and_has_a_panel_on_the_page() -> None:
    state = FleetState()
    state.on_health(health("shore1", without_verdict=1), 5.0)
    server = MonitorHttpServer(state, "127.0.0.1", 0, config={"tile_url": None})
    server.start()
    try:
        data = json.loads(_get(server, "/api/state")[2])
    finally:
        server.close()
    assert data["traffic_health"]["shore1"]["boats_without_verdict"] == 1
    assert data["traffic_health"]["shore1"]["counters"] == {"bad BoatStatus": 2}
    assert '<ul id="health">' in (STATIC / "index.html").read_text()
    assert "s.traffic_health" in (STATIC / "app.js").read_text()
