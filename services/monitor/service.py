"""``sailfleet monitor``: bus wiring of the shore monitor (state, recorder, web server) and its command line.

Subscriptions (docs/contract.md §4 under ``--prefix``): ``boat/*/status``, ``boat/*/command``, ``boat/*/mission``,
``boat/*/safety``, ``traffic/contacts``, ``traffic/health/*`` (each traffic service's TrafficHealth, an
extension key), ``encounters/*`` (EncounterEvents, an extension key: docs/encounters.md) and the liveliness
of ``alive/**`` (with history: services already running are listed at once). Missions are also *queried*
(``boat/*/mission`` queryables, answered by the boats): once at start, so a monitor started late still draws
them, and then for every boat seen without a mission, at most every :data:`MISSION_QUERY_PERIOD_S`.

Every payload is validated (:func:`services.runtime.decode_or_count`); a bad one, a delete, a payload whose
``boat_id`` differs from its key, or a key outside the space is counted by kind and logged (rate-limited),
never fatal. Valid messages update :class:`services.monitor.state.FleetState` and, with ``--db``, are queued
for the :class:`services.recording.recorder.Recorder`.

Stops on SIGINT/SIGTERM: undeclares, closes the Zenoh session, stops the HTTP server, flushes and closes the
database, exits 0. Exit status 1 when it cannot start (HTTP address in use, database unusable, bus failure),
2 for a usage error.
"""

from __future__ import annotations

import argparse
import functools
import logging
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, Final

from common.errors import BusError, ConfigError, InvalidArgumentError, SailfleetError, ServiceError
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
from services.bus.base import Bus, Handle, LivelinessEvent, Sample
from services.monitor.state import DEFAULT_TRACK_MAX_POINTS, FleetState
from services.monitor.web import MonitorHttpServer, parse_http_address
from services.recording.recorder import Recorder

__all__ = ["DEFAULT_HTTP", "MISSION_QUERY_PERIOD_S", "MonitorService", "build_parser", "main"]

