"""``sailfleet traffic``: wiring of the traffic engine to the bus, the time base and the period timer.

Inputs (bus callbacks and socket threads only queue; one loop thread drives the engine, no lock needed):
``boat/*/status`` (BoatStatus; it also finds the boats, as do their liveliness tokens ``alive/boat/*``), and for
every boat found ``boat/{id}/status``, ``boat/{id}/sensors`` (only the wind, latest frame per boat, decoded at
cycle time) and ``boat/{id}/safety`` (every replica's verdicts: other boats' evade courses), subscribed per boat
(:meth:`TrafficService._watch_new_boats` says why); ``boat/*/mission`` (puts, and a ``get`` on the boats'
queryables for boats whose mission is unknown), ``ais/nmea/**``, UDP, TCP.
Outputs every period: ``boat/{id}/safety`` for the boats of this shard (or, with ``--advisory``, the extension
key ``traffic/advice/{service_id}/{id}`` that boats do not read: avoidance off, verdicts still computed and
recorded) and
``traffic/contacts``. Liveliness token ``alive/traffic/{id}``; the other replicas' tokens are watched and a
replica that disappears is logged (its boats fall back to their stale-verdict policy).

**Time base** (docs/traffic.md §2). ``--time-base observed`` (default): the fleet's own clock, the time ``t``
of the newest BoatStatus: simulation seconds in a simulation, UNIX seconds at sea. Between statuses it is
extrapolated with the wall clock times the observed rate (simulation seconds per wall second, measured),
for at most ``--extrapolate-s`` wall seconds, so that a stopped fleet also stops the clock and no verdict
is dated beyond the observations. The period timer runs on that time: a 20x simulation gets a verdict every
60 simulated seconds. AIS sentences are stamped on arrival with that clock plus ``--ais-guard-s`` (a
reception time must not be *earlier* than the truth: the table resolves the AIS UTC second against it; later
by a few seconds costs nothing). ``--time-base wall``: UNIX time of this host (a shore station with NTP).
"""

from __future__ import annotations

import argparse
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Final

from common.errors import BusError, ConfigError, InvalidArgumentError, SailfleetError, ServiceError
from common.keys import KeySpace, check_id
from common.messages import BoatStatus, Mission, SafetyVerdict, SensorFrame, encode
from services import runtime
from services.bus.base import Bus, Handle, Latest, LivelinessEvent, Sample
from services.traffic.engine import CycleCancelledError, CycleResult, EngineParams, TrafficEngine, parse_shard
from services.traffic.inputs import (
    AisQueue,
    TcpAisInput,
    UdpAisInput,
    fix_second,
    parse_host_port,
    resolve_second,
    subscribe_zenoh_ais,
)

__all__ = ["ObservedClock", "TrafficService", "advice_key", "build_parser", "ingest_resolved", "main"]

log = logging.getLogger("services.traffic")

_LOOP_S = 0.02  # wall seconds between two drains of the inputs
#: Boats given subscriptions of their own; beyond this (a flood of made-up ids) the wildcard serves them.
MAX_WATCHED_BOATS: Final = 20_000
#: Verdicts kept per boat for recovery after a link cut (more than the 2.5 periods a verdict is valid).
VERDICT_HISTORY: Final = 4
_MISSION_RETRY_S = 2.0


def advice_key(keys: KeySpace, service_id: str, boat_id: str) -> str:
    """``{root}/traffic/advice/{service_id}/{boat_id}``: where ``--advisory`` publishes verdicts (an extension
    key no boat reads; one subtree per service, so that replicas with other settings can be compared)."""
    return f"{keys.root}/traffic/advice/{check_id('service_id', service_id)}/{check_id('boat_id', boat_id)}"


