"""``sailfleet traffic``: wiring of the traffic engine to the bus, the time base and the period timer.

Inputs (bus callbacks and socket threads only queue; one loop thread drives the engine, no lock needed):
``boat/*/status`` (BoatStatus; it also finds the boats, as do their liveliness tokens ``alive/boat/*``), and for
every boat found ``boat/{id}/status``, ``boat/{id}/sensors`` (only the wind, latest frame per boat, decoded at
cycle time) and ``boat/{id}/safety`` (every replica's verdicts: other boats' evade courses), subscribed per boat
(:meth:`TrafficService._watch_new_boats` says why); ``boat/*/mission`` (puts, and a ``get`` on the boats'
queryables for boats whose mission is unknown), ``ais/nmea/**``, UDP, TCP.
Outputs every period: ``boat/{id}/safety`` for the boats of this shard (or, with ``--advisory``, the extension
key ``traffic/advice/{service_id}/{id}`` that boats do not read: avoidance off, verdicts still computed and
recorded) and ``traffic/contacts``; encounter events ``encounters/traffic`` (EncounterEvent, docs/encounters.md;
shard 0 only, for the whole fleet); the service's health ``traffic/health/{service_id}`` (TrafficHealth,
docs/traffic.md §7) after every cycle and every HEALTH_EVERY_S wall seconds between them. Liveliness token
``alive/traffic/{id}``; the other replicas' tokens are watched and a replica that disappears is logged (its
boats fall back to their stale-verdict policy).

**Time base** (docs/traffic.md §2). ``--time-base observed`` (default): the fleet's own clock, the time ``t``
of the newest BoatStatus: simulation seconds in a simulation, UNIX seconds at sea. Between statuses it is
extrapolated with the wall clock times the observed rate (simulation seconds per wall second, measured),
for at most ``--extrapolate-s`` wall seconds, so that a stopped fleet also stops the clock and no verdict
is dated beyond the observations. The period timer runs on that time: a 20x simulation gets a verdict every
60 simulated seconds. AIS sentences are stamped on arrival with that clock plus ``--ais-guard-s`` (a
reception time must not be *earlier* than the truth: the table resolves the AIS UTC second against it; later
by a few seconds costs nothing). ``--time-base wall``: UNIX time of this host (a shore station with NTP).
A clock that goes back restarts the time base (docs/traffic.md §2); option sets that would leave the service
silent are refused at start (§2.1); an input whose handling raises is counted and dropped, never fatal (§2.2).
"""

from __future__ import annotations

import argparse
import logging
import math
import re
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Final, TypedDict

from common import encounters as enc
from common.ais.time_stamp import fix_second, resolve_second
from common.errors import BusError, ConfigError, InvalidArgumentError, SailfleetError
from common.keys import KeySpace, check_id
from common.messages import (
    MAX_HEALTH_KINDS,
    MAX_HORIZON_S,
    MAX_T_S,
    TIME_BASES,
    BoatStatus,
    ContactSnapshot,
    Mission,
    SafetyVerdict,
    SensorFrame,
    TrafficHealth,
    encode,
)
from common.traffic import (
    CycleCancelledError,
    CycleResult,
    EngineParams,
    TrafficEngine,
    in_shard,
    parse_shard,
)
from common.traffic.timebase import (
    ROLLBACK_S,
    ObservedClock,
    OffClock,
    reaction_time_s,
)
from services import runtime
from services.args import float_arg, int_arg, non_negative_arg, positive_arg
from services.bus.base import Bus, Handle, Latest, LivelinessEvent, Sample
from services.files import read_at_file
from services.traffic.inputs import (
    AisCatcherHttpInput,
    AisCatcherUdpInput,
    AisQueue,
    GpsdAisInput,
    TcpAisInput,
    UdpAisInput,
    WebSocketAisInput,
    check_ws_url,
    parse_host_port,
    subscribe_zenoh_ais,
)

__all__ = [
    "ObservedClock",
    "ServiceOptions",
    "TrafficService",
    "build_parser",
    "check_service_options",
    "configure",
    "ingest_resolved",
    "main",
    "reaction_time_s",
]

log = logging.getLogger("services.traffic")

_LOOP_S = 0.02  # wall seconds between two drains of the inputs
#: Boats given subscriptions of their own; beyond this (a flood of made-up ids) the wildcard serves them.
MAX_WATCHED_BOATS: Final = 20_000
#: Verdicts kept per boat for recovery after a link cut (more than the 2.5 periods a verdict is valid).
VERDICT_HISTORY: Final = 4
#: Boats whose verdicts are published with that history. Each takes an advanced publisher that is never undeclared
#: (its cache is what a recovering boat asks for) and router state (its liveliness token and queryable), so only
#: a boat that got a verdict from this replica takes one, and at most this many (five times the largest fleet
#: measured, docs/traffic.md §5): beyond, made-up boat ids on an open bus, verdicts go out without history,
#: counted as "verdict without history".
MAX_VERDICT_PUBLISHERS: Final = 5_000
_MISSION_RETRY_S = 2.0
#: Wall seconds between two TrafficHealth publications when no cycle runs (a stuck service stays visible).
HEALTH_EVERY_S: Final = 2.0
#: ``--time-base wall``: a status whose t is farther than this from the host's UNIX time is counted and logged.
WALL_SKEW_S: Final = 30.0
#: Newest time base a cycle may run at: its verdicts' valid_until and anchor_until must stay within MAX_T_S.
T_LIMIT_S: Final = MAX_T_S - 2.0 * MAX_HORIZON_S
#: Upper bounds of the service's own options (docs/traffic.md §2): beyond them the service would stay silent
#: (a warmup of years) or date AIS wrongly (a guard beyond the 30 s over which a UTC second resolves).
MAX_WARMUP_S: Final = 3600.0
MAX_EXTRAPOLATE_S: Final = 60.0
MAX_AIS_GUARD_S: Final = 30.0
#: A cycle's verdicts are *late* when more than this fraction of ``EngineParams.reaction_s`` has passed on the
#: time base between the cycle's ``t`` and their publication: the proofs assume the boat acts on a verdict
#: within ``reaction_s`` of its ``t`` (``common.traffic.reach``: the ``start`` box), and the rest is left for
#: the transit to the boat and its next control step (docs/traffic.md §2.3).
LATE_FRACTION: Final = 0.5
#: Re-runs of a late cycle at the current time before its verdicts go out with ``proven_safe=False``.
MAX_LATE_RERUNS: Final = 2
#: ``--wall-latency-s``: wall seconds from a cycle's ``t`` to the boat acting on its verdict that the proofs
#: allow for (docs/traffic.md §2.3): the cycle's own run, the publication, the transit and the boat's next control
#: step, and the fleet's clock running ahead of the service's estimate of it. The default covers what the loaded
#: demo showed at 18-20x, and a larger one widens the boxes until boats stop finishing (docs/benchmarks.md, "The
#: demo on a loaded machine").
#: MAX_WALL_LATENCY_S: its top.
WALL_LATENCY_S: Final = 1.0
MAX_WALL_LATENCY_S: Final = 60.0
#: The pace the reaction time is computed from: the time base's rate over the last PACE_WINDOW_S wall seconds
#: (once PACE_MIN_SPAN_S are covered; the observed clock's own rate until then). The clock's rate, measured over
#: half a second and smoothed, follows every burst of statuses (13-29x in a 20x demo beside two CPU hogs); the
#: proofs' premise would follow it, and the decisions the host's load. A lower reaction time is taken only after
#: the need stayed below it for REACTION_HOLD_S wall seconds (a dip of the pace is followed by its catching up).
PACE_WINDOW_S: Final = 30.0
PACE_MIN_SPAN_S: Final = 2.0
REACTION_HOLD_S: Final = 60.0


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