log = logging.getLogger("services.monitor")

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
        # Fail-safe: an exception while handling one message (a bug met by one input, a full disk under the
        # recorder) is counted and logged; the next message is handled.
        g = functools.partial(runtime.guarded, counters=c)
        self._handles += [
            # Recovery: what boats and the traffic service published while their link was cut reaches the
            # record when it is back (the recorder writes each (boat, t) once).
            self.bus.subscribe(k.all_boats("status"), g(self.on_status, what="the status handler"), recover=True),
            self.bus.subscribe(k.all_boats("command"), g(self.on_command, what="the command handler")),
            self.bus.subscribe(k.all_boats("mission"), g(self.on_mission, what="the mission handler"), recover=True),
            self.bus.subscribe(k.all_boats("safety"), g(self.on_safety, what="the safety handler"), recover=True),
            self.bus.subscribe(k.contacts(), g(self.on_contacts, what="the contacts handler")),
            self.bus.subscribe(k.all_traffic_health(), g(self.on_health, what="the health handler")),
            self.bus.subscribe(k.all_encounters(), g(self.on_encounter, what="the encounter handler")),
            self.bus.subscribe_liveliness(k.all_alive(), g(self.on_alive, what="the liveliness handler"), history=True),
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

    def _decode(self, sample: Sample, model: type[WireModel], kind: str) -> tuple[Any, str] | None:
        """(model, boat id of the key or None) or None when counted as bad."""
        if sample.kind == "delete":
            self.counters.count(f"bad {model.__name__}", f"delete on {sample.key}")
            return None
        try:
            parsed = self.keys.parse(sample.key)
        except InvalidArgumentError:
            self.counters.count(f"{kind} on a bad key", sample.key[:200])
            return None
        message = runtime.decode_or_count(model, sample, self.counters)
        if message is None:
            return None
        key_id = parsed.id if parsed.kind == kind else None
        payload_id = getattr(message, "boat_id", None)
        if payload_id is not None and key_id != payload_id:
            self.counters.count(f"{model.__name__} boat_id mismatch", f"{payload_id!r} on {sample.key}")
            return None
        return message, self._relative(sample.key)

    # -- callbacks (Zenoh threads) ------------------------------------------------------------------------
    def on_status(self, sample: Sample) -> None:
        """A BoatStatus: state and recorder."""
        got = self._decode(sample, BoatStatus, "status")
        if got is None:
            return
        rx_s = self.clock()
        self.state.on_status(got[0], rx_s)
        if self.recorder is not None:
            self.recorder.record_status(rx_s, got[1], got[0], sample.payload)

    def on_command(self, sample: Sample) -> None:
        """An ActuatorCommand: state (the page shows rudder and sheet) and recorder."""
        got = self._decode(sample, ActuatorCommand, "command")
        if got is None:
            return
        rx_s = self.clock()
        self.state.on_command(got[0], rx_s)
        if self.recorder is not None:
            self.recorder.record_command(rx_s, got[1], got[0], sample.payload)

    def on_mission(self, sample: Sample, *, source: str = "put") -> None:
        """A Mission (published, or a reply to our query with ``source="query"``)."""
        got = self._decode(sample, Mission, "mission")
        if got is None:
            return
        rx_s = self.clock()
        self.state.on_mission(got[0], rx_s)
        if self.recorder is not None:
            self.recorder.record_mission(rx_s, got[1], got[0], sample.payload, source=source)

    def on_safety(self, sample: Sample) -> None:
        """A SafetyVerdict: state and recorder."""
        got = self._decode(sample, SafetyVerdict, "safety")
        if got is None:
            return
        rx_s = self.clock()
        self.state.on_verdict(got[0], rx_s)
        if self.recorder is not None:
            self.recorder.record_verdict(rx_s, got[1], got[0], sample.payload)

    def on_contacts(self, sample: Sample) -> None:
        """A ContactSnapshot: state and recorder."""
        got = self._decode(sample, ContactSnapshot, "contacts")
        if got is None:
            return
        rx_s = self.clock()
        self.state.on_contacts(got[0], rx_s)
        if self.recorder is not None:
            self.recorder.record_contacts(rx_s, got[1], got[0], sample.payload)

    def on_encounter(self, sample: Sample) -> None:
        """An EncounterEvent (``encounters/{source}``): state and recorder. The key's source must be the event's."""
        got = self._decode(sample, EncounterEvent, "encounters")
        if got is None:
            return
        event: EncounterEvent = got[0]
        if self.keys.parse(sample.key).id != event.source:
            self.counters.count("EncounterEvent source mismatch", f"{event.source!r} on {sample.key}")
            return
        rx_s = self.clock()
        self.state.on_encounter(event, rx_s)
        if self.recorder is not None:
            self.recorder.record_encounter(rx_s, got[1], event, sample.payload)

    def on_health(self, sample: Sample) -> None:
        """A traffic service's TrafficHealth: state only (the recorder keeps the fleet's messages)."""
        got = self._decode(sample, TrafficHealth, "traffic_health")
        if got is None:
            return
        health: TrafficHealth = got[0]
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
                    self.on_mission(sample, source="query")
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
    runtime.setup_logging(args.log_level)
    if args.export is not None:
        return _export(args)
    try:
        host, port = parse_http_address(args.http)
    except ServiceError as exc:
        parser.error(str(exc))
    stop = runtime.install_stop_handlers()
    keys = runtime.keyspace(args)
    counters = runtime.Counters(log)
    state = FleetState(track_max_points=args.track_max_points)
    recorder: Recorder | None = None
    try:
        if args.db is not None:
            recorder = Recorder(args.db, prefix=keys.prefix)
            log.info("recording into %s (run %d)", args.db, recorder.run)
        return _serve(args, (host, port), stop, keys, counters, state, recorder)
    except (ServiceError, ConfigError) as exc:
        log.error("monitor cannot start: %s", exc)
        return 1
    finally:
        if recorder is not None:
            recorder.close()
            log.info("recorder closed: %d rows written, %d dropped", recorder.written, recorder.dropped)
        counters.log_summary()


def _mission_round(service: MonitorService, stop: threading.Event, *, first: bool = False) -> int:
    # One round of the main loop (mission queries); an exception in it is counted and the loop goes on.
    try:
        return service.query_missions() if first else service.query_missing_missions(stop=stop)
    except Exception as exc:
        runtime.survive(service.counters, "the mission queries", exc, log)
        return 0


def _serve(  # noqa: PLR0917 - the pieces main() made, passed on once
    args: argparse.Namespace,
    address: tuple[str, int],
    stop: threading.Event,
    keys: KeySpace,
    counters: runtime.Counters,
    state: FleetState,
    recorder: Recorder | None,
) -> int:
    holder: dict[str, MonitorService] = {}

    def extra() -> dict[str, Any]:
        service = holder.get("service")
        return {} if service is None else service.extra()

    config = {"tile_url": args.tile_url, "track_max_points": args.track_max_points, "prefix": keys.prefix}
    http = MonitorHttpServer(state, *address, config=config, extra=extra)
    try:
        http.start()
        # The URL first: with port 0 it is the only way to find the page (tests and the demo read this line).
        log.info("monitor page at %s", http.url)
        try:
            bus = runtime.open_bus(args, stop=stop)
        except runtime.ConnectAbortedError as exc:
            return runtime.connect_aborted(exc, stop, log)
        except BusError as exc:
            log.error("%s", exc)
            return 1
        with bus:
            service = MonitorService(bus, keys, state, counters, recorder=recorder)
            holder["service"] = service
            try:
                service.start()
                token = runtime.declare_alive(bus, keys, "monitor", f"monitor-{http.address[1]}")
                known = _mission_round(service, stop, first=True)
                log.info("monitor subscribed under %s; %d mission(s) known", keys.root, known)
                while not stop.wait(1.0):
                    _mission_round(service, stop)
                token.close()
            except BusError as exc:
                log.error("bus failure: %s", exc)
                return 1
            finally:
                service.close()
        log.info("monitor stopped")
        return 0
    finally:
        http.close()