class ObservedClock:
    """The fleet's time base from observations (module docstring): newest t, extrapolated by the wall clock.

    ``now(wall_s)`` = newest ``t`` + rate * min(wall_s - wall of that observation, ``extrapolate_s``).
    The rate (observed seconds per wall second) is measured between observations at least ``min_span_s``
    wall seconds apart and smoothed; it starts at 1 (real time).
    """

    def __init__(self, *, extrapolate_s: float = 2.0, min_span_s: float = 0.5) -> None:
        self.extrapolate_s = extrapolate_s
        self.min_span_s = min_span_s
        self.t_s: float | None = None
        self.wall_s = 0.0
        self.rate = 1.0
        self._ref: tuple[float, float] | None = None  # (t, wall) of the last rate sample
        self._measured = False

    def observe(self, t_s: float, wall_s: float) -> bool:
        """Take an observation time; True if it moved the clock (newest so far, or a backward jump reset)."""
        if self.t_s is not None and t_s < self.t_s - 3600.0:
            log.warning("time base jumped back from t=%.1f to t=%.1f: restarting it", self.t_s, t_s)
            self.t_s, self._ref = None, None
        if self.t_s is not None and t_s <= self.t_s:
            return False
        self.t_s, self.wall_s = t_s, wall_s
        if self._ref is None:
            self._ref = (t_s, wall_s)
        elif wall_s - self._ref[1] >= self.min_span_s:
            rate = (t_s - self._ref[0]) / (wall_s - self._ref[1])
            if rate > 0:
                # The first measurement replaces the initial guess; later ones are smoothed (jitter).
                self.rate = rate if not self._measured else 0.5 * self.rate + 0.5 * rate
                self._measured = True
            self._ref = (t_s, wall_s)
        return True

    def now(self, wall_s: float) -> float | None:
        if self.t_s is None:
            return None
        return self.t_s + self.rate * min(max(0.0, wall_s - self.wall_s), self.extrapolate_s)


@dataclass
class _Pending:
    wall_s: float
    payload: bytes
    key: str


def ingest_resolved(engine: TrafficEngine, data: bytes, estimate_s: float, default_s: float, source: str) -> int:
    """Feed NMEA lines, each position dated by its UTC second resolved against ``estimate_s`` (module doc).

    Lines without a second get ``default_s``. Runs of lines with the same reception time (a simulator tick,
    a receiver's burst) go to the table together. Returns the contacts updated.
    """
    n = 0
    run: list[bytes] = []
    run_t = math.nan
    for line in data.splitlines():
        if not line.strip():
            continue
        second = fix_second(line)
        rx = default_s if second is None else resolve_second(second, estimate_s) + 1.0
        if rx != run_t and run:
            n += engine.ingest_nmea_lines(run, run_t, source)
            run = []
        run_t = rx
        run.append(line)
    if run:
        n += engine.ingest_nmea_lines(run, run_t, source)
    return n


