"""The simulator with real processes: a Zenoh router, ``sailfleet sim`` at high speed, ``sailfleet boat``.

Scenario deploy/scenarios/three_boats.toml: three boats on short first legs (beam reach, broad reach, upwind).
"""

from __future__ import annotations

import json
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path

from common.keys import KeySpace
from common.messages import BoatStatus, SimTruth, decode
from services.bus.base import Sample
from services.bus.zenoh_bus import ZenohBus
from tests.integration.conftest import RouterProcess, ServiceProcess, wait_for

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = str(ROOT / "deploy" / "scenarios" / "three_boats.toml")
BOATS = ("reach", "run", "beat")
KEYS = KeySpace()
SPEED = "25"


class Watcher:
    """Collects statuses, truth and AIS from the bus (callbacks on Zenoh threads)."""

    def __init__(self, bus: ZenohBus) -> None:
        self.lock = threading.Lock()
        self.status: dict[str, BoatStatus] = {}
        self.status_rx: list[tuple[float, BoatStatus]] = []
        self.truth: list[tuple[float, SimTruth]] = []
        self.ais_lines = 0
        bus.subscribe(KEYS.all_boats("status"), self._on_status)
        bus.subscribe(KEYS.truth(), self._on_truth)
        bus.subscribe(KEYS.all_ais(), self._on_ais)

    def _on_status(self, sample: Sample) -> None:
        s = decode(BoatStatus, sample.payload)
        with self.lock:
            self.status[s.boat_id] = s
            self.status_rx.append((time.monotonic(), s))

    def _on_truth(self, sample: Sample) -> None:
        t = decode(SimTruth, sample.payload)
        with self.lock:
            self.truth.append((time.monotonic(), t))

    def _on_ais(self, sample: Sample) -> None:
        with self.lock:
            self.ais_lines += len(sample.payload.splitlines())

    def legs(self) -> dict[str, int]:
        with self.lock:
            return {b: (99 if s.mode == "done" else s.leg_index) for b, s in self.status.items()}


def _start_fleet(
    router: RouterProcess, start_service: Callable[..., ServiceProcess], *sim_args: str
) -> tuple[list[ServiceProcess], ServiceProcess]:
    boats = [
        start_service("services.boat", "--id", b, "--scenario", SCENARIO, "--connect", router.endpoint) for b in BOATS
    ]
    sim = start_service(
        "services.sim",
        "--scenario",
        SCENARIO,
        "--speed",
        SPEED,
        "--connect",
        router.endpoint,
        "--progress-s",
        "1",
        *sim_args,
    )
    return boats, sim


