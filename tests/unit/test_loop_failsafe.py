"""Fail-safe loops: in the boat, sim and monitor services an exception raised while processing one
input (a handler bug, a decoding surprise) is counted (``internal error in ...``), logged and survived; the next
input is processed as usual. Each failure is injected into the real service on the in-memory bus."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from common.boat.node import BoatNode, NodeConfig
from common.keys import KeySpace
from common.messages import ActuatorCommand, BoatStatus, decode, encode
from common.scenario import parse_scenario
from common.simcore import CoreOptions, SimCore
from services import runtime
from services.boat.service import BoatService
from services.bus.base import Sample
from services.bus.fake import FakeNetwork
from services.monitor.service import MonitorService
from services.monitor.state import FleetState
from services.sim.service import SimService
from tests.unit import test_monitor_state as mon
from tests.unit.test_boat_node import LEGS_M, frame, mission, verdict
from tests.unit.test_sim_core import SCENARIO, StubModel

KEYS = KeySpace()


def fail_once(real: Callable[..., Any], error: BaseException) -> Callable[..., Any]:
    """``real``, except that its first call raises ``error``."""
    calls = [0]

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        calls[0] += 1
        if calls[0] == 1:
            raise error
        return real(*args, **kwargs)

    return wrapper


# -- boat ---------------------------------------------------------------------------------------------------
@pytest.fixture(params=[False, True], ids=["callback", "conflate"])
def boats(request: pytest.FixtureRequest) -> Iterator[tuple[BoatService, Any, list[ActuatorCommand]]]:
    net = FakeNetwork()
    with net.connect() as bus, net.connect() as shore:
        counters = runtime.Counters(log_interval_s=0.0)
        nodes = [BoatNode(NodeConfig(boat_id=i), mission(LEGS_M, boat_id=i)) for i in ("b1", "b2")]
        service = BoatService(bus, KEYS, nodes, counters, progress_period_s=0, conflate=request.param)
        service.start()
        got: list[ActuatorCommand] = []
        shore.subscribe(KEYS.all_boats("command"), lambda s: got.append(decode(ActuatorCommand, s.payload)))
        yield service, shore, got
        service.close()


def _steer_all(service: BoatService) -> None:
    if service.conflate:
        service.process_pending()


def test_boat_survives_a_frame_whose_handling_raises(boats: Any) -> None:
    service, shore, got = boats
    node = service.nodes["b1"]
    node.on_sensors = fail_once(node.on_sensors, ZeroDivisionError("injected"))
    shore.publish(KEYS.sensors("b1"), encode(frame(1.0, 0.0, 10.0, boat_id="b1")))
    shore.publish(KEYS.sensors("b2"), encode(frame(1.0, 0.0, 10.0, boat_id="b2")))
    _steer_all(service)
    assert service.counters.get("internal error in the sensors handler") == 1
    assert [(c.boat_id, c.t) for c in got] == [("b2", 1.0)]  # the other boat of the batch was steered
    shore.publish(KEYS.sensors("b1"), encode(frame(2.0, 0.0, 20.0, boat_id="b1")))
    _steer_all(service)
    assert [(c.boat_id, c.t) for c in got] == [("b2", 1.0), ("b1", 2.0)]  # and b1's next frame too


def test_boat_survives_mission_verdict_and_query_handlers_that_raise(boats: Any) -> None:
    service, shore, got = boats
    node = service.nodes["b1"]
    node.on_mission = fail_once(node.on_mission, KeyError("injected"))
    node.on_verdict = fail_once(node.on_verdict, UnicodeDecodeError("utf-8", b"\xff", 0, 1, "injected"))
    node.current_status = fail_once(node.current_status, OverflowError("injected"))
    new = mission([(0.0, 0.0), (100.0, 0.0)], mission_id="m-new", boat_id="b1")
    shore.publish(KEYS.mission("b1"), encode(new))
    shore.publish(KEYS.safety("b1"), encode(verdict(0.0, "normal", boat_id="b1")))
    assert shore.get(KEYS.status("b1")) == []  # the query failed: no answer, the queryable stays declared
    counts = service.counters.snapshot()
    assert counts["internal error in the mission handler"] == 1
    assert counts["internal error in the safety handler"] == 1
    assert counts["internal error in the status query handler"] == 1
    shore.publish(KEYS.mission("b1"), encode(new))
    assert service.nodes["b1"].mission == new
    shore.publish(KEYS.sensors("b1"), encode(frame(3.0, 0.0, 10.0, boat_id="b1")))
    _steer_all(service)
    assert got[-1].t == 3.0
    replies = shore.get(KEYS.status("b1"))
    assert decode(BoatStatus, replies[0].payload).t == 3.0


def test_boat_tick_and_main_loop_survive(boats: Any) -> None:
    service = boats[0]
    node = service.nodes["b1"]
    node.tick = fail_once(node.tick, RuntimeError("injected"))
    service.tick(10.0)  # no exception
    assert service.counters.get("internal error in the tick") == 1
    # The main loop itself: run() goes on after a tick that raises as a whole, until stopped.
    stop = threading.Event()
    ticks = [0]
    real_tick = service.tick

    def tick(now_s: float | None = None) -> None:
        ticks[0] += 1
        if ticks[0] == 1:
            raise RuntimeError("injected")
        if ticks[0] == 3:
            stop.set()
        real_tick(now_s)

    service.tick = tick
    runner = threading.Thread(target=service.run, args=(stop,), kwargs={"tick_s": 0.001})
    runner.start()
    runner.join(20)
    assert not runner.is_alive()
    assert ticks[0] >= 3
    assert service.counters.get("internal error in the main loop") == 1


def test_boat_conflate_worker_survives_a_batch_that_raises() -> None:
    net = FakeNetwork()
    with net.connect() as bus, net.connect() as shore:
        counters = runtime.Counters(log_interval_s=0.0)
        service = BoatService(bus, KEYS, [BoatNode(NodeConfig(boat_id="b1"), mission(LEGS_M))], counters,
                              progress_period_s=0, conflate=True)  # fmt: skip
        service.start()
        steered = threading.Event()
        shore.subscribe(KEYS.command("b1"), lambda s: steered.set())
        service.process_pending = fail_once(service.process_pending, MemoryError("injected"))  # type: ignore[method-assign]
        stop = threading.Event()
        worker = threading.Thread(target=service.run_worker, args=(stop,))
        worker.start()
        try:
            for t in range(1, 200):  # until the worker, past its failed batch, steers one
                shore.publish(KEYS.sensors("b1"), encode(frame(float(t), 0.0, 10.0)))
                if steered.wait(0.05):
                    break
            assert steered.is_set()
        finally:
            stop.set()
            worker.join(10)
        assert counters.get("internal error in the conflate worker") == 1
        service.close()


# -- sim ----------------------------------------------------------------------------------------------------
def _sim(duration_s: float) -> tuple[SimService, list[StubModel], FakeNetwork]:
    models: list[StubModel] = []

    def factory(*args: Any) -> StubModel:
        models.append(StubModel(*args))
        return models[0]

    counters = runtime.Counters(log_interval_s=0.0)
    core = SimCore(parse_scenario(SCENARIO), options=CoreOptions(speed=1e9), counters=counters, model_factory=factory)
    net = FakeNetwork()
    service = SimService(
        core, net.connect(), KEYS, speed=float("inf"), duration_s=duration_s, counters=counters, stop=threading.Event()
    )
    service.subscribe_commands()
    return service, models, net


def _command(boat_id: str, rudder_rad: float) -> bytes:
    return encode(ActuatorCommand(boat_id=boat_id, t=0.0, rudder_rad=rudder_rad, sail_max_rad=0.4, mode="follow"))


def test_sim_survives_a_command_whose_handling_raises() -> None:
    service, models, net = _sim(1.0)
    boat = net.connect()
    service.core.on_command = fail_once(service.core.on_command, ValueError("injected"))  # type: ignore[method-assign]
    boat.publish(KEYS.command("a"), _command("a", 0.3))  # the first command handled raises
    boat.publish(KEYS.command("b"), _command("b", 0.2))  # the next one, in the same batch, is applied
    summary = service.run()
    assert summary.ticks == 10
    assert service.counters.get("internal error in the command handler") == 1
    assert models[0].rudder[-1] == [0.0, 0.2]
    # The callback path (boat/*/command subscribers) is as safe.
    service.core.on_command = fail_once(service.core.on_command, ValueError("injected"))  # type: ignore[method-assign]
    service.on_command(Sample(key=KEYS.command("a"), payload=_command("a", 0.1)))
    assert service.counters.get("internal error in the command handler") == 2


def test_sim_survives_ticks_and_publications_that_raise() -> None:
    service, _, net = _sim(2.0)
    frames: list[Sample] = []
    net.connect().subscribe(KEYS.all_boats("sensors"), frames.append)
    service.core.tick = fail_once(service.core.tick, ArithmeticError("injected"))  # type: ignore[method-assign]
    service.publish_frames = fail_once(service.publish_frames, TypeError("injected"))  # type: ignore[method-assign]
    summary = service.run()
    assert summary.ticks == 20  # the failed tick counts as one: the schedule goes on
    counts = service.counters.snapshot()
    assert counts["internal error in the simulation tick"] == 1
    assert counts["internal error in publishing a tick"] == 1
    assert len(frames) == 2 * 18  # two boats, every tick but the two that failed


# -- monitor ------------------------------------------------------------------------------------------------
def _monitor(net: FakeNetwork) -> tuple[MonitorService, FleetState]:
    state = FleetState()
    service = MonitorService(net.connect(), KEYS, state, runtime.Counters(logging.getLogger("test"), log_interval_s=0))
    service.start()
    return service, state


def test_monitor_survives_handlers_that_raise() -> None:
    net = FakeNetwork()
    service, state = _monitor(net)
    pub = net.connect()
    state.on_status = fail_once(state.on_status, RuntimeError("injected"))  # type: ignore[method-assign]
    state.on_alive = fail_once(state.on_alive, RuntimeError("injected"))  # type: ignore[method-assign]
    state.on_contacts = fail_once(state.on_contacts, RuntimeError("injected"))  # type: ignore[method-assign]
    pub.publish(KEYS.status("b1"), encode(mon.status(t=1.0)))
    pub.publish(KEYS.status("b1"), encode(mon.status(t=2.0)))
    pub.publish(KEYS.contacts(), encode(mon.snapshot()))
    pub.publish(KEYS.contacts(), encode(mon.snapshot()))
    pub.declare_token(KEYS.alive("traffic", "shore1"))
    pub.declare_token(KEYS.alive("traffic", "shore2"))
    counts = service.counters.snapshot()
    assert counts["internal error in the status handler"] == 1
    assert counts["internal error in the contacts handler"] == 1
    assert counts["internal error in the liveliness handler"] == 1
    assert state.received["status"] == 1
    assert state.received["contacts"] == 1
    assert [s["key"] for s in state.services()] == [KEYS.alive("traffic", "shore2")]
    service.close()


def test_monitor_mission_queries_survive_and_stop_between_boats() -> None:
    net = FakeNetwork()
    queried: list[str] = []
    boats = net.connect()

    def answer(query: Any) -> None:
        queried.append(query.key_expr)
        boat_id = query.key_expr.split("/")[-2]
        query.reply(KEYS.mission(boat_id), encode(mon.mission(boat_id, f"m-{boat_id}")))

    boats.declare_queryable(KEYS.all_boats("mission"), answer)
    service, state = _monitor(net)
    for boat_id in ("b1", "b2", "b3"):
        boats.publish(KEYS.status(boat_id), encode(mon.status(boat_id)))
    state.on_mission = fail_once(state.on_mission, RuntimeError("injected"))  # type: ignore[method-assign]
    stop = threading.Event()
    assert service.query_missing_missions(now_s=100.0, stop=stop) == 2  # b1's reply raised, b2's and b3's came
    assert service.counters.get("internal error in the mission handler") == 1
    assert state.boats_without_mission() == ["b1"]
    stop.set()  # stopping: the next round asks nobody (each query may wait for its timeout)
    queried.clear()
    assert service.query_missing_missions(now_s=200.0, stop=stop) == 0
    assert queried == []
    service.close()