class TrafficService:
    """The loop around one :class:`TrafficEngine` (module docstring). ``wall`` is time.monotonic (injectable)."""

    def __init__(
        self,
        bus: Bus,
        keys: KeySpace,
        engine: TrafficEngine,
        counters: runtime.Counters,
        *,
        service_id: str,
        time_base: str = "observed",
        advisory: bool = False,
        wind_from_sensors: bool = True,
        ais_guard_s: float = 5.0,
        extrapolate_s: float = 2.0,
        warmup_s: float = 5.0,
        wall: Callable[[], float] = time.monotonic,
        unix: Callable[[], float] = time.time,
    ) -> None:
        self.bus = bus
        self.keys = keys
        self.engine = engine
        self.counters = counters
        self.service_id = service_id
        self.time_base = time_base
        self.advisory = advisory
        self.wind_from_sensors = wind_from_sensors
        self.ais_guard_s = ais_guard_s
        self.warmup_s = warmup_s
        self.wall = wall
        self.unix = unix
        self.clock = ObservedClock(extrapolate_s=extrapolate_s)
        self.ais = AisQueue(clock=wall)
        self._statuses: deque[_Pending] = deque(maxlen=100_000)
        self._verdicts: deque[bytes] = deque(maxlen=100_000)
        self._missions: deque[bytes] = deque(maxlen=10_000)
        # Each watched boat's newest frame, kept by the bus (Bus.latest): only the wind is read, once a cycle.
        self._winds_of: dict[str, Latest] = {}
        self._handles: list[Handle] = []
        # Boats with subscriptions of their own (see _watch_new_boats): written by the loop thread only, read by
        # the wildcard status callback; ids found by the callbacks wait in _new_boats for the loop.
        self._watched: set[str] = set()
        self._queued: set[str] = set()
        self._new_boats: deque[str] = deque()
        self._next_cycle_t: float | None = None
        self._stop: threading.Event | None = None  # run()'s: a cycle under way gives up when it is set
        self._mission_asked_wall = -math.inf
        self.cycles = 0
        self.last: CycleResult | None = None
        self.replicas: set[str] = set()
        self.publish_errors = 0

    # -- wiring -----------------------------------------------------------------------------------------
    def start(self) -> None:
        k = self.keys
        self._boat_root = f"{k.root}/boat/"
        self._handles += [
            # Inline (no thread hand-off): these callbacks only append or store bytes.
            # boat/*/status finds the boats; each boat found gets subscriptions of its own (_watch_new_boats).
            self.bus.subscribe(k.all_boats("status"), self._on_any_status, inline=True),
            self.bus.subscribe(k.all_boats("mission"), self._on_mission),
            subscribe_zenoh_ais(self.bus, k, self.ais),
            self.bus.subscribe_liveliness(k.all_alive("traffic"), self._on_alive, history=True),
            self.bus.subscribe_liveliness(k.all_alive("boat"), self._on_boat_alive, history=True),
        ]
        self._watch_new_boats()

    def _found(self, boat_id: str) -> None:
        # Callback threads: queue a boat id once for the loop (set.add and deque.append are atomic).
        if boat_id not in self._queued and len(self._queued) < MAX_WATCHED_BOATS:
            self._queued.add(boat_id)
            self._new_boats.append(boat_id)

    def _watch_new_boats(self) -> None:
        """Subscribe to the status and safety keys of every boat found since the last call, keep its newest frame
        (:meth:`Bus.latest`) and declare its safety publisher (loop thread). Raises BusError if the bus refuses.

        Why per boat: in a session that declares a publisher per boat (the verdicts), Zenoh matches every sample
        that arrives on an undeclared key (through ``boat/*/...``) against all of the session's declarations.
        Measured at 1,000 boats (10,000 frames and 1,000 statuses a second): 93 % of a core just receiving, after
        the first cycle had declared the verdicts' publishers, against 31 % before it. A boat's sensors and the
        replicas' verdicts for it are read from the moment it is found (its liveliness token or first status).
        """
        k = self.keys
        while self._new_boats:
            boat_id = self._new_boats.popleft()
            if boat_id in self._watched:
                continue  # queued twice by two callback threads at once
            try:
                check_id("boat_id", boat_id)
            except InvalidArgumentError:
                continue  # the wildcard subscription keeps serving it
            handles = [self.bus.subscribe(k.status(boat_id), self._on_status, inline=True)]
            handles.append(self.bus.subscribe(k.safety(boat_id), self._on_safety, inline=True))
            if self.wind_from_sensors:
                # 10 frames a second, one read a cycle: Zenoh keeps the newest, no Python runs for the others.
                wind = self.bus.latest(k.sensors(boat_id))
                self._winds_of[boat_id] = wind
                handles.append(wind)
            if not self.advisory:
                # A few verdicts kept for the boat to recover after a cut of its link (docs/deploy.md): a
                # verdict older than its validity (2.5 periods) is of no use, so four cover every useful one.
                self.bus.declare_publishers([k.safety(boat_id)], history=VERDICT_HISTORY)
            self._handles += handles
            self._watched.add(boat_id)

    def close(self) -> None:
        for h in self._handles:
            h.close()
        self._handles.clear()

    # -- callbacks (zenoh threads: queue only) ----------------------------------------------------------
    def _on_any_status(self, sample: Sample) -> None:
        key = sample.key
        boat_id = key[len(self._boat_root) : -len("/status")] if key.startswith(self._boat_root) else ""
        if boat_id in self._watched:
            return  # its own subscription has it too
        self._on_status(sample)
        if boat_id:
            self._found(boat_id)

    def _on_boat_alive(self, event: LivelinessEvent) -> None:
        if event.alive:
            self._found(event.key.rsplit("/", 1)[-1])

    def _on_status(self, sample: Sample) -> None:
        if sample.kind == "put":
            self._statuses.append(_Pending(self.wall(), sample.payload, sample.key))

    def _on_mission(self, sample: Sample) -> None:
        if sample.kind == "put":
            self._missions.append(sample.payload)

    def _on_safety(self, sample: Sample) -> None:
        if sample.kind == "put":
            self._verdicts.append(sample.payload)

    def _on_alive(self, event: LivelinessEvent) -> None:
        name = event.key.rsplit("/", 1)[-1]
        if name == self.service_id:
            return
        if event.alive:
            if name not in self.replicas:
                log.info("traffic replica %s is up", name)
            self.replicas.add(name)
        else:
            self.replicas.discard(name)
            log.warning("traffic replica %s stopped: its boats fall back to their stale-verdict policy", name)

    # -- the loop ---------------------------------------------------------------------------------------
    def now(self) -> float | None:
        """The current time on the time base (None before the first observation in observed mode)."""
        if self.time_base == "wall":
            return self.unix()
        return self.clock.now(self.wall())

    def _stamp(self, wall_s: float) -> float | None:
        if self.time_base == "wall":
            return self.unix() - (self.wall() - wall_s)
        t = self.clock.now(wall_s)
        return None if t is None else t + self.ais_guard_s

    def drain(self) -> None:
        """Feed everything queued to the engine (statuses first: they move the clock AIS is stamped with)."""
        eng = self.engine
        while self._statuses:
            item = self._statuses.popleft()
            status = runtime.decode_or_count(BoatStatus, item.payload, self.counters)
            if status is None:
                continue
            if not item.key.endswith(f"/boat/{status.boat_id}/status"):
                self.counters.count("implausible BoatStatus", f"boat_id {status.boat_id!r} on {item.key}")
                continue
            why = eng.on_status(status)
            if why:
                self.counters.count("implausible BoatStatus", f"{status.boat_id}: {why}")
                continue
            if self.time_base == "observed":
                self.clock.observe(status.t, item.wall_s)
        while self._missions:
            mission = runtime.decode_or_count(Mission, self._missions.popleft(), self.counters)
            if mission is not None:
                eng.on_mission(mission)
        while self._verdicts:
            verdict = runtime.decode_or_count(SafetyVerdict, self._verdicts.popleft(), self.counters)
            if verdict is not None:
                eng.on_verdict(verdict)
        for chunk in self.ais.drain():
            t = self._stamp(chunk.wall_s)
            if t is None:
                self.counters.count("AIS before the time base", "no BoatStatus yet: AIS dropped")
                continue
            if self.time_base == "wall":
                eng.ingest_nmea(chunk.data, t, chunk.source)
                continue
            # Observed time base: a position's UTC second, resolved against the clock (nearest instant with
            # that second), dates the fix exactly even when the clock is off by up to 30 s; the reception
            # time handed to the table is the end of that second (docs/traffic.md §2).
            ingest_resolved(eng, chunk.data, t - self.ais_guard_s, t, chunk.source)

    def _winds(self) -> None:
        for boat_id, latest in list(self._winds_of.items()):
            sample = latest.take()
            if sample is None or sample.kind != "put":
                continue
            frame = runtime.decode_or_count(SensorFrame, sample.payload, self.counters)
            if frame is None:
                continue
            if frame.boat_id != boat_id:
                self.counters.count("implausible SensorFrame", f"boat_id {frame.boat_id!r} on {sample.key}")
                continue
            self.engine.on_wind(frame.boat_id, frame.t, frame.wind_from_deg, frame.wind_speed_mps)

    def _fetch_missions(self, *, force: bool = False) -> None:
        """Ask the boats' queryables for the missions the engine lacks (at most every _MISSION_RETRY_S, or
        now when ``force``: just before a cycle, see :meth:`step`)."""
        missing = self.engine.needs_mission()
        now = self.wall()
        if not missing or (not force and now - self._mission_asked_wall < _MISSION_RETRY_S):
            return
        self._mission_asked_wall = now
        selector = self.keys.mission(missing[0]) if len(missing) == 1 else self.keys.all_boats("mission")
        try:
            replies = self.bus.get(selector, timeout_s=1.0)
        except BusError as exc:
            log.warning("mission query failed: %s", exc)
            return
        for reply in replies:
            if reply.ok:
                mission = runtime.decode_or_count(Mission, reply.payload, self.counters)
                if mission is not None:
                    self.engine.on_mission(mission)

    def step(self) -> CycleResult | None:
        """Drain the inputs and run a cycle if one is due on the time base; returns the cycle's result."""
        self._watch_new_boats()
        self.drain()
        self._fetch_missions()
        t = self.now()
        if t is None or not self.engine.boats:
            return None
        period = self.engine.params.period_s
        if self._next_cycle_t is not None and t < self._next_cycle_t - 2.0 * period:
            self._next_cycle_t = None  # the time base went back (a new simulation): start over
        if self._next_cycle_t is None:
            # The first cycle waits one AIS reporting interval, so that the contacts are heard first.
            self._next_cycle_t = t + self.warmup_s
        if self._next_cycle_t is not None and t < self._next_cycle_t:
            return None
        # A boat without a known mission is boxed as "any course at top speed" (sound, but a threat to every
        # boat within 8 km): the first cycle of the demo came 1 s after the first status, when only the first
        # boat's mission had been asked for, and anchored the other four for 10 minutes. Ask again now.
        self._fetch_missions(force=True)
        self._winds()
        started = time.perf_counter()
        stop = self._stop
        try:
            result = self.engine.cycle(t) if stop is None else self.engine.cycle(t, cancelled=stop.is_set)
        except CycleCancelledError:
            log.info("cycle at t=%.1f abandoned after %.1f s: stopping", t, time.perf_counter() - started)
            return None
        except Exception:  # a bug must not stop the service: the boats would all fall back at once
            log.exception("cycle at t=%.1f failed; trying again next period", t)
            self.counters.count("failed cycle", f"t={t:.1f}")
            self._next_cycle_t = t + period
            return None
        elapsed_ms = (time.perf_counter() - started) * 1000.0
        self._next_cycle_t = result.stats.t_s + period
        self._publish(result)
        self.cycles += 1
        self.last = result
        s = result.stats
        log.info(
            "cycle t=%.1f: %d boats, %d contacts (+%d fleet), verdicts normal %d / anchor %d / evade %d "
            "(%d not proven), %.1f ms",
            s.t_s,
            s.boats,
            s.contacts,
            s.fleet_contacts,
            s.normal,
            s.anchor,
            s.evade,
            s.unproven,
            elapsed_ms,
        )
        return result

    def _publish(self, result: CycleResult) -> None:
        items = [
            (
                advice_key(self.keys, self.service_id, v.boat_id) if self.advisory else self.keys.safety(v.boat_id),
                encode(v),
            )
            for v in result.verdicts
        ]
        items.append((self.keys.contacts(), encode(result.snapshot)))
        for key, payload in items:
            try:
                self.bus.publish(key, payload)
            except BusError as exc:
                self.publish_errors += 1
                if self.bus.closed:
                    raise
                log.warning("publish on %s failed: %s", key, exc)

    def run(self, stop: threading.Event) -> None:
        """Step until ``stop`` is set; a cycle under way when it is set is abandoned (no verdicts sent)."""
        self._stop = stop
        while not stop.is_set():
            self.step()
            stop.wait(_LOOP_S)


