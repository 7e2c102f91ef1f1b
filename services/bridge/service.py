"""``sailfleet bridge``: a boat's NMEA 0183 instruments in, SensorFrames out; commands out to its actuators.

One bridge per boat, usually on the instrument computer (see docs/real-boat.md for why it is a service of its
own rather than part of ``sailfleet boat``):

- reads sentences from ``--nmea SOURCE`` (serial port, UDP, TCP) on a thread of its own, into a
  :class:`common.nmea0183.InstrumentAssembler` (its clock: this process's monotonic clock);
- every ``1 / --rate-hz`` seconds publishes a SensorFrame on ``boat/{id}/sensors`` when every field is fresh
  (``t`` = UNIX time); otherwise no frame, ``stale <field>`` counted and logged once per transition. With no
  frames the boat service holds after its own ``--sensor-timeout-s``: the instruments' staleness becomes the
  boat's, by the same rule;
- subscribes to ``boat/{id}/command`` and writes ``$PSFLC`` to ``--actuator-out`` every
  ``1 / --actuator-rate-hz`` seconds: the latest command, or the fail-safe once none came for ``--watchdog-s``
  (also before the first one);
- subscribes to ``boat/{id}/status`` and ``boat/{id}/mission`` (and asks the mission queryable at start) and
  writes XTE, APB and RMB to ``--autopilot-out`` every ``1 / --autopilot-rate-hz`` seconds; with a status older
  than ``--watchdog-s`` their status fields are V (not valid).

Bad sentences are counted by kind (``nmea bad checksum``, ``nmea bad framing``, ``nmea bad field``) and never
stop the bridge; void data and unused sentences are tallied in the progress line. Liveliness token
``alive/bridge/{id}``; SIGINT/SIGTERM stop it cleanly (exit 0).
"""

from __future__ import annotations

import argparse
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

from common.errors import BusError, ConfigError, SailfleetError
from common.keys import KeySpace, check_id
from common.messages import ActuatorCommand, BoatStatus, Mission, encode
from common.nmea0183 import FAILSAFE_SENTENCE, FIELDS, Failure, InstrumentAssembler, actuator_sentence
from common.nmea0183.instruments import Reading
from common.nmea0183.outputs import autopilot_sentences
from services import runtime
from services.args import float_arg, positive_arg
from services.bridge.links import Link, LinkSpec, open_link, parse_spec
from services.bus.base import Bus, Sample, decode_sample
from services.files import at_file_arg
from services.signalk_client import SignalKSource, stream_url

__all__ = ["BridgeConfig", "BridgeService", "build_parser", "main"]

log = logging.getLogger("services.bridge")

_FAULTS = (Failure.BAD_CHECKSUM, Failure.BAD_FRAMING, Failure.BAD_FIELD)


@dataclass(frozen=True, slots=True)
class BridgeConfig:
    """Rates in Hz, times in seconds (this process's monotonic clock)."""

    rate_hz: float = 10.0
    actuator_rate_hz: float = 10.0
    autopilot_rate_hz: float = 1.0
    watchdog_s: float = 2.0


