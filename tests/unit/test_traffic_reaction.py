"""The proofs' reaction time follows the pace of the time base (docs/traffic.md §2.3): ``reaction_s`` is at least
the configured 10 s and at least the observed rate times ``--wall-latency-s``, so that a verdict taken a wall
second after its ``t`` in a 20x simulation is still within the proof's premise. On the fake bus with a
hand-driven wall clock."""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from dataclasses import replace
from fractions import Fraction

import pytest
from hypothesis import given
from hypothesis import strategies as st

from common.errors import MessageError
from common.messages import SafetyVerdict, TrafficHealth, decode, encode
from common.traffic import CycleResult, EngineParams, TrafficEngine
from common.traffic.timebase import REACTION_SHRINK, reaction_time_s
from services import runtime
from services.bus.fake import FakeNetwork
from services.traffic.service import (
    LATE_FRACTION,
    WALL_LATENCY_S,
    TrafficService,
)
from tests.unit.test_traffic_engine import ais, mission, status
from tests.unit.test_traffic_late import Cpu, Paused
from tests.unit.test_traffic_service import KEYS, Fleet, Wall

# ------------------------------------------------------------------------------------------ the rule itself


def test_the_reaction_time_is_the_configured_one_until_the_rate_needs_more() -> None:
    assert WALL_LATENCY_S == 1.0
    assert reaction_time_s(10.0, 1.0, 1.0) == 10.0  # at sea: the time base is UNIX time
    assert reaction_time_s(10.0, 9.0, 1.0) == 10.0
    assert reaction_time_s(10.0, 20.0, 1.0) == 22.0  # 20 s needed, 10 % headroom
    assert reaction_time_s(10.0, 20.0, 0.0) == 10.0  # --wall-latency-s 0: the configured time only
    assert reaction_time_s(10.0, 30.0, 2.5) == 83.0


def test_the_reaction_time_keeps_its_value_through_the_rates_jitter_and_follows_its_changes() -> None:
    r = reaction_time_s(10.0, 20.0, 1.0)
    for rate in (19.2, 20.7, 21.9, 18.0):  # still covered, and not far below: kept
        assert reaction_time_s(10.0, rate, 1.0, r) == r
    assert reaction_time_s(10.0, 22.5, 1.0, r) == 25.0  # needs more: grows at once
    assert reaction_time_s(10.0, 17.0, 1.0, r) == r  # 19 s with the headroom: not far enough below
    assert reaction_time_s(10.0, 15.0, 1.0, r) == 17.0  # below REACTION_SHRINK of it: follows the rate down
    assert 17.0 < REACTION_SHRINK * r < 19.0
    assert reaction_time_s(10.0, 1.0, 1.0, r) == 10.0  # back to real time


@given(
    base=st.floats(0.0, 100.0),
    rate=st.floats(0.0, 1e4),
    latency=st.floats(0.0, 60.0),
    current=st.none() | st.floats(0.0, 1e6),
)
def test_the_reaction_time_covers_the_exact_need(
    base: float, rate: float, latency: float, current: float | None
) -> None:
    """Never below the configured time, nor below rate x latency in exact arithmetic (the premise it is for)."""
    r = reaction_time_s(base, rate, latency, current)
    assert Fraction(r) >= Fraction(base)
    assert Fraction(r) >= Fraction(rate) * Fraction(latency)


# ------------------------------------------------------------------------------------------ on the service


class Recording(TrafficEngine):
    """An engine that records the reaction time of each cycle it runs."""

    def __init__(self, params: EngineParams) -> None:
        super().__init__(params)
        self.reactions: list[float] = []

    def cycle(self, t_s: float, *, cancelled: Callable[[], bool] = lambda: False) -> CycleResult:
        self.reactions.append(self.params.reaction_s)
        return super().cycle(t_s, cancelled=cancelled)


@pytest.fixture
def net() -> FakeNetwork:
    return FakeNetwork()


def _health(net: FakeNetwork, svc: TrafficService) -> TrafficHealth:
    got: list[TrafficHealth] = []
    net.connect().subscribe(KEYS.traffic_health("s0"), lambda s: got.append(decode(TrafficHealth, s.payload)))
    svc.publish_health()
    return got[-1]