# ------------------------------------------------------------------------------------------------ CLI


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def _nonneg(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return value


def _shard(text: str) -> tuple[int, int]:
    try:
        return parse_shard(text)
    except InvalidArgumentError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _slices(text: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= 4096:
        raise argparse.ArgumentTypeError(f"expected an integer in [1, 4096], got {text!r}")
    return int(text)


def _windows(text: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= 60:
        raise argparse.ArgumentTypeError(f"expected an integer in [1, 60], got {text!r}")
    return int(text)


def _port(text: str) -> int:
    if not text.isdigit() or not 0 <= int(text) < 65536:
        raise argparse.ArgumentTypeError(f"expected a UDP port in [0, 65535], got {text!r}")
    return int(text)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``sailfleet traffic`` (CONTRACT §3)."""
    p = argparse.ArgumentParser(
        prog="sailfleet traffic",
        description="The shore traffic service: AIS contacts and fleet statuses in, a SafetyVerdict per boat and "
        "a ContactSnapshot out every period (collision proofs by interval analysis). See docs/traffic.md.",
    )
    p.add_argument("--period-s", type=_positive, default=60.0, help="seconds of the time base between cycles (60)")
    p.add_argument("--horizon-s", type=_positive, default=600.0, help="proof horizon t_max in seconds (600)")
    p.add_argument("--anchor-s", type=_positive, default=600.0, help="how long a boat anchors (600)")
    p.add_argument("--udp-port", type=_port, default=None, metavar="PORT",
                   help="also listen for NMEA over UDP on PORT (10110 is usual; 0 = any free port)")  # fmt: skip
    p.add_argument("--udp-host", default="127.0.0.1", help="UDP address to bind (default 127.0.0.1; 0.0.0.0 = all)")
    p.add_argument("--tcp", metavar="HOST:PORT", default=None, help="also read NMEA from a TCP AIS feed")
    p.add_argument("--shard", type=_shard, default=(0, 1), metavar="I/N",
                   help="serve the boats whose crc32(id) mod N == I (default 0/1: all)")  # fmt: skip
    p.add_argument("--slices", type=_slices, default=1, metavar="K",
                   help="time slices of the proof (1 = the paper's Proposition 1; 8 = tighter)")  # fmt: skip
    p.add_argument("--windows", type=_windows, default=5, metavar="W",
                   help="prove the horizon in W windows, each with its own boxes (5; 1 = one box pair)")  # fmt: skip
    p.add_argument("--no-evade", action="store_true", help="the paper's method only: anchor, never evade")
    p.add_argument("--advisory", action="store_true",
                   help="publish verdicts on traffic/advice/{id} instead of the boats' safety keys "
                   "(avoidance off; for measurements)")  # fmt: skip
    p.add_argument("--margin-m", type=_nonneg, default=10.0, help="clearance beyond both hulls, metres (10)")
    p.add_argument("--own-extent-m", type=_nonneg, default=3.0, help="our hull radius around the antenna (3)")
    p.add_argument("--time-base", choices=("observed", "wall"), default="observed",
                   help="observed: newest BoatStatus t (simulation or UNIX); wall: this host's UNIX time")  # fmt: skip
    p.add_argument("--ais-guard-s", type=_nonneg, default=5.0, help="AIS reception stamped this much late (5)")
    p.add_argument("--extrapolate-s", type=_nonneg, default=2.0,
                   help="wall seconds the observed clock runs on without a new status (2)")  # fmt: skip
    p.add_argument("--warmup-s", type=_nonneg, default=5.0,
                   help="time base seconds from the first status to the first cycle (5)")  # fmt: skip
    p.add_argument("--no-wind-from-sensors", action="store_true", help="do not read the wind from boat/*/sensors")
    p.add_argument("--id", default=None, help="service id of the liveliness token (default shard-I-of-N)")
    runtime.add_bus_arguments(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``sailfleet traffic``: 0 when stopped by SIGINT/SIGTERM, 2 for a usage error, 1 if the bus fails."""
    args = build_parser().parse_args(None if argv is None else list(argv))
    runtime.setup_logging(args.log_level)
    stop = runtime.install_stop_handlers()
    counters = runtime.Counters(log)
    try:
        keys = runtime.keyspace(args)
        params = EngineParams(
            period_s=args.period_s,
            horizon_s=args.horizon_s,
            anchor_s=args.anchor_s,
            slices=args.slices,
            windows=args.windows,
            evade=not args.no_evade,
            verdicts_obeyed=not args.advisory,
            shard=args.shard,
            margin_m=args.margin_m,
            own_extent_m=args.own_extent_m,
        )
        service_id = check_id("--id", args.id or f"shard-{args.shard[0]}-of-{args.shard[1]}")
        tcp = parse_host_port("--tcp", args.tcp) if args.tcp else None
    except (SailfleetError, ValueError) as exc:
        log.error("traffic cannot start: %s", exc)
        return 2
    udp: UdpAisInput | None = None
    feed: TcpAisInput | None = None
    try:
        bus = runtime.open_bus(args, stop=stop)
    except runtime.ConnectAbortedError as exc:
        log.info("%s", exc)
        return 0
    except (ConfigError, BusError) as exc:
        log.error("%s", exc)
        return 1
    with bus:
        service = TrafficService(
            bus,
            keys,
            TrafficEngine(params),
            counters,
            service_id=service_id,
            time_base=args.time_base,
            advisory=args.advisory,
            wind_from_sensors=not args.no_wind_from_sensors,
            ais_guard_s=args.ais_guard_s,
            extrapolate_s=args.extrapolate_s,
            warmup_s=args.warmup_s,
        )
        try:
            if args.udp_port is not None:
                udp = UdpAisInput(service.ais, args.udp_host, args.udp_port).start()
            if tcp is not None:
                feed = TcpAisInput(service.ais, *tcp).start()
            service.start()
            token = runtime.declare_alive(bus, keys, "traffic", service_id)
            log.info(
                "traffic service %s up: period %g s, horizon %g s, slices %d, shard %d/%d%s%s%s",
                service_id,
                params.period_s,
                params.horizon_s,
                params.slices,
                *params.shard,
                "" if params.evade else ", no evade",
                ", advisory" if args.advisory else "",
                f", UDP {udp.host}:{udp.port}" if udp is not None else "",
            )
            service.run(stop)
            token.close()
        except ServiceError as exc:
            log.error("%s", exc)
            return 1
        except BusError as exc:
            log.error("bus failure: %s", exc)
            return 1
        finally:
            service.close()
            if udp is not None:
                udp.close()
            if feed is not None:
                feed.close()
            counters.log_summary()
            log.info("AIS: %s", service.engine.table.decoder.stats.as_dict())
    log.info("traffic service stopped")
    return 0