class BridgeService:
    """The bridge's logic on a bus: lines in (:meth:`on_line`), periodic work (:meth:`tick`), Zenoh callbacks.

    ``actuator`` and ``autopilot`` are the output links (or None). Thread-safe: the reader thread calls
    :meth:`on_line`, Zenoh threads the callbacks, the main thread :meth:`tick`.
    """

    def __init__(
        self,
        boat_id: str,
        bus: Bus,
        keys: KeySpace,
        assembler: InstrumentAssembler,
        counters: runtime.Counters,
        *,
        config: BridgeConfig = BridgeConfig(),
        actuator: Link | None = None,
        autopilot: Link | None = None,
        wall: Callable[[], float] = time.time,
    ) -> None:
        self.boat_id = check_id("boat_id", boat_id)
        self.bus = bus
        self.keys = keys
        self.assembler = assembler
        self.counters = counters
        self.config = config
        self.actuator = actuator
        self.autopilot = autopilot
        self.wall = wall
        self._lock = threading.Lock()
        self._stale: set[str] = set()
        # Stale fields are not bad input: their own counters, logged at every transition (one line per outage,
        # where the shared counters would hide a second outage within their rate-limit interval).
        self.stale_counts = runtime.Counters(log, log_interval_s=0.0)
        self._command: tuple[ActuatorCommand, float] | None = None
        self._status: tuple[BoatStatus, float] | None = None
        self._mission: Mission | None = None
        self._next_frame_s = -math.inf
        self._next_actuator_s = -math.inf
        self._next_autopilot_s = -math.inf
        self._failsafe = False
        self.frames_published = 0
        self.frames_skipped = 0
        self.actuator_sentences = 0
        self.failsafe_sentences = 0
        self.autopilot_sentences = 0
        self._sensors_key = keys.sensors(boat_id)

    # -- inputs ---------------------------------------------------------------------------------------
    def on_line(self, line: bytes, now_s: float) -> None:
        """One line from the instruments (never raises)."""
        with self._lock:
            error = self.assembler.feed_line(line, now_s)
        if error is not None and error.failure in _FAULTS:
            self.counters.count(f"nmea {error.failure.value}", error.reason)

    def on_readings(self, readings: list[Reading], now_s: float) -> None:
        """Readings received at ``now_s`` from a source that is not NMEA 0183 (Signal K): same assembler, same rules."""
        with self._lock:
            for reading in readings:
                self.assembler.feed(reading, now_s)

    def subscribe(self) -> None:
        """Subscribe to the boat's command, status and mission; ask the current mission. Raises BusError."""
        # Typed: a refused payload or a delete is counted ("bad ActuatorCommand", ...) before the handler.
        c = self.counters
        self.bus.subscribe_model(self.keys.command(self.boat_id), ActuatorCommand, self.on_command, counters=c)
        self.bus.subscribe_model(self.keys.status(self.boat_id), BoatStatus, self.on_status, counters=c)
        self.bus.subscribe_model(self.keys.mission(self.boat_id), Mission, self.on_mission, counters=c)
        self.bus.declare_publishers([self._sensors_key])
        if self.autopilot is not None:
            for reply in self.bus.get(self.keys.mission(self.boat_id), timeout_s=1.0):
                sample = Sample(reply.key, reply.payload)
                if reply.ok and (mission := decode_sample(Mission, sample, c)) is not None:
                    self.on_mission(mission, sample)

    def _mine(self, boat_id: str, what: str, key: str) -> bool:
        if boat_id != self.boat_id:
            self.counters.count(f"bad {what}", f"boat_id {boat_id!r} on {key}")
            return False
        return True

    def on_command(self, cmd: ActuatorCommand, sample: Sample, now_s: float | None = None) -> None:
        """Bus handler of ``boat/{id}/command``: the latest command and its reception time (the watchdog's).

        A command for another boat is counted; ``now_s`` (monotonic seconds) replaces the clock in tests."""
        if self._mine(cmd.boat_id, "ActuatorCommand", sample.key):
            with self._lock:
                self._command = (cmd, time.monotonic() if now_s is None else now_s)

    def on_status(self, status: BoatStatus, sample: Sample, now_s: float | None = None) -> None:
        """Bus handler of ``boat/{id}/status``: the autopilot sentences' position, cross-track error, leg, mode."""
        if self._mine(status.boat_id, "BoatStatus", sample.key):
            with self._lock:
                self._status = (status, time.monotonic() if now_s is None else now_s)

    def on_mission(self, mission: Mission, sample: Sample) -> None:
        """Bus handler of ``boat/{id}/mission``: the legs' waypoints (another boat's counted)."""
        if self._mine(mission.boat_id, "Mission", sample.key):
            with self._lock:
                changed = self._mission is None or self._mission.mission_id != mission.mission_id
                self._mission = mission
            if changed:
                log.info("mission %s: %d waypoints", mission.mission_id, len(mission.waypoints))

    # -- periodic work -------------------------------------------------------------------------------
    def tick(self, now_s: float) -> None:
        """Publish a frame, write the actuator and autopilot sentences, each when due (never raises for input)."""
        if now_s >= self._next_frame_s:
            period = 1.0 / self.config.rate_hz
            # A steady cadence; after a stall (a late tick by more than a period) restart it rather than catch up.
            late = now_s - self._next_frame_s >= period
            self._next_frame_s = now_s + period if late else self._next_frame_s + period
            self._publish_frame(now_s)
        if self.actuator is not None and now_s >= self._next_actuator_s:
            self._next_actuator_s = now_s + 1.0 / self.config.actuator_rate_hz
            self.actuator.write([self.actuator_line(now_s)])
        if self.autopilot is not None and now_s >= self._next_autopilot_s:
            self._next_autopilot_s = now_s + 1.0 / self.config.autopilot_rate_hz
            lines = self.autopilot_lines(now_s)
            if lines:
                self.autopilot.write(lines)
                self.autopilot_sentences += len(lines)

    def next_due_s(self) -> float:
        """When :meth:`tick` has work next (monotonic seconds)."""
        due = [self._next_frame_s]
        if self.actuator is not None:
            due.append(self._next_actuator_s)
        if self.autopilot is not None:
            due.append(self._next_autopilot_s)
        return min(due)

    def _publish_frame(self, now_s: float) -> None:
        with self._lock:
            result = self.assembler.frame(self.boat_id, now_s, self.wall())
        stale = set(result.stale)
        for name in FIELDS:
            if name in stale and name not in self._stale:
                self.stale_counts.count(f"stale {name}", f"{self.boat_id}: no fresh {name}: no sensor frames")
            elif name not in stale and name in self._stale:
                log.info("%s: %s fresh again", self.boat_id, name)
        self._stale = stale
        if result.frame is None:
            self.frames_skipped += 1
            return
        try:
            self.bus.publish(self._sensors_key, encode(result.frame))
            self.frames_published += 1
        except BusError as exc:
            if self.bus.closed:
                raise
            self.counters.count("publish failed", str(exc))

    def actuator_line(self, now_s: float) -> str:
        """The actuator sentence due at ``now_s``: the latest command, or the fail-safe (watchdog)."""
        with self._lock:
            entry = self._command
        if entry is None or now_s - entry[1] > self.config.watchdog_s:
            if not self._failsafe:
                self._failsafe = True
                log.warning(
                    "%s: no command for %.1f s: actuators fail-safe (rudder 0, sail eased)",
                    self.boat_id,
                    self.config.watchdog_s,
                )
            self.failsafe_sentences += 1
            return FAILSAFE_SENTENCE
        if self._failsafe:
            self._failsafe = False
            log.info("%s: commands again: actuators follow them", self.boat_id)
        cmd = entry[0]
        self.actuator_sentences += 1
        return actuator_sentence(cmd.rudder_rad, cmd.sail_max_rad, cmd.mode)

    def autopilot_lines(self, now_s: float) -> list[str]:
        """XTE, APB, RMB for the latest status and mission ([] before both are known)."""
        with self._lock:
            entry, mission = self._status, self._mission
        if entry is None or mission is None:
            return []
        status, rx_s = entry
        if now_s - rx_s > self.config.watchdog_s and status.mode == "follow":
            status = status.model_copy(update={"mode": "hold"})  # an old status: the line is not known to hold
        try:
            return autopilot_sentences(status, mission)
        except (SailfleetError, ValueError) as exc:
            self.counters.count("autopilot sentence failed", str(exc))
            return []

    def progress(self) -> str:
        stats = dict(self.assembler.stats)
        return (
            f"frames {self.frames_published} published / {self.frames_skipped} skipped (stale: "
            f"{', '.join(sorted(self._stale)) or 'none'}), sentences used {stats.get('used', 0)}, void "
            f"{stats.get('void', 0)}, ignored {stats.get('ignored', 0)}, bad input {self.counters.total}; "
            f"actuator {self.actuator_sentences} + fail-safe {self.failsafe_sentences}, autopilot "
            f"{self.autopilot_sentences}"
        )