def test_the_engines_reaction_time_follows_the_observed_rate(
    net: FakeNetwork, caplog: pytest.LogCaptureFixture
) -> None:
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    base = EngineParams(heard_s=0.0)
    engine = Recording(base)
    svc = TrafficService(net.connect(), KEYS, engine, runtime.Counters(), service_id="s0", wall=wall, warmup_s=0.0)
    svc.start()
    t = 0.0
    paces: list[float] = []

    def sail(rate: float, seconds: float) -> None:
        """Statuses every 10 s of the time base at ``rate`` time base seconds per wall second."""
        nonlocal t
        end = t + seconds
        while t < end:
            fleet.report(t)
            if svc.step() is not None:
                paces.append(svc.pace())
            t += 10.0
            wall.now += 10.0 / rate

    with caplog.at_level(logging.INFO, logger="services.traffic"):
        sail(1.0, 130.0)  # at sea, or a simulation at 1x
        assert engine.reactions == [10.0, 10.0, 10.0]
        assert _health(net, svc).reaction_s == 10.0
        sail(20.0, 1200.0)  # the pace over the last 30 wall s is 20x after 600 s of the time base
        assert svc.pace() == pytest.approx(20.0)
        assert engine.reactions[-1] == svc.reaction_s == 22.0  # a wall second, with the headroom
        assert _health(net, svc).reaction_s == 22.0
        sail(1.0, 60.0)
        assert engine.reactions[-1] == 22.0  # held: a dip of the pace is usually followed by its catching up
        sail(1.0, 300.0)
    assert engine.reactions[-1] == 10.0
    # Every cycle's premise covered the wall latency at the pace measured when it ran.
    assert all(r >= max(10.0, pace * WALL_LATENCY_S) for r, pace in zip(engine.reactions, paces, strict=True))
    assert engine.params == base  # nothing else of the configuration changed
    assert svc.reaction_widened >= 1
    changes = [r.getMessage() for r in caplog.records if "reaction time of the proofs" in r.getMessage()]
    distinct = sum(a != b for a, b in zip(engine.reactions, engine.reactions[1:], strict=False))
    assert len(changes) == distinct  # once per change, not once per cycle
    assert all(r.levelno == logging.INFO for r in caplog.records if "reaction time of the proofs" in r.getMessage())
    assert "-> 10 s of the time base" in changes[-1]


def test_a_burst_of_late_statuses_does_not_move_the_reaction_time(net: FakeNetwork) -> None:
    # A 20x fleet whose statuses stop for 2 wall s (the service or the boats got no CPU), then arrive together:
    # the clock's own rate, measured over half a second, swings; the pace over 10 wall s barely moves.
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    engine = Recording(EngineParams(heard_s=0.0))
    svc = TrafficService(net.connect(), KEYS, engine, runtime.Counters(), service_id="s0", wall=wall, warmup_s=0.0)
    svc.start()
    rates: list[float] = []
    t = 0.0
    for k in range(200):
        step = 0.5
        if k % 40 == 39:
            step = 2.0  # the gap
        elif k % 40 in (0, 1, 2) and k > 40:
            step = 0.05  # the burst: four statuses queued during the gap
        fleet.report(t)
        svc.step()
        rates.append(svc.clock.rate)
        t += 10.0
        wall.now += step
    assert max(rates[40:]) > 1.5 * min(rates[40:])  # the clock's rate swings
    assert set(engine.reactions[2:]) == {22.0}  # the proofs' reaction time does not
    assert svc.reaction_widened == 1


def test_the_wall_time_base_keeps_the_configured_reaction_time(net: FakeNetwork) -> None:
    unix = [1.7e9]
    fleet = Fleet(net, ["b1"])
    engine = Recording(EngineParams(heard_s=0.0))
    svc = TrafficService(
        net.connect(), KEYS, engine, runtime.Counters(), service_id="s0", wall=Wall(), unix=lambda: unix[0],
        time_base="wall", warmup_s=0.0, wall_latency_s=5.0,
    )  # fmt: skip
    svc.start()
    fleet.report(unix[0])
    svc.step()
    assert engine.reactions == [10.0]


def _crossing(net: FakeNetwork, rate: float, **options: object) -> tuple[SafetyVerdict, TrafficService]:
    """b1 at x = 0 on its line East at 4 m/s in a 5 m/s northerly; a ship from 1.5 km South at 5 m/s crossing
    the line 500 m ahead. No evasions: what is proven is the anchor, which the boat reaches after the reaction
    time, still sailing toward the ship's track. Statuses every 10 s of the time base at ``rate``."""
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    fleet.missions["b1"] = mission("b1", ((0.0, 0.0), (6000.0, 0.0)))
    params = EngineParams(heard_s=0.0, evade=False, prefer_evasion=False)
    svc = TrafficService(
        net.connect(), KEYS, TrafficEngine(params), runtime.Counters(), service_id="s0", wall=wall,
        warmup_s=20.0, **options,  # type: ignore[arg-type]
    )  # fmt: skip
    svc.start()
    for t in (80.0, 90.0, 100.0):  # the first cycle comes at t = 100, the warmup after the first status
        st = status(t, 4.0 * (t - 100.0), 0.0, wind_from_deg=0.0, wind_speed_mps=5.0)
        fleet.bus.publish(KEYS.status("b1"), encode(st))
        if t == 100.0:
            ship = ais(228000005, 500.0, -1500.0, 0.0, 5.0, t)
            fleet.bus.publish(KEYS.ais_nmea("rx1"), ship.encode(), encoding="text/plain")
        svc.step()
        wall.now += 10.0 / rate
    (v,) = fleet.verdicts["b1"]
    assert v.t == 100.0
    assert v.threats == (228000005,)
    return v, svc