def check_service_options(
    *, time_base: str, warmup_s: float, extrapolate_s: float, ais_guard_s: float, wall_latency_s: float = WALL_LATENCY_S
) -> None:
    """Refuse the service options that would leave it silent or date AIS wrongly (docs/traffic.md §2), or make
    the proofs' reaction time meaningless (``wall_latency_s``, §2.3).

    Raises:
        InvalidArgumentError: naming the option (``time_base``, ``warmup_s``, ``extrapolate_s``, ``ais_guard_s``,
            ``wall_latency_s``).
    """
    if time_base not in TIME_BASES:
        raise InvalidArgumentError("time_base", f"must be one of {TIME_BASES}, got {time_base!r}")
    for name, value, top in (
        ("warmup_s", warmup_s, MAX_WARMUP_S),
        ("extrapolate_s", extrapolate_s, MAX_EXTRAPOLATE_S),
        ("ais_guard_s", ais_guard_s, MAX_AIS_GUARD_S),
        ("wall_latency_s", wall_latency_s, MAX_WALL_LATENCY_S),
    ):
        if not (isinstance(value, int | float) and math.isfinite(value) and 0.0 <= value <= top):
            raise InvalidArgumentError(name, f"must be a number in [0, {top:g}] seconds, got {value!r}")


class ServiceOptions(TypedDict):
    """The keyword options of :class:`TrafficService` that the command line sets."""

    time_base: str
    advisory: bool
    wind_from_sensors: bool
    ais_guard_s: float
    extrapolate_s: float
    warmup_s: float
    wall_latency_s: float
    encounters: enc.EncounterParams | None