# -- command line ---------------------------------------------------------------------------------------
def _spec_arg(text: str) -> LinkSpec:
    try:
        return parse_spec(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _signalk_arg(text: str) -> str:
    try:
        stream_url(text, "")
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _max_age(text: str) -> tuple[str, float]:
    name, _, age = text.partition("=")
    if name not in FIELDS:
        raise argparse.ArgumentTypeError(f"expected FIELD=SECONDS with FIELD one of {', '.join(FIELDS)}")
    return name, positive_arg(age)


#: ``--variation-deg``: degrees, East positive.
_variation: Final = float_arg(-180.0, 180.0)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sailfleet bridge",
        description="A boat's NMEA 0183 instruments -> SensorFrames; its commands -> actuator board and autopilot.",
    )
    parser.add_argument("--id", required=True, help="the boat's id (its keys boat/{id}/...)")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--nmea",
        type=_spec_arg,
        metavar="SOURCE",
        help="instruments: serial:/dev/ttyUSB0[:4800], udp:HOST:PORT (listen) or tcp:HOST:PORT (client)",
    )
    source.add_argument(
        "--signalk",
        type=_signalk_arg,
        metavar="URL",
        help="instruments from a Signal K server: ws://HOST:PORT (its self stream; docs/real-boat.md §3)",
    )
    parser.add_argument(
        "--signalk-token",
        type=at_file_arg,
        metavar="@FILE",
        default=None,
        help="a Signal K access token (a server with security on), read from FILE: kept out of the process list",
    )
    parser.add_argument("--actuator-out", type=_spec_arg, metavar="SINK", help="actuator board ($PSFLC)")
    parser.add_argument("--autopilot-out", type=_spec_arg, metavar="SINK", help="track-mode autopilot (XTE APB RMB)")
    parser.add_argument(
        "--rate-hz", type=positive_arg, metavar="HZ", default=10.0, help="SensorFrames per second (default 10)"
    )
    parser.add_argument(
        "--actuator-rate-hz", type=positive_arg, metavar="HZ", default=10.0, help="$PSFLC per second (default 10)"
    )
    parser.add_argument(
        "--autopilot-rate-hz", type=positive_arg, metavar="HZ", default=1.0, help="XTE/APB/RMB per second (default 1)"
    )
    parser.add_argument(
        "--watchdog-s",
        type=positive_arg,
        metavar="S",
        default=2.0,
        help="no command for S seconds: fail-safe (default 2)",
    )
    parser.add_argument(
        "--max-age",
        type=_max_age,
        action="append",
        default=[],
        metavar="FIELD=S",
        help=f"oldest usable reading of FIELD ({', '.join(FIELDS)}), default 2 s each (repeatable)",
    )
    parser.add_argument(
        "--variation-deg",
        type=_variation,
        metavar="DEG",
        default=None,
        help="magnetic variation (E > 0) if no instrument sends one",
    )
    parser.add_argument(
        "--progress-s", type=positive_arg, default=10.0, metavar="S", help="seconds between progress lines"
    )
    runtime.add_bus_arguments(parser)
    return parser