def test_a_fast_time_base_widens_the_proofs(net: FakeNetwork) -> None:
    # At 1x the anchor reached within 10 s is proven clear of the ship's track.
    v, svc = _crossing(net, 1.0)
    assert svc.reaction_s == 10.0
    assert (v.action, v.proven_safe) == ("anchor", True)
    # At 20x a wall second is 20 s of the time base: the boat may sail on 12 s more toward the ship before it
    # acts, and that anchor is not proven.
    v, svc = _crossing(FakeNetwork(), 20.0)
    assert svc.clock.rate == pytest.approx(20.0)
    assert svc.reaction_s == 22.0
    assert not v.proven_safe
    assert svc.counters.get("verdict late") == 0  # published on time: it is the premise that changed
    # Without the wall latency (--wall-latency-s 0) the same cycle at 20x is proven on the configured 10 s.
    v, svc = _crossing(FakeNetwork(), 20.0, wall_latency_s=0.0)
    assert svc.reaction_s == 10.0
    assert (v.action, v.proven_safe) == ("anchor", True)


@pytest.mark.parametrize(("wall_latency_s", "late"), [(WALL_LATENCY_S, False), (0.0, True)])
def test_the_late_guard_uses_the_reaction_time_of_the_proofs(
    net: FakeNetwork, wall_latency_s: float, late: bool
) -> None:
    # 0.4 wall s without CPU after the cycle at 20x: 8 s of the time base. Within half of the 22 s the proofs
    # assumed at that rate; beyond half of the configured 10 s.
    wall, cpu = Wall(), Cpu()
    fleet = Fleet(net, ["b1"])
    engine = Paused(EngineParams(heard_s=0.0), wall, cpu, [0.4])
    svc = TrafficService(
        net.connect(), KEYS, engine, runtime.Counters(), service_id="s0", wall=wall, warmup_s=5.0, cpu=cpu,
        wall_latency_s=wall_latency_s,
    )  # fmt: skip
    svc.start()
    for k in range(2):
        fleet.report(10.0 * k)
        svc.step()
        wall.now += 0.5
    assert svc.last_delay_s is not None
    assert svc.last_delay_s <= LATE_FRACTION * svc.reaction_s
    assert svc.counters.get("verdict late") == int(late)
    assert len(engine.runs) == 1 + int(late)  # late: run again at the current time
    assert fleet.verdicts["b1"][-1].proven_safe


def test_a_restarted_time_base_starts_a_fresh_engine_and_keeps_the_reaction_time(net: FakeNetwork) -> None:
    wall = Wall()
    fleet = Fleet(net, ["b1"])
    base = EngineParams(heard_s=0.0)
    engine = TrafficEngine(base)
    svc = TrafficService(net.connect(), KEYS, engine, runtime.Counters(), service_id="s0", wall=wall, warmup_s=0.0)
    svc.start()
    for k in range(16):  # cycles at t = 0 (the rate not measured yet), 60 and 120 (20x)
        fleet.report(10.0 * k)
        svc.step()
        wall.now += 0.5
    assert svc.engine.params.reaction_s == 22.0
    # The simulation restarts: the one boat's statuses go back to t = 0 (the second one restarts the time base).
    for k in range(2):
        fleet.report(10.0 * k)
        svc.step()
        wall.now += 0.5
    assert svc.counters.get("time base restarted") == 1
    # A fresh engine (the first cycle of the new run came at once, warmup 0) on the configured parameters and
    # the reaction time in use: the new run's rate is not measured yet, and a restarted simulation usually
    # keeps its pace.
    assert svc.engine is not engine
    assert svc.engine.params == replace(base, reaction_s=22.0)


def test_health_without_the_reaction_time_still_decodes() -> None:
    h = TrafficHealth(
        service_id="s0", t=1.0, wall_t=2.0, time_base="observed", period_s=60.0, cycles=1, failed_cycles=0,
        last_cycle_t=1.0, last_cycle_wall_t=2.0, last_cycle_ms=3.0, boats=1, boats_without_verdict=0,
        boats_without_wind=0, contacts=0, stale_contacts=0, counters={}, reaction_s=22.0,
    )  # fmt: skip
    old = json.loads(encode(h))
    del old["reaction_s"]
    assert decode(TrafficHealth, json.dumps(old).encode()).reaction_s is None
    assert decode(TrafficHealth, encode(h)) == h
    with pytest.raises(MessageError, match="reaction_s"):
        decode(TrafficHealth, encode(h).replace(b'"reaction_s":22.0', b'"reaction_s":-1.0'))