class TrafficService:
    """The loop around one :class:`TrafficEngine` (module docstring). ``wall`` is time.monotonic (injectable).

    Raises:
        InvalidArgumentError: for service options outside :func:`check_service_options`'s bounds.
    """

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
        wall_latency_s: float = WALL_LATENCY_S,
        encounters: enc.EncounterParams | None = None,
        wall: Callable[[], float] = time.monotonic,
        unix: Callable[[], float] = time.time,
        cpu: Callable[[], float] = time.thread_time,
    ) -> None:
        check_service_options(
            time_base=time_base,
            warmup_s=warmup_s,
            extrapolate_s=extrapolate_s,
            ais_guard_s=ais_guard_s,
            wall_latency_s=wall_latency_s,
        )
        self.bus = bus
        self.keys = keys
        self.engine = engine
        # The parameters as configured: the engine's reaction_s is set from them and the observed rate before
        # every cycle (_apply_reaction).
        self.base_params = base = engine.params
        # A restarted time base starts the fleet's state over (its statuses would all be "older than the
        # previous"): a fresh engine of the same kind and parameters.
        self._new_engine: Callable[[], TrafficEngine] = lambda: type(engine)(base)
        self.counters = counters
        self.service_id = service_id
        self.time_base = time_base
        self.advisory = advisory
        self.wind_from_sensors = wind_from_sensors
        self.ais_guard_s = ais_guard_s
        self.warmup_s = warmup_s
        self.wall_latency_s = wall_latency_s
        # The reaction time the newest cycle's proofs assumed (EngineParams.reaction_s; docs/traffic.md §2.3),
        # and how many times it grew (each logged at INFO).
        self.reaction_s = base.reaction_s
        self.reaction_widened = 0
        self._pace: deque[tuple[float, float]] = deque()  # (t, wall) of the clock's moves, PACE_WINDOW_S of them
        self._lower_since: float | None = None  # wall time since which a lower reaction time would do
        self.wall = wall
        self.unix = unix
        self.cpu = cpu  # this thread's CPU time: what a re-run of a cycle costs, whatever the host's load
        self.clock = ObservedClock(extrapolate_s=extrapolate_s)
        self.encounters = None if encounters is None else enc.EncounterTracker(encounters)
        self._encounter_origin: tuple[float, float] | None = None
        self.encounters_published = 0
        self.ais = AisQueue(clock=wall)
        self._statuses: deque[_Pending] = deque(maxlen=100_000)
        self._verdicts: deque[bytes] = deque(maxlen=100_000)
        self._missions: deque[Mission] = deque(maxlen=10_000)
        # Each watched boat's newest frame, kept by the bus (Bus.latest): only the wind is read, once a cycle.
        self._winds_of: dict[str, Latest] = {}
        self._handles: list[Handle] = []
        # Boats with subscriptions of their own (see _watch_new_boats): written by the loop thread only, read by
        # the wildcard status callback; ids found by the callbacks wait in _new_boats for the loop.
        self._watched: set[str] = set()
        self._queued: set[str] = set()
        self._verdict_publishers: set[str] = set()  # safety keys declared with history (_safety_key)
        self._new_boats: deque[str] = deque()
        self._next_cycle_t: float | None = None
        self._stop: threading.Event | None = None  # run()'s: a cycle under way gives up when it is set
        self._mission_asked_wall = -math.inf
        self.cycles = 0
        self.last: CycleResult | None = None
        self.replicas: set[str] = set()
        self.publish_errors = 0
        self.last_cycle_ms: float | None = None
        self.last_cycle_wall_t: float | None = None
        # Late verdicts (LATE_FRACTION): the newest cycle's delay from its t to publication (time base s),
        # cycles found late, and of them those published with proven_safe=False.
        self.last_delay_s: float | None = None
        self.late_cycles = 0
        self.late_unproven = 0
        self._late_before = False  # the previous period's cycle went out unproven for lateness
        # Statuses in a row behind the observed clock by more than its tolerance, or ahead of the newest
        # observation by more than the engine's max_future_s; see ROLLBACK_S.
        self._behind = OffClock()
        self._ahead = OffClock()
        self._last_t: float | None = None  # the time base at the previous step (wall time base: NTP steps)
        # Health (docs/traffic.md §7): per boat of this shard, the t of our newest verdict and its valid_until,
        # when it was first seen, and whether it was warned about (no verdict for two periods).
        self._verdict_t: dict[str, tuple[float, float]] = {}
        self._known_since: dict[str, float] = {}
        self._warned: set[str] = set()
        self._health_wall = -math.inf

    # -- wiring -----------------------------------------------------------------------------------------
    def start(self) -> None:
        k = self.keys
        self._boat_root = f"{k.root}/boat/"
        self._handles += [
            # Inline (no thread hand-off): these callbacks only append or store bytes.
            # boat/*/status finds the boats; each boat found gets subscriptions of its own (_watch_new_boats).
            self.bus.subscribe(k.all_boats("status"), self._on_any_status, inline=True),
            # Missions are few: decoded and counted on arrival (Bus.subscribe_model); statuses and verdicts, many,
            # are queued as bytes and decoded by the loop, in arrival order.
            self.bus.subscribe_model(
                k.all_boats("mission"), Mission, self._on_mission, counters=self.counters, what="the mission handler"
            ),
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
        """Subscribe to the status and safety keys of every boat found since the last call and keep its newest
        frame (:meth:`Bus.latest`) (loop thread; the verdicts' publishers are declared on the first verdict,
        :meth:`_safety_key`). Raises BusError if the bus refuses.

        Why per boat: in a session that declares a publisher per boat (the verdicts), Zenoh matches every sample
        that arrives on an undeclared key (through ``boat/*/...``) against all of the session's declarations.
        At fleet scale that matching costs most of a core (docs/traffic.md §5, docs/benchmarks.md). A boat's
        sensors and the replicas' verdicts for it are read from the moment it is found (its liveliness token or
        first status).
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
        if event.alive and (boat_id := self._token_name(event.key)) is not None:
            self._found(boat_id)

    def _token_name(self, key: str) -> str | None:
        """The id of a liveliness token's key, or None (counted) when it is no id: a name that is logged must
        be one (no control or right-to-left characters in the log)."""
        name = key.rsplit("/", 1)[-1]
        try:
            return check_id("service id", name)
        except InvalidArgumentError:
            self.counters.count("bad liveliness token", f"{key!r} does not end in an id")
            return None

    # Statuses and verdicts are queued as bytes and decoded by the loop (runtime.decode_or_count); a delete is
    # refused here as the typed subscriptions refuse it, under the same counter.
    def _on_status(self, sample: Sample) -> None:
        if sample.kind == "put":
            self._statuses.append(_Pending(self.wall(), sample.payload, sample.key))
        else:
            self.counters.count("bad BoatStatus", f"delete on {sample.key}")

    def _on_mission(self, mission: Mission, sample: Sample) -> None:
        self._missions.append(mission)

    def _on_safety(self, sample: Sample) -> None:
        if sample.kind == "put":
            self._verdicts.append(sample.payload)
        else:
            self.counters.count("bad SafetyVerdict", f"delete on {sample.key}")

    def _on_alive(self, event: LivelinessEvent) -> None:
        name = self._token_name(event.key)
        if name is None or name == self.service_id:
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

    def _failed(self, kind: str, exc: BaseException) -> None:
        """An input that raised (a bug or an input no check foresaw): counted and logged, then survived."""
        if self.counters.count(f"drain failed ({kind})", f"{type(exc).__name__}: {exc}"[:300]) == 1:
            log.error("%s input raised; it is dropped and the service carries on", kind, exc_info=exc)

    def _restart(self, why: str) -> None:
        """The time base went back (a restarted simulation): clock, timer and fleet state start over."""
        self.counters.count("time base restarted", f"{why}: clock, timer and fleet state start over")
        self.clock.restart()
        self._pace.clear()
        self._lower_since = None
        self.engine = self._new_engine()
        self._next_cycle_t = self._last_t = None
        self._on_time()
        self._verdict_t.clear()
        self._known_since.clear()
        self._warned.clear()
        self._mission_asked_wall = -math.inf
        if self.encounters is not None:
            self.encounters = enc.EncounterTracker(self.encounters.params)

    def _on_time(self) -> None:
        self._behind.clear()
        self._ahead.clear()

    def _take_status(self, item: _Pending) -> None:
        status = runtime.decode_or_count(BoatStatus, item.payload, self.counters)
        if status is None:
            return
        if not item.key.endswith(f"/boat/{status.boat_id}/status"):
            self.counters.count("implausible BoatStatus", f"boat_id {status.boat_id!r} on {item.key}")
            return
        if status.t > T_LIMIT_S:
            # Its verdicts' valid_until (t + up to a day) would fail the schema, every cycle.
            self.counters.count("BoatStatus beyond the time range", f"{status.boat_id}: t={status.t!r} > {T_LIMIT_S:g}")
            return
        if self.time_base == "wall":
            skew = status.t - self.unix()
            if abs(skew) > WALL_SKEW_S:
                # Its status will be stale on this time base: no verdict for it (simulation time on the boats?).
                self.counters.count(
                    "BoatStatus far from the wall clock",
                    f"boat {status.boat_id} t is {skew:+.0f} s from the wall clock (--time-base wall)",
                )
        elif self.clock.behind(status.t) or self.clock.stalled_by(status.t, item.wall_s):
            # Far behind; or behind a clock that stands still while statuses still come: one status far ahead
            # (up to the engine's max_future_s is accepted) moved the clock, and its jump made the measured rate,
            # and so rollback_s, so large that the fleet's own statuses no longer count as behind; no cycle
            # would run again. Both are the time base moving, told from one late boat by the rule below.
            behind = f"t={status.t:.1f} is {(self.clock.t_s or 0.0) - status.t:.1f} s behind the time base"
            if self._behind.add(status.boat_id, item.wall_s, len(self.engine.boats)):
                self._restart(f"the observed time went back ({status.boat_id}: {behind})")
            else:
                self.counters.count("late BoatStatus", f"{status.boat_id}: {behind}")
        elif (newest := self.engine.newest_t) is not None and status.t > newest + self.engine.params.max_future_s:
            # The mirror image: the fleet's clock jumped ahead (or a few boats' clocks, or a bogus status set it
            # back). The engine refuses such a status; the same rule as above tells a jump of the fleet from one
            # boat off the clock, so that no status, however wrong, shuts the fleet out for good.
            ahead = f"t={status.t:.1f} is {status.t - newest:.1f} s ahead of the time base"
            if not self._ahead.add(status.boat_id, item.wall_s, len(self.engine.boats)):
                self.counters.count("early BoatStatus", f"{status.boat_id}: {ahead}")
                return
            self._restart(f"the observed time jumped ahead ({status.boat_id}: {ahead})")
        elif self._behind or self._ahead:
            self._on_time()
        why = self.engine.on_status(status)
        if why:
            self.counters.count("implausible BoatStatus", f"{status.boat_id}: {why}")
            return
        if self.time_base == "observed" and self.clock.observe(status.t, item.wall_s):
            self._pace.append((status.t, item.wall_s))
            while len(self._pace) > 2 and item.wall_s - self._pace[1][1] >= PACE_WINDOW_S:
                self._pace.popleft()

    def _take_ais(self, wall_s: float, data: bytes, source: str) -> None:
        t = self._stamp(wall_s)
        if t is None:
            self.counters.count("AIS before the time base", "no BoatStatus yet: AIS dropped")
            return
        if self.time_base == "wall":
            self.engine.ingest_nmea(data, t, source)
            return
        # Observed time base: a position's UTC second, resolved against the clock (nearest instant with
        # that second), dates the fix exactly even when the clock is off by up to 30 s; the reception
        # time handed to the table is the end of that second (docs/traffic.md §2).
        ingest_resolved(self.engine, data, t - self.ais_guard_s, t, source)

    def drain(self) -> None:
        """Feed everything queued to the engine (statuses first: they move the clock AIS is stamped with).

        Never raises: an input whose handling raises is counted (``drain failed (kind)``), logged and dropped.
        """
        while self._statuses:
            item = self._statuses.popleft()
            try:
                self._take_status(item)
            except Exception as exc:  # a bug must not stop the service: see _failed
                self._failed("status", exc)
        while self._missions:
            mission = self._missions.popleft()
            try:
                self.engine.on_mission(mission)
            except Exception as exc:
                self._failed("mission", exc)
        while self._verdicts:
            payload = self._verdicts.popleft()
            try:
                verdict = runtime.decode_or_count(SafetyVerdict, payload, self.counters)
                if verdict is not None and (why := self.engine.on_verdict(verdict)):
                    self.counters.count("implausible SafetyVerdict", f"boat {verdict.boat_id}: {why}")
            except Exception as exc:
                self._failed("verdict", exc)
        for chunk in self.ais.drain():
            try:
                self._take_ais(chunk.wall_s, chunk.data, chunk.source)
            except Exception as exc:
                self._failed("AIS", exc)

    def take_winds(self) -> None:
        """Hand the engine each boat's latest wind (its last SensorFrame, if new since the last call).

        A bad or implausible frame is counted, never raised; the service calls this just before each cycle.
        """
        for boat_id, latest in list(self._winds_of.items()):
            sample = latest.take()
            if sample is None or sample.kind != "put":
                continue
            try:
                frame = runtime.decode_or_count(SensorFrame, sample.payload, self.counters)
                if frame is None:
                    continue
                if frame.boat_id != boat_id:
                    self.counters.count("implausible SensorFrame", f"boat_id {frame.boat_id!r} on {sample.key}")
                    continue
                why = self.engine.on_wind(frame.boat_id, frame.t, frame.wind_from_deg, frame.wind_speed_mps)
                if why:
                    self.counters.count("implausible SensorFrame", f"{boat_id}: {why}")
            except Exception as exc:
                self._failed("wind", exc)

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
                try:
                    mission = runtime.decode_or_count(Mission, reply.payload, self.counters)
                    if mission is not None:
                        self.engine.on_mission(mission)
                except Exception as exc:
                    self._failed("mission reply", exc)

    def step(self) -> CycleResult | None:
        """Drain the inputs and run a cycle if one is due on the time base; returns the cycle's result.

        Publishes the health after a cycle, and every :data:`HEALTH_EVERY_S` wall seconds without one.
        """
        self._watch_new_boats()
        self.drain()
        self._fetch_missions()
        result = self._cycle_if_due()
        if result is not None or self.wall() - self._health_wall >= HEALTH_EVERY_S:
            self.publish_health()
        return result

    def _cycle_if_due(self) -> CycleResult | None:
        t, t_wall = self.now(), self.wall()
        if t is None:
            return None
        if self.time_base == "wall" and self._last_t is not None and t < self._last_t - ROLLBACK_S:
            # The host clock was stepped back (NTP): the timer starts over (the observed time base restarts
            # in _take_status, where the statuses show it).
            self.counters.count("time base restarted", f"the wall clock went back from {self._last_t:.1f} to {t:.1f}")
            self._next_cycle_t = None
        self._last_t = t
        if not self.engine.boats:
            return None
        if t > T_LIMIT_S:
            self.counters.count("time base beyond the time range", f"t={t!r} > {T_LIMIT_S:g}: no cycle")
            return None
        period = self.engine.params.period_s
        if self._next_cycle_t is None:
            # The first cycle waits one AIS reporting interval, so that the contacts are heard first.
            self._next_cycle_t = t + self.warmup_s
        if t < self._next_cycle_t:
            return None
        # A boat without a known mission is boxed as "any course at top speed" (sound, but a threat to every
        # boat within 8 km): in the demo the first cycle may come 1 s after the first status, when only the first
        # boat's mission has been asked for, and would anchor the other four for 10 minutes. So ask again here.
        self._fetch_missions(force=True)
        self.take_winds()
        # The mission query waits up to a second for replies: the cycle is dated when it starts (§2.3).
        t, t_wall = max(t, self.now() or t), self.wall()
        started = time.perf_counter()
        try:
            timely = self._timely_cycle(t, t_wall)
            if timely is None:
                return None
            result = timely
        except CycleCancelledError:
            log.info("cycle at t=%.1f abandoned after %.1f s: stopping", t, time.perf_counter() - started)
            return None
        except Exception:  # a bug must not stop the service: the boats would all fall back at once
            log.exception("cycle at t=%.1f failed; trying again next period", t)
            self.counters.count("failed cycle", f"t={t:.1f}")
            self._next_cycle_t = t + period
            return None
        elapsed_s = time.perf_counter() - started
        elapsed_ms = elapsed_s * 1000.0
        self._next_cycle_t = result.stats.t_s + period
        self._publish(result)
        self._publish_encounters(result)
        self.cycles += 1
        self.last = result
        self.last_cycle_ms, self.last_cycle_wall_t = elapsed_ms, self.unix()
        for v in result.verdicts:
            self._verdict_t[v.boat_id] = (v.t, v.valid_until)
            self._warned.discard(v.boat_id)
        rate = self.rate()
        if elapsed_s * rate > period:
            self.counters.count(
                "cycle overran the period",
                f"{elapsed_s:.2f} wall s = {elapsed_s * rate:.1f} s of the time base > --period-s {period:g}",
            )
        s = result.stats
        for boat_id in s.without_wind:  # boxed by the rated wind (docs/traffic.md §3.10); the engine logs it
            self.counters.count("boat without wind", f"{boat_id}: no SensorFrame and no wind in its BoatStatus")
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

    def rate(self) -> float:
        """Time base seconds per wall second: the observed clock's measured rate, 1 on the wall time base."""
        return self.clock.rate if self.time_base == "observed" else 1.0

    def pace(self) -> float:
        """The time base's rate over the last PACE_WINDOW_S wall seconds (the clock's rate before PACE_MIN_SPAN_S
        of observations; 1 on the wall time base): what the reaction time is computed from."""
        if self.time_base != "observed":
            return 1.0
        if len(self._pace) >= 2:
            (t0, w0), (t1, w1) = self._pace[0], self._pace[-1]
            if w1 - w0 >= PACE_MIN_SPAN_S:
                return (t1 - t0) / (w1 - w0)
        return self.clock.rate

    def _apply_reaction(self) -> float:
        """Set the engine's ``reaction_s`` for the next run of a cycle from the time base's pace
        (:meth:`pace`, :func:`reaction_time_s`, docs/traffic.md §2.3) and return it: raised at once, lowered after
        REACTION_HOLD_S. Every other parameter stays as configured; a change is logged (INFO) and a growth counted
        in ``reaction_widened``."""
        base = self.base_params.reaction_s
        rate = self.pace()
        reaction = reaction_time_s(base, rate, self.wall_latency_s, self.reaction_s)
        if reaction < self.reaction_s:
            # Sound either way (the value in use covers the need); lowered only once the pace stayed low.
            now = self.wall()
            if self._lower_since is None:
                self._lower_since = now
            if now - self._lower_since < REACTION_HOLD_S:
                reaction = self.reaction_s
        else:
            self._lower_since = None
        if reaction != self.reaction_s:
            self._lower_since = None
            if reaction > self.reaction_s:
                self.reaction_widened += 1
            log.info(
                "reaction time of the proofs %g -> %g s of the time base: the time base runs at %.1f s per wall "
                "second, and --wall-latency-s %g (at least %g s)",
                self.reaction_s,
                reaction,
                rate,
                self.wall_latency_s,
                base,
            )
            self.reaction_s = reaction
        if self.engine.params.reaction_s != reaction:
            self.engine.params = replace(self.engine.params, reaction_s=reaction)
        return reaction

    def _run_cycle(self, t: float) -> CycleResult:
        stop = self._stop
        with runtime.collector_paused():  # the cycle's containers make no reference cycles (runtime's note)
            return self.engine.cycle(t) if stop is None else self.engine.cycle(t, cancelled=stop.is_set)

    def delay_s(self, cycle_t: float, t_read: float, wall_read: float) -> float:
        """Time base seconds from a cycle's ``t`` to now, the time base having read ``t_read`` at wall time
        ``wall_read``. The observed clock moves only when statuses are drained (not while a cycle runs) and
        stops after ``--extrapolate-s``; the wall time passed since, at the observed rate, is how far the
        fleet's clock got meanwhile (a process that got no CPU for 1.3 s of a 20x simulation: 26 s)."""
        if self.time_base == "wall":
            return self.unix() - cycle_t
        clock = self.now()
        now = max(t_read if clock is None else clock, t_read + self.clock.rate * (self.wall() - wall_read))
        return now - cycle_t

    def _timely_cycle(self, t: float, t_wall: float) -> CycleResult | None:
        """The cycle at ``t``, its delay checked right before publication (docs/traffic.md §2.3).

        Each run first sets the engine's ``reaction_s`` from the observed rate (:meth:`_apply_reaction`).
        Verdicts later than ``LATE_FRACTION * reaction_s`` after their ``t`` are counted ``verdict late``; the
        cycle is run again at the current time, with the inputs that came meanwhile, at most
        :data:`MAX_LATE_RERUNS` times, only while a run's own CPU time (at the observed rate) fits the bound,
        and not when the previous period's cycle was late to the end (a host loaded for good: re-runs would
        triple the load and be late too); otherwise its verdicts go out with ``proven_safe=False``: the proof's
        premise, the boat acting within ``reaction_s`` of ``t``, no longer holds. None when the time base
        restarted meanwhile.
        Raises what :meth:`TrafficEngine.cycle` raises.
        """
        engine = self.engine
        reruns = 0
        while True:
            # The same reaction time in the proofs and in the bound on their publication delay.
            bound = LATE_FRACTION * self._apply_reaction()
            cpu0 = self.cpu()
            result = self._run_cycle(t)
            cost_s = (self.cpu() - cpu0) * self.rate()
            delay = self.delay_s(result.stats.t_s, t, t_wall)
            self.last_delay_s = max(0.0, delay)
            if delay <= bound or not any(v.proven_safe for v in result.verdicts):
                self._late_before = False
                return result
            self.late_cycles += 1
            again = reruns < MAX_LATE_RERUNS and cost_s <= bound and not self._late_before
            self.counters.count(
                "verdict late",
                f"cycle t={result.stats.t_s:.1f}: {delay:.1f} s of the time base before publication "
                f"> {bound:g} s ({LATE_FRACTION:g} x reaction_s {self.reaction_s:g} s; its CPU {cost_s:.1f} s): "
                + ("run again at the current time" if again else "published with proven_safe=False"),
            )
            if not again:
                self._late_before = True
                return self._unproven(result)
            self.drain()  # the statuses and AIS that came meanwhile: the re-run starts from them
            now = self.now()
            if now is None or self.engine is not engine:
                return None  # the time base restarted: its first cycle comes after the warmup
            t, t_wall = now, self.wall()
            reruns += 1

    def _unproven(self, result: CycleResult) -> CycleResult:
        """The cycle's verdicts with ``proven_safe=False`` (their action kept: still the best advice known)."""
        self.late_unproven += 1
        proven = sum(v.proven_safe for v in result.verdicts)
        result.stats.unproven += proven
        verdicts = tuple(v.model_copy(update={"proven_safe": False}) for v in result.verdicts)
        return replace(result, verdicts=verdicts)

    # -- health -----------------------------------------------------------------------------------------
    def health(self) -> TrafficHealth:
        """The service's health now (docs/traffic.md §7); also warns about boats without a verdict for two
        periods (once per boat, until it gets one)."""
        t = self.now()
        eng = self.engine
        p = eng.params
        mine = [b for b in eng.boats.values() if in_shard(b.boat_id, p.shard)]
        without_verdict = 0
        for b in mine:
            verdict_t, valid_until = self._verdict_t.get(b.boat_id, (-math.inf, -math.inf))
            if t is None or valid_until < t:
                without_verdict += 1
            if t is None:
                continue
            since = self._known_since.setdefault(b.boat_id, t)
            # Its first verdict is due after the warmup; later ones one period after the previous.
            waiting = t - max(verdict_t, since + self.warmup_s)
            if waiting > 2.0 * p.period_s and b.boat_id not in self._warned:
                self._warned.add(b.boat_id)
                age = t - b.status.t
                log.warning(
                    "boat %s has had no verdict for %.0f s (two periods: %.0f s)%s",
                    b.boat_id,
                    waiting,
                    2.0 * p.period_s,
                    f": its status is {age:.0f} s old (stale after {p.status_stale_s:g} s)"
                    if age > p.status_stale_s
                    else "",
                )
        for gone in self._known_since.keys() - eng.boats.keys():  # forgotten by the engine (drop_after_s)
            del self._known_since[gone]
            self._verdict_t.pop(gone, None)
            self._warned.discard(gone)
        stale_after_s = p.box_params.stale_min_s
        stale = 0 if t is None else sum(1 for c in eng.table.values() if c.age_s(t) > stale_after_s)
        counts = self.counters.snapshot()
        wall_t = self.unix()
        return TrafficHealth(
            service_id=self.service_id,
            t=t if t is not None and 0.0 <= t <= MAX_T_S else None,
            wall_t=min(max(wall_t, 0.0), MAX_T_S),
            time_base="wall" if self.time_base == "wall" else "observed",
            period_s=p.period_s,
            cycles=self.cycles,
            failed_cycles=counts.get("failed cycle", 0),
            last_cycle_t=None if self.last is None else self.last.stats.t_s,
            last_cycle_wall_t=self.last_cycle_wall_t,
            last_cycle_ms=self.last_cycle_ms,
            boats=len(mine),
            boats_without_verdict=without_verdict,
            boats_without_wind=sum(1 for b in mine if not eng.wind_known(b)),
            contacts=len(eng.table),
            stale_contacts=stale,
            late_cycles=self.late_cycles,
            last_cycle_delay_s=self.last_delay_s,
            reaction_s=float(min(self.reaction_s, MAX_T_S)),
            counters={k[:200]: n for k, n in sorted(counts.items())[:MAX_HEALTH_KINDS]},
        )

    def publish_health(self) -> None:
        """Publish :meth:`health` on ``traffic/health/{service_id}`` (a failure is counted, never raised, unless
        the bus is closed)."""
        self._health_wall = self.wall()
        try:
            payload = encode(self.health())
        except Exception as exc:  # a health report must never stop the verdicts
            self._failed("health", exc)
            return
        try:
            self.bus.publish(self.keys.traffic_health(self.service_id), payload)
        except BusError as exc:
            if self.bus.closed:
                raise
            self.counters.count("health not published", str(exc))

    def _safety_key(self, boat_id: str) -> str:
        """The safety key of ``boat_id``, its publisher declared with VERDICT_HISTORY on the first verdict while
        fewer than MAX_VERDICT_PUBLISHERS are (loop thread). A few verdicts are kept for the boat to recover after
        a cut of its link (docs/deploy.md): one older than its validity (2.5 periods) is of no use, so four cover
        every useful one. A declaration the bus refuses is counted and tried again at the next verdict; raises
        BusError only when the bus is closed."""
        key = self.keys.safety(boat_id)
        if key not in self._verdict_publishers:
            if len(self._verdict_publishers) >= MAX_VERDICT_PUBLISHERS:
                self.counters.count(
                    "verdict without history", f"boat {boat_id}: {MAX_VERDICT_PUBLISHERS} boats have one"
                )
                return key
            try:
                self.bus.declare_publishers([key], history=VERDICT_HISTORY)
            except BusError as exc:
                if self.bus.closed:
                    raise
                self.counters.count("verdict without history", f"boat {boat_id}: {exc}")  # tried again next cycle
                return key
            self._verdict_publishers.add(key)
        return key

    def _publish(self, result: CycleResult) -> None:
        items = [
            (
                self.keys.advice(self.service_id, v.boat_id) if self.advisory else self._safety_key(v.boat_id),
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

    # -- encounter events -------------------------------------------------------------------------------
    def encounter_reports(self, snapshot: ContactSnapshot) -> list[enc.Report]:
        """The latest position of every boat (its status: the GNSS antenna) and every AIS contact of the
        snapshot (its reported position: the AIS transponder's GNSS antenna, offsets from static data not
        applied), as received. A contact whose MMSI is a fleet boat's is that boat: left out."""
        boats = list(self.engine.boats.values())
        fleet_mmsi = {b.status.mmsi for b in boats if b.status.mmsi is not None}
        reports = [
            enc.Report(
                kind="boat",
                id=b.boat_id,
                t_s=b.status.t,
                lat_deg=b.status.lat_deg,
                lon_deg=b.status.lon_deg,
                sog_mps=b.status.sog_mps,
                cog_deg=b.status.cog_deg,
                heading_deg=b.status.heading_deg,
                name=b.boat_id,
                mmsi=b.status.mmsi,
            )
            for b in boats
        ]
        reports += [
            enc.Report(
                kind="contact",
                id=str(c.mmsi),
                t_s=snapshot.t - c.age_s,
                lat_deg=c.lat_deg,
                lon_deg=c.lon_deg,
                sog_mps=c.sog_mps,
                cog_deg=c.cog_deg,
                mmsi=c.mmsi,
            )
            for c in snapshot.contacts
            if c.mmsi not in fleet_mmsi
        ]
        return reports

    def _publish_encounters(self, result: CycleResult) -> None:
        """Feed the cycle's boats and contacts to the encounter tracker; publish the events that ended. A
        failure is counted, never raised: encounter events must never stop the verdicts."""
        tracker = self.encounters
        if tracker is None:
            return
        try:
            t = result.snapshot.t
            reports = self.encounter_reports(result.snapshot)
            if not reports:
                return
            if self._encounter_origin is None:
                first = next((r for r in reports if r.kind == "boat"), reports[0])
                self._encounter_origin = (math.radians(first.lon_deg), math.radians(first.lat_deg))
            origin = self._encounter_origin
            fleet = enc.fleet_from_reports(t, reports, origin_lonlat_rad=origin)
            found = tracker.update(t, fleet)
            payloads = [
                encode(enc.to_event(e, source="traffic", latlon_deg=enc.latlon_in_plane(origin))) for e in found
            ]
        except Exception as exc:  # a bug here must never stop the verdicts: counted and logged
            if self.counters.count("encounters failed", f"{type(exc).__name__}: {exc}"[:300]) == 1:
                log.error("encounter events failed; the verdicts go on", exc_info=exc)
            return
        for payload in payloads:
            try:
                self.bus.publish(self.keys.encounters("traffic"), payload)
                self.encounters_published += 1
            except BusError as exc:
                if self.bus.closed:
                    raise
                self.counters.count("encounter not published", str(exc))

    def run(self, stop: threading.Event) -> None:
        """Step until ``stop`` is set; a cycle under way when it is set is abandoned (no verdicts sent)."""
        self._stop = stop
        while not stop.is_set():
            try:
                self.step()
            except BusError as exc:
                if self.bus.closed:
                    raise
                self._failed("loop", exc)
            except Exception as exc:  # the loop fails safe (docs/traffic.md §2.2): counted, logged, survived
                self._failed("loop", exc)
            if self.wall() - self._health_wall >= HEALTH_EVERY_S:
                # step() publishes it; here only when a failing step never got that far: the failures show.
                try:
                    self.publish_health()
                except BusError as exc:
                    if self.bus.closed:
                        raise
                    self._failed("health", exc)
            stop.wait(_LOOP_S)


# ------------------------------------------------------------------------------------------------ CLI


def _shard(text: str) -> tuple[int, int]:
    try:
        return parse_shard(text)
    except InvalidArgumentError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


_SLICES: Final = int_arg(1, 4096)
_WINDOWS: Final = int_arg(1, 60)
_PORT: Final = int_arg(0, 65535, "a port")
_WALL_LATENCY: Final = float_arg(0.0, MAX_WALL_LATENCY_S)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``sailfleet traffic`` (docs/contract.md §3)."""
    p = argparse.ArgumentParser(
        prog="sailfleet traffic",
        description="The shore traffic service: AIS contacts and fleet statuses in, a SafetyVerdict per boat and "
        "a ContactSnapshot out every period (collision proofs by interval analysis). See docs/traffic.md.",
    )
    p.add_argument(
        "--period-s", type=positive_arg, default=60.0, help="seconds of the time base between cycles, >= 1 (60)"
    )
    p.add_argument(
        "--horizon-s",
        type=positive_arg,
        default=600.0,
        help="proof horizon t_max in seconds, in [2 x period, 86400] (600)",
    )
    p.add_argument("--anchor-s", type=positive_arg, default=600.0, help="how long a boat anchors, <= 86400 (600)")
    p.add_argument("--udp-port", type=_PORT, default=None, metavar="PORT",
                   help="also listen for NMEA over UDP on PORT (10110 is usual; 0 = any free port)")  # fmt: skip
    p.add_argument("--udp-host", default="127.0.0.1",
                   help="address of the UDP and AIS-catcher listeners (default 127.0.0.1; 0.0.0.0 = all)")  # fmt: skip
    p.add_argument("--tcp", metavar="HOST:PORT", default=None, help="also read NMEA from a TCP AIS feed")
    # Decoded-JSON AIS feeds (docs/real-boat.md, "Shore station"); listeners bind --udp-host.
    p.add_argument("--gpsd", metavar="HOST:PORT", default=None,
                   help="also read AIS from gpsd's JSON protocol (e.g. 127.0.0.1:2947)")  # fmt: skip
    p.add_argument("--aiscatcher-udp-port", type=_PORT, default=None, metavar="PORT",
                   help="also listen for AIS-catcher JSON over UDP (AIS-catcher -u HOST PORT JSON on)")  # fmt: skip
    p.add_argument("--aiscatcher-http-port", type=_PORT, default=None, metavar="PORT",
                   help="also accept AIS-catcher JSON HTTP POSTs (AIS-catcher -H http://HOST:PORT/)")  # fmt: skip
    p.add_argument("--websocket", metavar="URL", default=None,
                   help="also read aisstream-style decoded AIS JSON from a WebSocket (ws:// or wss://)")  # fmt: skip
    p.add_argument("--websocket-subscribe", metavar="TEXT|@FILE", default=None,
                   help="text sent on each WebSocket connection (aisstream: API key, bounding boxes)")  # fmt: skip
    p.add_argument("--shard", type=_shard, default=(0, 1), metavar="I/N",
                   help="serve the boats whose crc32(id) mod N == I (default 0/1: all)")  # fmt: skip
    p.add_argument("--slices", type=_SLICES, default=1, metavar="K",
                   help="time slices of the proof (1 = the paper's Proposition 1; 8 = tighter)")  # fmt: skip
    p.add_argument("--windows", type=_WINDOWS, default=5, metavar="W",
                   help="prove the horizon in W windows, each with its own boxes (5; 1 = one box pair)")  # fmt: skip
    p.add_argument("--no-evade", action="store_true", help="the paper's method only: anchor, never evade")
    p.add_argument("--advisory", action="store_true",
                   help="publish verdicts on traffic/advice/{id} instead of the boats' safety keys "
                   "(avoidance off; for measurements)")  # fmt: skip
    p.add_argument("--margin-m", type=non_negative_arg, default=10.0, help="clearance beyond both hulls, metres (10)")
    p.add_argument("--own-extent-m", type=non_negative_arg, default=3.0, help="our hull radius around the antenna (3)")
    p.add_argument("--time-base", choices=("observed", "wall"), default="observed",
                   help="observed: newest BoatStatus t (simulation or UNIX); wall: this host's UNIX time")  # fmt: skip
    p.add_argument(
        "--ais-guard-s", type=non_negative_arg, default=5.0, help="AIS reception stamped this much late, <= 30 (5)"
    )
    p.add_argument("--extrapolate-s", type=non_negative_arg, default=2.0,
                   help="wall seconds the observed clock runs on without a new status, <= 60 (2)")  # fmt: skip
    p.add_argument("--warmup-s", type=non_negative_arg, default=5.0,
                   help="time base seconds from the first status to the first cycle, <= 3600 (5)")  # fmt: skip
    p.add_argument("--wall-latency-s", type=_WALL_LATENCY, default=WALL_LATENCY_S,
                   help="wall seconds the proofs allow from a verdict's t to the boat acting on it: their reaction "
                   f"time is at least the time base's rate times this, in [0, {MAX_WALL_LATENCY_S:g}] "
                   f"({WALL_LATENCY_S:g})")  # fmt: skip
    p.add_argument("--no-wind-from-sensors", action="store_true", help="do not read the wind from boat/*/sensors")
    p.add_argument("--id", default=None, help="service id of the liveliness token (default shard-I-of-N)")
    runtime.add_encounter_arguments(p)
    runtime.add_bus_arguments(p)
    return p


_JsonInput = GpsdAisInput | WebSocketAisInput | AisCatcherUdpInput | AisCatcherHttpInput


def _start_json_feeds(
    args: argparse.Namespace,
    queue: AisQueue,
    counters: runtime.Counters,
    gpsd: tuple[str, int] | None,
    subscribe: str | None,
) -> list[_JsonInput]:
    """Start the decoded-JSON AIS inputs the options ask for. Raises ServiceError if a port cannot be bound."""
    feeds: list[_JsonInput] = []
    if gpsd is not None:
        feeds.append(GpsdAisInput(queue, *gpsd, counters).start())
    if args.websocket is not None:
        feeds.append(WebSocketAisInput(queue, args.websocket, counters, subscribe=subscribe).start())
    if args.aiscatcher_udp_port is not None:
        feeds.append(AisCatcherUdpInput(queue, args.udp_host, args.aiscatcher_udp_port, counters).start())
    if args.aiscatcher_http_port is not None:
        feeds.append(AisCatcherHttpInput(queue, args.udp_host, args.aiscatcher_http_port, counters).start())
    return feeds


_OPTION_NAMES: Final = re.compile(
    r"\b(period_s|horizon_s|anchor_s|warmup_s|extrapolate_s|ais_guard_s|wall_latency_s|time_base)\b"
)


def _name_options(text: str) -> str:
    """A parameter check's message with the command line's option names (``horizon_s`` -> ``--horizon-s``)."""
    return _OPTION_NAMES.sub(lambda m: "--" + m.group(1).replace("_", "-"), text)


def configure(args: argparse.Namespace) -> tuple[EngineParams, ServiceOptions]:
    """The engine's parameters and the service's options from the command line, checked together (the rules
    of docs/traffic.md §2); what :func:`main` runs with.

    Raises:
        InvalidArgumentError: naming the parameter (see :func:`_name_options` for the option's name).
    """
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
    options = ServiceOptions(
        time_base=args.time_base,
        advisory=args.advisory,
        wind_from_sensors=not args.no_wind_from_sensors,
        ais_guard_s=args.ais_guard_s,
        extrapolate_s=args.extrapolate_s,
        warmup_s=args.warmup_s,
        wall_latency_s=args.wall_latency_s,
        # Shard 0 computes the events for the whole fleet (every service knows every boat's status), so that
        # a sharded deployment publishes each encounter once.
        encounters=runtime.encounter_params(args) if args.shard[0] == 0 else None,
    )
    check_service_options(
        time_base=args.time_base,
        warmup_s=args.warmup_s,
        extrapolate_s=args.extrapolate_s,
        ais_guard_s=args.ais_guard_s,
        wall_latency_s=args.wall_latency_s,
    )
    return params, options


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``sailfleet traffic``: 0 when stopped by SIGINT/SIGTERM, 2 for a usage error, 1 if the bus fails."""
    args = build_parser().parse_args(None if argv is None else list(argv))
    runtime.keep_freed_memory()  # the cycle's large arrays without their page faults at every cycle
    return runtime.run_service("traffic", args, _serve, prepare=_prepare, logger=log)


@dataclass(frozen=True)
class _Options:
    params: EngineParams
    options: ServiceOptions
    service_id: str
    tcp: tuple[str, int] | None
    gpsd: tuple[str, int] | None
    subscribe: str | None


def _prepare(svc: runtime.Service) -> _Options:
    args = svc.args
    try:
        params, options = configure(args)
        service_id = check_id("--id", args.id or f"shard-{args.shard[0]}-of-{args.shard[1]}")
        tcp = parse_host_port("--tcp", args.tcp) if args.tcp else None
        gpsd = parse_host_port("--gpsd", args.gpsd) if args.gpsd else None
        subscribe = (
            None
            if args.websocket_subscribe is None
            else read_at_file("--websocket-subscribe", args.websocket_subscribe)
        )
        if args.websocket is not None:
            check_ws_url(args.websocket)
    except (SailfleetError, ValueError, OSError) as exc:
        raise ConfigError(_name_options(str(exc))) from None
    return _Options(params, options, service_id, tcp, gpsd, subscribe)


def _serve(svc: runtime.Service, o: _Options) -> None:
    args, counters = svc.args, svc.counters
    service = TrafficService(svc.bus, svc.keys, TrafficEngine(o.params), counters, service_id=o.service_id,
                             **o.options)  # fmt: skip

    def close() -> None:
        service.close()
        log.info("AIS: %s", service.engine.table.decoder.stats.as_dict())

    svc.on_exit(close, "the traffic service")
    udp: UdpAisInput | None = None
    if args.udp_port is not None:
        udp = UdpAisInput(service.ais, args.udp_host, args.udp_port).start()
        svc.on_exit(udp.close, "the AIS UDP input")
    if o.tcp is not None:
        svc.on_exit(TcpAisInput(service.ais, *o.tcp).start().close, "the AIS TCP feed")
    for json_feed in _start_json_feeds(args, service.ais, counters, o.gpsd, o.subscribe):
        svc.on_exit(json_feed.close, "a JSON feed")
    service.start()
    svc.declare_alive("traffic", o.service_id)
    params = o.params
    log.info(
        "traffic service %s up: period %g s, horizon %g s, slices %d, shard %d/%d%s%s%s",
        o.service_id,
        params.period_s,
        params.horizon_s,
        params.slices,
        *params.shard,
        "" if params.evade else ", no evade",
        ", advisory" if args.advisory else "",
        f", UDP {udp.host}:{udp.port}" if udp is not None else "",
    )
    service.run(svc.stop)
    log.info("traffic service stopped")