def _read_loop(link: Link, service: BridgeService, stop: threading.Event) -> None:
    while not stop.is_set():
        for line in link.read_lines(stop.wait):
            service.on_line(line, time.monotonic())


def main(argv: list[str] | None = None) -> int:
    """``sailfleet bridge``: run until SIGINT/SIGTERM; exit 0, 2 for bad usage, 1 if the bus fails."""
    return runtime.run_service("bridge", build_parser().parse_args(argv), _serve, prepare=_prepare, logger=log)


@dataclass
class _Wiring:
    boat_id: str
    assembler: InstrumentAssembler
    config: BridgeConfig
    source: Link | None
    actuator: Link | None
    autopilot: Link | None


def _prepare(svc: runtime.Service) -> _Wiring:
    args = svc.args
    boat_id = check_id("--id", args.id)
    assembler = InstrumentAssembler(max_age_s=dict(args.max_age), variation_deg=args.variation_deg)
    links: dict[LinkSpec, Link] = {}

    def close_links() -> None:
        for link in links.values():
            link.close()

    svc.on_exit(close_links, "the NMEA links")

    def link_for(spec: LinkSpec | None, *, listen: bool) -> Link | None:
        if spec is None:
            return None
        shared = spec.kind in ("serial", "tcp")  # one device or connection both ways
        if shared and spec in links:
            return links[spec]
        link = open_link(spec, listen=listen)
        links[spec if shared else LinkSpec(spec.kind + ("<" if listen else ">"), spec.target, spec.number)] = link
        return link

    source = link_for(args.nmea, listen=True) if args.nmea is not None else None
    actuator = link_for(args.actuator_out, listen=False)
    autopilot = link_for(args.autopilot_out, listen=False)
    config = BridgeConfig(
        rate_hz=args.rate_hz,
        actuator_rate_hz=args.actuator_rate_hz,
        autopilot_rate_hz=args.autopilot_rate_hz,
        watchdog_s=args.watchdog_s,
    )
    return _Wiring(boat_id, assembler, config, source, actuator, autopilot)


def _serve(svc: runtime.Service, w: _Wiring) -> None:
    args, stop = svc.args, svc.stop
    service = BridgeService(
        w.boat_id, svc.bus, svc.keys, w.assembler, svc.counters, config=w.config, actuator=w.actuator,
        autopilot=w.autopilot,
    )  # fmt: skip
    service.subscribe()
    svc.declare_alive("bridge", w.boat_id)
    signalk: SignalKSource | None = None
    reader: threading.Thread | None = None
    if w.source is not None:
        reader = threading.Thread(target=_read_loop, args=(w.source, service, stop), name="nmea-in", daemon=True)
        reader.start()
    else:
        signalk = SignalKSource(args.signalk, service.on_readings, svc.counters, token=args.signalk_token)
        svc.on_exit(signalk.close, "the Signal K source")  # idempotent
        signalk.start()
    log.info(
        "bridge %s: instruments from %s, actuators to %s, autopilot to %s; frames at %g Hz",
        w.boat_id,
        args.nmea or (signalk.url if signalk is not None else "-"),
        args.actuator_out or "-",
        args.autopilot_out or "-",
        w.config.rate_hz,
    )
    next_progress = time.monotonic() + args.progress_s
    while not stop.is_set():
        now = time.monotonic()
        service.tick(now)
        if now >= next_progress:
            extra = f"; {signalk.progress()}" if signalk is not None else ""
            log.info("progress: %s%s", service.progress(), extra)
            next_progress = now + args.progress_s
        stop.wait(max(0.0, min(service.next_due_s(), next_progress) - time.monotonic()))
    if signalk is not None:
        signalk.close()
    if reader is not None:
        reader.join(timeout=2.0)
    extra = f"; {signalk.progress()}" if signalk is not None else ""
    log.info("bridge %s stopped: %s%s", w.boat_id, service.progress(), extra)
