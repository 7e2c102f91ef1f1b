"""``sailfleet monitor``: bus wiring of the shore monitor (state, recorder, web server) and its command line.

Subscriptions (docs/contract.md §4 under ``--prefix``): ``boat/*/status``, ``boat/*/command``, ``boat/*/mission``,
``boat/*/safety``, ``traffic/contacts``, ``traffic/health/*`` (each traffic service's TrafficHealth, an
extension key), ``encounters/*`` (EncounterEvents, an extension key: docs/encounters.md) and the liveliness
of ``alive/**`` (with history: services already running are listed at once). Missions are also *queried*
(``boat/*/mission`` queryables, answered by the boats): once at start, so a monitor started late still draws
them, and then for every boat seen without a mission, at most every :data:`MISSION_QUERY_PERIOD_S`.

Every payload is validated (:meth:`services.bus.base.Bus.subscribe_model`); a bad one, a delete, a payload whose
``boat_id`` differs from its key, or a key outside the space is counted by kind and logged (rate-limited),
never fatal. Valid messages update :class:`services.monitor.state.FleetState` and, with ``--db``, are queued
for the :class:`services.recording.recorder.Recorder`.

Stops on SIGINT/SIGTERM: undeclares, closes the Zenoh session, stops the HTTP server, flushes and closes the
database, exits 0. Exit status 1 when it cannot start (HTTP address in use, database unusable, bus failure),
2 for a usage error.
"""

from __future__ import annotations

import argparse
import logging
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Final, TypeVar

from common.errors import BusError, InvalidArgumentError, SailfleetError, ServiceError
from common.fleet_view import DEFAULT_TRACK_MAX_POINTS
from common.keys import KeySpace
from common.messages import (
    ActuatorCommand,
    BoatStatus,
    ContactSnapshot,
    EncounterEvent,
    Mission,
    SafetyVerdict,
    TrafficHealth,
    WireModel,
)
from services import runtime
from services.args import int_arg, run_arg
from services.bus.base import Bus, Handle, LivelinessEvent, Sample, decode_sample
from services.monitor.state import FleetState
from services.monitor.web import MonitorHttpServer, parse_http_address
from services.recording.recorder import Recorder

__all__ = ["DEFAULT_HTTP", "MISSION_QUERY_PERIOD_S", "MonitorService", "build_parser", "main"]

log = logging.getLogger("services.monitor")
M = TypeVar("M", bound=WireModel)

DEFAULT_HTTP: Final = "127.0.0.1:8080"
#: Seconds between two mission queries for the same boat still without a mission.
MISSION_QUERY_PERIOD_S: Final = 5.0
_QUERY_TIMEOUT_S: Final = 2.0