def test_three_boats_first_legs_through_a_router_restart(
    router: RouterProcess, start_service: Callable[..., ServiceProcess], zenoh_bus: Callable[[], ZenohBus]
) -> None:
    """Real processes: every boat completes its first leg, and the router is killed and restarted mid-run."""
    watcher = Watcher(zenoh_bus())
    boats, sim = _start_fleet(router, start_service, "--duration", "3000")
    wait_for(lambda: len(watcher.legs()) == 3, timeout_s=30.0, what="statuses of every boat")
    with watcher.lock:
        t_before = max(s.t for s in watcher.status.values())
    router.kill()
    killed_at = time.monotonic()
    router.start()
    restarted_at = time.monotonic()

    def resumed() -> float | None:
        with watcher.lock:
            for rx, truth in watcher.truth:
                if rx > restarted_at and truth.t > t_before and all(b.command == "fresh" for b in truth.boats):
                    return rx
        return None

    def statuses_resumed() -> float | None:
        with watcher.lock:
            after = {s.boat_id for rx, s in watcher.status_rx if rx > restarted_at and s.t > t_before}
            if after == set(BOATS):
                return max(rx for rx, s in watcher.status_rx if rx > restarted_at)
        return None

    loop_at = wait_for(resumed, timeout_s=20.0, what="sensor->command loop resumed after the restart")
    status_at = wait_for(statuses_resumed, timeout_s=20.0, what="statuses of every boat after the restart")
    assert loop_at is not None
    assert status_at is not None
    loop_s = loop_at - restarted_at
    status_s = status_at - restarted_at
    print(
        f"\nrouter restart: down {restarted_at - killed_at:.2f} s; loop (frames in, fresh commands out) resumed "
        f"{loop_s:.2f} s after the router was back, statuses of all boats {status_s:.2f} s (target 2 s)"
    )
    # Target 2 s; 6 s bound here because the truth is a 1 s (simulated) sample on a shared 2-core machine.
    assert loop_s < 6.0
    assert sim.running
    assert all(b.running for b in boats)

    wait_for(
        lambda: len(lg := watcher.legs()) == 3 and min(lg.values()) >= 1,
        timeout_s=45.0,
        what="every boat past its first leg",
    )
    with watcher.lock:
        truths = [t for _, t in watcher.truth]
        ais_lines = watcher.ais_lines
    assert ais_lines > 0
    last = truths[-1]
    assert [b.boat_id for b in last.boats] == list(BOATS)
    assert all(b.command == "fresh" for b in last.boats), last.boats
    assert len(last.traffic) == 3
    ts = [t.t for t in truths]
    assert ts == sorted(ts)  # once per simulated second, in order
    assert sim.stop(signal.SIGINT) == 0
    assert any("real-time factor" in line for line in sim.lines)
    assert "Traceback" not in sim.output()
    for boat in boats:
        assert boat.stop(signal.SIGTERM) == 0


def test_bad_input_on_the_command_keys_is_counted(
    router: RouterProcess, start_service: Callable[..., ServiceProcess], zenoh_bus: Callable[[], ZenohBus]
) -> None:
    bus = zenoh_bus()
    watcher = Watcher(bus)
    sim = start_service(
        "services.sim", "--scenario", SCENARIO, "--speed", "10", "--duration", "40", "--connect", router.endpoint
    )
    wait_for(lambda: watcher.truth, timeout_s=15.0, what="the simulator's first truth")
    good = {"boat_id": "reach", "t": 1.0, "rudder_rad": 0.1, "sail_max_rad": 0.5, "mode": "follow"}
    bad: list[tuple[str, bytes]] = [
        ("reach", b"\xff\xfe not json"),
        ("reach", b'{"boat_id": "reach", "t": 1.0, "rudder_rad": NaN, "sail_max_rad": 0.5, "mode": "follow"}'),
        ("reach", json.dumps({**good, "rudder_rad": 10.0}).encode()),
        ("reach", json.dumps({**good, "sail_max_rad": -1}).encode()),
        ("reach", json.dumps({**good, "mode": 3}).encode()),
        ("reach", json.dumps({**good, "boat_id": "beat"}).encode()),
        ("ghost", json.dumps({**good, "boat_id": "ghost"}).encode()),
        ("reach", b"[]" * 40_000),
    ]
    for boat_id, payload in bad:
        bus.publish(KEYS.command(boat_id), payload)
    # The simulator keeps running: truth keeps coming, and the fail-safe is applied (no valid command).
    n0 = len(watcher.truth)
    wait_for(lambda: len(watcher.truth) >= n0 + 3, timeout_s=10.0, what="truth after the bad input")
    assert watcher.truth[-1][1].boats[0].command == "none"
    bus.publish(KEYS.command("reach"), json.dumps(good).encode())
    wait_for(
        lambda: watcher.truth[-1][1].boats[0].command == "fresh" and watcher.truth[-1][1].boats[0].rudder_rad == 0.1,
        timeout_s=10.0,
        what="the good command applied",
    )
    assert sim.stop(signal.SIGTERM) == 0
    out = sim.output()
    assert "bad ActuatorCommand" in out
    assert "command boat_id mismatch" in out
    # The simulator subscribes to its own boats' command keys only: another simulator's boat is not bad input.
    assert "command for unknown boat" not in out
    assert "Traceback" not in out
