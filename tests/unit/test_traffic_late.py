"""Late verdicts (docs/traffic.md §2.3): a cycle whose verdicts would reach the boats later after their ``t`` than
the proofs assume (half of ``reaction_s``) is run again at the current time, or published unproven."""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import pytest

from common.boat.node import LATE_VERDICT_S
from common.errors import MessageError
from common.messages import TrafficHealth, decode, encode
from common.traffic import CycleResult, EngineParams, TrafficEngine
from services import runtime
from services.bus.fake import FakeNetwork
from services.traffic.service import LATE_FRACTION, MAX_LATE_RERUNS, TrafficService
from tests.unit.test_boat_node import Reports, frame, make_node, verdict
from tests.unit.test_traffic_service import KEYS, Fleet, Wall


class Cpu:
    """A hand-driven CPU clock (the service's ``cpu``)."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


class Paused(TrafficEngine):
    """An engine whose cycles are followed by ``pauses`` (wall seconds without CPU, one per cycle run) and cost
    ``cpu_s`` of CPU each: the loaded host of docs/decisions.md §2."""

    def __init__(self, params: EngineParams, wall: Wall, cpu: Cpu, pauses: list[float], cpu_s: float = 0.0) -> None:
        super().__init__(params)
        self.wall, self.cpu, self.pauses, self.cpu_s = wall, cpu, pauses, cpu_s
        self.runs: list[float] = []

    def cycle(self, t_s: float, *, cancelled: Callable[[], bool] = lambda: False) -> CycleResult:
        result = super().cycle(t_s, cancelled=cancelled)
        self.runs.append(result.stats.t_s)
        self.cpu.now += self.cpu_s
        self.wall.now += self.cpu_s + (self.pauses.pop(0) if self.pauses else 0.0)
        return result


@pytest.fixture
def net() -> FakeNetwork:
    return FakeNetwork()


def _service(net: FakeNetwork, pauses: list[float], cpu_s: float = 0.0) -> tuple[TrafficService, Paused, Fleet]:
    wall, cpu = Wall(), Cpu()
    fleet = Fleet(net, ["b1"])
    engine = Paused(EngineParams(heard_s=0.0), wall, cpu, pauses, cpu_s)
    svc = TrafficService(
        net.connect(), KEYS, engine, runtime.Counters(), service_id="s0", wall=wall, warmup_s=5.0, cpu=cpu
    )
    svc.start()
    # A 20x simulation: a status every 10 s of its time, half a wall second apart; the first cycle at t = 10.
    for k in range(2):
        fleet.report(10.0 * k)
        svc.step()
        wall.now += 0.5
    return svc, engine, fleet


def _health(net: FakeNetwork, svc: TrafficService) -> TrafficHealth:
    got: list[TrafficHealth] = []
    net.connect().subscribe(KEYS.traffic_health("s0"), lambda s: got.append(decode(TrafficHealth, s.payload)))
    svc.publish_health()
    return got[-1]


def test_a_cycle_on_time_is_published_as_proven(net: FakeNetwork) -> None:
    svc, engine, fleet = _service(net, pauses=[0.1])  # 2 s of the time base: within 5 s
    assert engine.runs == [10.0]
    (v,) = fleet.verdicts["b1"]
    assert v.proven_safe
    assert v.t == 10.0
    assert svc.counters.get("verdict late") == 0
    h = _health(net, svc)
    assert h.late_cycles == 0
    assert h.last_cycle_delay_s == pytest.approx(2.0)


def test_a_cycle_paused_before_publication_runs_again_at_the_current_time(net: FakeNetwork) -> None:
    # 1.5 wall s without CPU at 20x: 30 s of the time base, against the 5 s the proof leaves for it.
    svc, engine, fleet = _service(net, pauses=[1.5])
    assert svc.clock.rate == pytest.approx(20.0)
    assert engine.runs == [10.0, pytest.approx(40.0)]
    (v,) = fleet.verdicts["b1"]  # only the re-run's verdict went out
    assert v.proven_safe
    assert v.t == pytest.approx(40.0)
    assert svc.counters.get("verdict late") == 1
    assert svc.late_unproven == 0
    h = _health(net, svc)
    assert h.late_cycles == 1
    assert h.last_cycle_delay_s == pytest.approx(0.0)
    assert h.counters["verdict late"] == 1


def test_a_cycle_late_every_time_is_published_unproven(net: FakeNetwork) -> None:
    svc, engine, fleet = _service(net, pauses=[1.0] * 10)
    assert len(engine.runs) == 1 + MAX_LATE_RERUNS
    (v,) = fleet.verdicts["b1"]
    assert not v.proven_safe
    assert v.action == "normal"  # the action is kept: still the best advice there is
    assert v.t == engine.runs[-1]
    assert svc.counters.get("verdict late") == 1 + MAX_LATE_RERUNS
    assert svc.late_unproven == 1
    assert svc.last is not None
    assert svc.last.stats.unproven == 1
    # Late to the end again a period later: a host loaded for good; one run, not three, until one is on time.
    wall, t = engine.wall, engine.runs[-1]

    def next_period() -> None:
        nonlocal t
        for _ in range(30):  # a status every 10 s of the simulation until the next cycle (or 300 s)
            t += 10.0
            fleet.report(t)
            wall.now += 0.5
            if svc.step() is not None:
                return

    next_period()
    assert len(engine.runs) == 1 + MAX_LATE_RERUNS + 1
    assert [v.proven_safe for v in fleet.verdicts["b1"]] == [False, False]
    engine.pauses.clear()
    next_period()
    assert [v.proven_safe for v in fleet.verdicts["b1"]] == [False, False, True]
    assert len(engine.runs) == 1 + MAX_LATE_RERUNS + 2


def test_a_cycle_too_costly_to_be_on_time_is_not_run_again(net: FakeNetwork) -> None:
    # 1 s of CPU at 20x is 20 s of the time base: a re-run would be late too (the bound, half the reaction time
    # the proofs assumed at this rate, is 11 s).
    svc, engine, fleet = _service(net, pauses=[], cpu_s=1.0)
    bound = LATE_FRACTION * engine.params.reaction_s
    assert bound == LATE_FRACTION * svc.reaction_s == pytest.approx(11.0)
    assert bound < 1.0 * 20.0
    assert engine.runs == [10.0]
    (v,) = fleet.verdicts["b1"]
    assert not v.proven_safe
    assert svc.counters.get("verdict late") == 1


def test_the_wall_time_base_measures_the_delay_on_the_host_clock(net: FakeNetwork) -> None:
    unix = [1.7e9]
    fleet = Fleet(net, ["b1"])
    svc = TrafficService(
        net.connect(), KEYS, TrafficEngine(EngineParams(heard_s=0.0)), runtime.Counters(), service_id="s0",
        wall=Wall(), unix=lambda: unix[0], time_base="wall", warmup_s=0.0,
    )  # fmt: skip
    svc.start()
    fleet.report(unix[0])
    assert svc.delay_s(unix[0] - 7.0, 0.0, 0.0) == pytest.approx(7.0)
    svc.step()
    assert fleet.verdicts["b1"][0].proven_safe


def test_health_without_the_late_fields_still_decodes() -> None:
    h = TrafficHealth(
        service_id="s0", t=1.0, wall_t=2.0, time_base="observed", period_s=60.0, cycles=1, failed_cycles=0,
        last_cycle_t=1.0, last_cycle_wall_t=2.0, last_cycle_ms=3.0, boats=1, boats_without_verdict=0,
        boats_without_wind=0, contacts=0, stale_contacts=0, counters={}, late_cycles=2, last_cycle_delay_s=1.5,
    )  # fmt: skip
    old = json.loads(encode(h))
    del old["late_cycles"], old["last_cycle_delay_s"]
    back = decode(TrafficHealth, json.dumps(old).encode())
    assert back.late_cycles == 0
    assert back.last_cycle_delay_s is None
    assert decode(TrafficHealth, encode(h)) == h
    with pytest.raises(MessageError, match="last_cycle_delay_s"):
        decode(TrafficHealth, encode(h).replace(b'"last_cycle_delay_s":1.5', b'"last_cycle_delay_s":-1.0'))


def test_a_boat_reports_a_verdict_older_than_its_clock_by_more_than_reaction_s_and_obeys_it() -> None:
    reports = Reports()
    node = make_node(reports=reports)
    node.on_sensors(frame(100.0, 0.0, 10.0), now_s=0.0)
    node.on_verdict(verdict(100.0 - LATE_VERDICT_S, "normal"), now_s=0.0)  # just within
    assert reports.kinds == []
    node.on_verdict(verdict(100.0 - LATE_VERDICT_S - 1.0, "anchor", anchor_until=700.0), now_s=0.0)
    assert reports.kinds == ["old verdict"]  # older than the one it has: ignored as before
    node.on_sensors(frame(130.0, 0.0, 12.0), now_s=0.1)
    node.on_verdict(verdict(110.0, "anchor", anchor_until=700.0), now_s=0.1)
    assert reports.kinds == ["old verdict", "late verdict"]
    node.on_sensors(frame(131.0, 0.0, 12.0), now_s=0.2)
    assert node.mode == "anchor"  # obeyed: the newest verdict there is


def test_a_cycle_is_dated_after_the_mission_query_it_waited_for(net: FakeNetwork) -> None:
    # A boat whose mission is unknown: the query right before the cycle waits up to a wall second for
    # replies, 20 s of a 20x simulation. Dated before the query, every such cycle would be late.
    wall, cpu = Wall(), Cpu()
    fleet = Fleet(net, ["b1"])
    fleet.missions.clear()  # the boat's queryable answers nothing
    engine = Paused(EngineParams(heard_s=0.0), wall, cpu, [])
    svc = TrafficService(
        net.connect(), KEYS, engine, runtime.Counters(), service_id="s0", wall=wall, warmup_s=5.0, cpu=cpu
    )
    svc.start()
    real_get = svc.bus.get

    def slow_get(selector: str, **kw: Any) -> Any:
        wall.now += 1.0
        return real_get(selector, **kw)

    svc.bus.get = slow_get  # type: ignore[method-assign]
    for k in range(2):
        fleet.report(10.0 * k)
        svc.step()
        wall.now += 0.5
    # Dated at the status (t = 10) plus the wall second of the query at the observed rate.
    assert engine.runs == [pytest.approx(10.0 + svc.clock.rate * 1.0)]
    assert svc.clock.rate > 5.0
    assert svc.counters.get("verdict late") == 0
    assert fleet.verdicts["b1"][0].proven_safe