class MonitorService:
    """The monitor's bus side: decodes, aggregates into ``state`` and records (see the module docstring).

    Args:
        bus: the bus (Zenoh, or the fake in unit tests).
        keys: the key space.
        state: where valid messages are aggregated.
        counters: bad-input counters.
        recorder: the voyage recorder, or None (no ``--db``).
        clock: UNIX seconds, the receive time of a message (injectable for tests).
    """

    def __init__(
        self,
        bus: Bus,
        keys: KeySpace,
        state: FleetState,
        counters: runtime.Counters,
        *,
        recorder: Recorder | None = None,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.bus = bus
        self.keys = keys
        self.state = state
        self.counters = counters
        self.recorder = recorder
        self.clock = clock
        self._handles: list[Handle] = []
        self._root = keys.root + "/"
        self._last_query: dict[str, float] = {}

    # -- declaration -----------------------------------------------------------------------------------
    def start(self) -> None:
        """Declare the subscribers and the liveliness subscriber. Raises BusError if the bus refuses."""
        k = self.keys
        c = self.counters

        def typed(key_expr: str, model: type[M], handler: Callable[[M, Sample], None], what: str, *,
                  recover: bool = False) -> Handle:  # fmt: skip
            # Typed: a refused payload or a delete is counted as "bad <Model>" before the handler; an exception
            # while handling one message (a bug met by one input, a full disk under the recorder) is counted and
            # logged, and the next message is handled.
            return self.bus.subscribe_model(key_expr, model, handler, counters=c, what=what, recover=recover)

        self._handles += [
            # Recovery: what boats and the traffic service published while their link was cut reaches the
            # record when it is back (the recorder writes each (boat, t) once).
            typed(k.all_boats("status"), BoatStatus, self.on_status, "the status handler", recover=True),
            typed(k.all_boats("command"), ActuatorCommand, self.on_command, "the command handler"),
            typed(k.all_boats("mission"), Mission, self.on_mission, "the mission handler", recover=True),
            typed(k.all_boats("safety"), SafetyVerdict, self.on_safety, "the safety handler", recover=True),
            typed(k.contacts(), ContactSnapshot, self.on_contacts, "the contacts handler"),
            typed(k.all_traffic_health(), TrafficHealth, self.on_health, "the health handler"),
            typed(k.all_encounters(), EncounterEvent, self.on_encounter, "the encounter handler"),
            self.bus.subscribe_liveliness(
                k.all_alive(), runtime.guarded(self.on_alive, c, "the liveliness handler"), history=True
            ),
        ]

    def close(self) -> None:
        """Undeclare everything (the bus itself is closed by its owner)."""
        for handle in reversed(self._handles):
            try:
                handle.close()
            except BusError as exc:
                log.debug("undeclare: %s", exc)
        self._handles.clear()

    # -- decoding ----------------------------------------------------------------------------------------
    def _relative(self, key: str) -> str:
        return key[len(self._root) :] if key.startswith(self._root) else key

    def _where(self, message: WireModel, sample: Sample, kind: str) -> str | None:
        """The key relative to the root, or None when counted as bad: a key outside the space, a ``boat_id``
        that is not the key's."""
        try:
            parsed = self.keys.parse(sample.key)
        except InvalidArgumentError:
            self.counters.count(f"{kind} on a bad key", sample.key[:200])
            return None
        key_id = parsed.id if parsed.kind == kind else None
        payload_id = getattr(message, "boat_id", None)
        if payload_id is not None and key_id != payload_id:
            self.counters.count(f"{type(message).__name__} boat_id mismatch", f"{payload_id!r} on {sample.key}")
            return None
        return self._relative(sample.key)

    # -- handlers (Zenoh threads; only valid models reach them: Bus.subscribe_model) --------------------------
    def on_status(self, status: BoatStatus, sample: Sample) -> None:
        """A BoatStatus: state and recorder."""
        where = self._where(status, sample, "status")
        if where is None:
            return
        rx_s = self.clock()
        self.state.on_status(status, rx_s)
        if self.recorder is not None:
            self.recorder.record_status(rx_s, where, status, sample.payload)

    def on_command(self, command: ActuatorCommand, sample: Sample) -> None:
        """An ActuatorCommand: state (the page shows rudder and sheet) and recorder."""
        where = self._where(command, sample, "command")
        if where is None:
            return
        rx_s = self.clock()
        self.state.on_command(command, rx_s)
        if self.recorder is not None:
            self.recorder.record_command(rx_s, where, command, sample.payload)

    def on_mission(self, mission: Mission, sample: Sample, *, source: str = "put") -> None:
        """A Mission (published, or a reply to our query with ``source="query"``)."""
        where = self._where(mission, sample, "mission")
        if where is None:
            return
        rx_s = self.clock()
        self.state.on_mission(mission, rx_s)
        if self.recorder is not None:
            self.recorder.record_mission(rx_s, where, mission, sample.payload, source=source)

    def on_safety(self, verdict: SafetyVerdict, sample: Sample) -> None:
        """A SafetyVerdict: state and recorder."""
        where = self._where(verdict, sample, "safety")
        if where is None:
            return
        rx_s = self.clock()
        self.state.on_verdict(verdict, rx_s)
        if self.recorder is not None:
            self.recorder.record_verdict(rx_s, where, verdict, sample.payload)

    def on_contacts(self, snapshot: ContactSnapshot, sample: Sample) -> None:
        """A ContactSnapshot: state and recorder."""
        where = self._where(snapshot, sample, "contacts")
        if where is None:
            return
        rx_s = self.clock()
        self.state.on_contacts(snapshot, rx_s)
        if self.recorder is not None:
            self.recorder.record_contacts(rx_s, where, snapshot, sample.payload)

    def on_encounter(self, event: EncounterEvent, sample: Sample) -> None:
        """An EncounterEvent (``encounters/{source}``): state and recorder. The key's source must be the event's."""
        where = self._where(event, sample, "encounters")
        if where is None:
            return
        if self.keys.parse(sample.key).id != event.source:
            self.counters.count("EncounterEvent source mismatch", f"{event.source!r} on {sample.key}")
            return
        rx_s = self.clock()
        self.state.on_encounter(event, rx_s)
        if self.recorder is not None:
            self.recorder.record_encounter(rx_s, where, event, sample.payload)

    def on_health(self, health: TrafficHealth, sample: Sample) -> None:
        """A traffic service's TrafficHealth: state only (the recorder keeps the fleet's messages)."""
        if self._where(health, sample, "traffic_health") is None:
            return
        if self.keys.parse(sample.key).id != health.service_id:
            self.counters.count("TrafficHealth service_id mismatch", f"{health.service_id!r} on {sample.key}")
            return
        self.state.on_health(health, self.clock())

    def on_alive(self, event: LivelinessEvent) -> None:
        """A liveliness token appeared or disappeared."""
        try:
            parsed = self.keys.parse(event.key)
        except InvalidArgumentError:
            self.counters.count("liveliness on a bad key", event.key[:200])
            return
        if parsed.kind != "alive" or parsed.role is None or parsed.id is None:
            self.counters.count("liveliness on a bad key", event.key[:200])
            return
        rx_s = self.clock()
        self.state.on_alive(event.key, parsed.role, parsed.id, event.alive, rx_s)
        if self.recorder is not None:
            self.recorder.record_alive(rx_s, self._relative(event.key), parsed.role, parsed.id, event.alive)

    # -- mission queries (main thread: get() must not run on a bus thread) --------------------------------
    def _query(self, selector: str) -> int:
        try:
            replies = self.bus.get(selector, timeout_s=_QUERY_TIMEOUT_S)
        except BusError as exc:
            self.counters.count("mission query failed", f"{selector}: {exc}")
            return 0
        got = 0
        for reply in replies:
            if reply.ok:
                before = self.state.received["mission"]
                sample = Sample(key=reply.key, payload=reply.payload, encoding=reply.encoding)
                try:
                    mission = decode_sample(Mission, sample, self.counters)
                    if mission is not None:
                        self.on_mission(mission, sample, source="query")
                except Exception as exc:
                    runtime.survive(self.counters, "the mission handler", exc, log)
                got += self.state.received["mission"] - before
        return got

    def query_missions(self) -> int:
        """Ask every boat for its current mission (``boat/*/mission``); return how many valid ones came."""
        return self._query(self.keys.all_boats("mission"))

    def query_missing_missions(self, now_s: float | None = None, *, stop: threading.Event | None = None) -> int:
        """Query the mission of each boat seen without one (each at most every MISSION_QUERY_PERIOD_S).

        Each query may wait up to its timeout for an answer: ``stop`` (when set) ends the round between two
        queries, so that a stop signal waits for one query at most, not one per boat.
        """
        now = time.monotonic() if now_s is None else now_s
        got = 0
        for boat_id in self.state.boats_without_mission():
            if stop is not None and stop.is_set():
                break
            if now - self._last_query.get(boat_id, float("-inf")) < MISSION_QUERY_PERIOD_S:
                continue
            self._last_query[boat_id] = now
            got += self._query(self.keys.mission(boat_id))
        return got

    def extra(self) -> dict[str, Any]:
        """The monitor's own figures for ``/api/state`` (``server``): bad input, recorder."""
        out: dict[str, Any] = {"bad_input": self.counters.snapshot(), "prefix": self.keys.prefix}
        if self.recorder is not None:
            out["recorder"] = {
                "db": str(self.recorder.path),
                "run": self.recorder.run,
                "written": self.recorder.written,
                "dropped": self.recorder.dropped,
                "failed": None if self.recorder.failed is None else str(self.recorder.failed),
            }
        return out


# -- command line -------------------------------------------------------------------------------------------
#: ``--track-max-points``: a track needs two points to be drawn; a million (11 days at one a second) bounds the
#: memory a typo can ask for.
_track_points: Final = int_arg(2, 1_000_000, "a number of points")


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``sailfleet monitor`` (docs/contract.md §3)."""
    parser = argparse.ArgumentParser(
        prog="sailfleet monitor",
        description="The shore monitor: a live web page of the fleet (boats, tracks, missions, AIS contacts, "
        "safety verdicts, services), a JSON API and an SQLite voyage recorder. See docs/monitor.md.",
    )
    parser.add_argument("--http", default=DEFAULT_HTTP, metavar="HOST:PORT",
                        help=f"where the page is served (default {DEFAULT_HTTP}; port 0 = any free port)")  # fmt: skip
    parser.add_argument("--db", metavar="FILE", default=None, help="record the voyage into this SQLite file")
    parser.add_argument("--export", metavar="DIR", default=None,
                        help="with --db: write GPX and GeoJSON tracks per boat to DIR, exit (no Zenoh)")  # fmt: skip
    parser.add_argument("--run", type=run_arg, default=None, help="with --export: the recorded run (default: last)")
    parser.add_argument("--tile-url", default=None, metavar="URL",
                        help="optional map tiles under the drawing, e.g. http://tiles/{z}/{x}/{y}.png")  # fmt: skip
    parser.add_argument("--track-max-points", type=_track_points, default=DEFAULT_TRACK_MAX_POINTS,
                        help=f"track points kept per boat (default {DEFAULT_TRACK_MAX_POINTS})")  # fmt: skip
    runtime.add_bus_arguments(parser)
    return parser


def _export(args: argparse.Namespace) -> int:
    from services.recording.export import export_tracks

    if args.db is None:
        log.error("--export needs --db FILE (the recording to export)")
        return 2
    try:
        paths = export_tracks(args.db, args.export, run=args.run)
    except (SailfleetError, OSError) as exc:
        log.error("export: %s", exc)
        return 1
    for path in paths:
        log.info("wrote %s", path)
    if not paths:
        log.warning("export: no boat status recorded in %s", args.db)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``sailfleet monitor``; return the exit status (see the module docstring)."""
    parser = build_parser()
    args = parser.parse_args(None if argv is None else list(argv))
    if args.export is not None:
        runtime.setup_logging(args.log_level)
        return _export(args)
    try:
        parse_http_address(args.http)
    except ServiceError as exc:
        parser.error(str(exc))
    return runtime.run_service("monitor", args, _serve, prepare=_prepare, logger=log)


@dataclass
class _Shore:
    """What the monitor opens before the bus: its state, the page (served while waiting for a router), the
    recorder; ``service`` once connected (the page's ``extra`` figures)."""

    state: FleetState
    http: MonitorHttpServer
    recorder: Recorder | None
    service: MonitorService | None = None


def _prepare(svc: runtime.Service) -> _Shore:
    args = svc.args
    host, port = parse_http_address(args.http)
    recorder: Recorder | None = None
    if args.db is not None:
        recorder = Recorder(args.db, prefix=svc.keys.prefix)
        log.info("recording into %s (run %d)", args.db, recorder.run)

        def close_recorder(rec: Recorder = recorder) -> None:
            rec.close()
            log.info("recorder closed: %d rows written, %d dropped", rec.written, rec.dropped)

        svc.on_exit(close_recorder, "the recorder")
    state = FleetState(track_max_points=args.track_max_points)
    shore: _Shore

    def extra() -> dict[str, Any]:
        return {} if shore.service is None else shore.service.extra()

    config = {"tile_url": args.tile_url, "track_max_points": args.track_max_points, "prefix": svc.keys.prefix}
    shore = _Shore(state, MonitorHttpServer(state, host, port, config=config, extra=extra), recorder)
    svc.on_exit(shore.http.close, "the HTTP server")
    shore.http.start()
    # The URL first: with port 0 it is the only way to find the page (tests and the demo read this line).
    log.info("monitor page at %s", shore.http.url)
    return shore


def _mission_round(service: MonitorService, stop: threading.Event, *, first: bool = False) -> int:
    # One round of the main loop (mission queries); an exception in it is counted and the loop goes on.
    try:
        return service.query_missions() if first else service.query_missing_missions(stop=stop)
    except Exception as exc:
        runtime.survive(service.counters, "the mission queries", exc, log)
        return 0


def _serve(svc: runtime.Service, shore: _Shore) -> None:
    service = MonitorService(svc.bus, svc.keys, shore.state, svc.counters, recorder=shore.recorder)
    shore.service = service
    svc.on_exit(service.close, "the monitor's subscriptions")
    service.start()
    svc.declare_alive("monitor", f"monitor-{shore.http.address[1]}")
    known = _mission_round(service, svc.stop, first=True)
    log.info("monitor subscribed under %s; %d mission(s) known", svc.keys.root, known)
    svc.every(1.0, lambda: _mission_round(service, svc.stop))
    log.info("monitor stopped")
