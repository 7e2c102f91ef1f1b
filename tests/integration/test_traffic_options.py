"""``sailfleet traffic`` as a real process on a real router: a short period gives verdicts, its
health is published, and an option set that would silence it is refused at start."""

from __future__ import annotations

import itertools
import signal
import threading
import time
from collections.abc import Callable

from common.keys import KeySpace
from common.messages import SafetyVerdict, TrafficHealth, decode, encode
from services.bus.base import Sample
from services.bus.zenoh_bus import ZenohBus
from tests.integration.conftest import RouterProcess, ServiceProcess, wait_for
from tests.unit.test_traffic_engine import mission, status


class Boat:
    """One boat's side: a status every 0.5 s on UNIX time, its mission queryable; collects verdicts, health."""

    def __init__(self, bus: ZenohBus, keys: KeySpace) -> None:
        self.bus, self.keys = bus, keys
        self.verdicts: list[tuple[float, SafetyVerdict]] = []  # (wall time received, verdict)
        self.health: list[TrafficHealth] = []
        self.first_status_t: float | None = None  # UNIX time, the time base of the service here
        self._lock = threading.Lock()
        self._stop = threading.Event()
        bus.declare_queryable(keys.mission("b1"), lambda q: q.reply(keys.mission("b1"), encode(mission("b1"))))
        bus.subscribe(keys.safety("b1"), self._on_verdict)
        bus.subscribe(keys.all_traffic_health(), self._on_health)
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _on_verdict(self, sample: Sample) -> None:
        with self._lock:
            self.verdicts.append((time.monotonic(), decode(SafetyVerdict, sample.payload)))

    def _on_health(self, sample: Sample) -> None:
        with self._lock:
            self.health.append(decode(TrafficHealth, sample.payload))

    def _run(self) -> None:
        east = 0.0
        while not self._stop.wait(0.5):
            east += 1.0
            t = time.time()
            if self.first_status_t is None:
                self.first_status_t = t
            self.bus.publish(self.keys.status("b1"), encode(status(t, east, 0.0, sog=2.0)))

    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)

    def got(self) -> list[tuple[float, SafetyVerdict]]:
        with self._lock:
            return list(self.verdicts)

    def healths(self) -> list[TrafficHealth]:
        with self._lock:
            return list(self.health)


def test_a_two_second_period_gives_verdicts(
    router: RouterProcess, start_service: Callable[..., ServiceProcess], zenoh_bus: Callable[[], ZenohBus]
) -> None:
    # `--period-s 2` with the default `--warmup-s 5` (warmup > 2 periods): a scheduler that puts the first cycle
    # off by a period at every turn of the loop would never run it.
    keys = KeySpace("short")
    svc = start_service("services.traffic", "--connect", router.endpoint, "--prefix", "short", "--period-s", "2")
    svc.wait_for_line("traffic service .* up: period 2 s", timeout_s=30.0)
    bus = zenoh_bus()
    boat = Boat(bus, keys)
    # The service's health comes every few wall seconds before any status: it also shows that the routes
    # from the service to us are up, so no status below is lost to route propagation.
    wait_for(boat.healths, 20.0, "the service's health before any status")
    assert boat.healths()[0].service_id == "shard-0-of-1"
    started = time.monotonic()
    boat.start()
    try:
        wait_for(lambda: len(boat.got()) >= 5, 30.0, "five verdicts")
    finally:
        boat.close()
    got = boat.got()
    assert boat.first_status_t is not None
    # On the time base (UNIX seconds here): the first verdict within warmup 5 + 2 periods of the first status
    # (1 s more: a first status lost to route propagation). On the wall clock, with room for a loaded machine.
    assert got[0][1].t - boat.first_status_t <= 5.0 + 2 * 2.0 + 1.0, (got[0][1].t, boat.first_status_t)
    assert got[0][0] - started < 20.0
    ts = [v.t for _, v in got]
    assert all(0.0 < b - a < 2.0 + 1.0 for a, b in itertools.pairwise(ts)), ts  # one every period
    assert all(v.valid_until - v.t >= 2 * 2.0 for _, v in got)
    last = wait_for(lambda: [h for h in boat.healths() if h.cycles >= 5], 10.0, "health after five cycles")[-1]
    assert (last.boats, last.period_s, last.failed_cycles) == (1, 2.0, 0)
    # Its verdicts' delay from their t to publication (docs/traffic.md §2.3): at 1x, well within 5 s.
    assert last.last_cycle_delay_s is not None
    assert 0.0 <= last.last_cycle_delay_s < 5.0
    assert last.late_cycles == 0
    assert last.reaction_s == 10.0  # the time base is UNIX time: the configured reaction time
    assert svc.stop(signal.SIGINT) == 0
    assert "failed cycle" not in svc.output()


def test_an_option_set_that_would_silence_it_is_refused_at_start(
    start_service: Callable[..., ServiceProcess],
) -> None:
    svc = start_service("services.traffic", "--period-s", "1e9", "--connect", "tcp/127.0.0.1:1")
    assert svc.wait_exit(30.0) == 2
    out = svc.output()
    assert "traffic cannot start: --horizon-s: must be >= 2 x --period-s" in out, out


def test_the_wall_latency_sets_the_reaction_time_of_the_proofs(
    router: RouterProcess, start_service: Callable[..., ServiceProcess], zenoh_bus: Callable[[], ZenohBus]
) -> None:
    # At 1x, --wall-latency-s 20 asks for a reaction time of 20 s (22 with the headroom, docs/traffic.md §2.3).
    keys = KeySpace("react")
    svc = start_service(
        "services.traffic", "--connect", router.endpoint, "--prefix", "react", "--period-s", "2", "--warmup-s", "1",
        "--wall-latency-s", "20", "--log-level", "INFO",
    )  # fmt: skip
    svc.wait_for_line("traffic service .* up", timeout_s=30.0)
    boat = Boat(zenoh_bus(), keys)
    wait_for(boat.healths, 20.0, "the service's health before any status")
    boat.start()
    try:
        last = wait_for(lambda: [h for h in boat.healths() if h.cycles >= 2], 30.0, "health after two cycles")[-1]
    finally:
        boat.close()
    # The rate of UNIX time measured between statuses is 1 within a few per cent.
    assert last.reaction_s is not None
    assert 20.0 <= last.reaction_s <= 25.0, last.reaction_s
    svc.wait_for_line(r"reaction time of the proofs 10 -> 2\d s", timeout_s=5.0)
    assert svc.stop(signal.SIGINT) == 0


def test_a_wall_latency_out_of_range_is_refused_naming_the_option(
    start_service: Callable[..., ServiceProcess],
) -> None:
    for value in ("61", "-1", "nan"):
        svc = start_service("services.traffic", "--wall-latency-s", value, "--connect", "tcp/127.0.0.1:1")
        assert svc.wait_exit(30.0) == 2
        assert "--wall-latency-s" in svc.output(), svc.output()
