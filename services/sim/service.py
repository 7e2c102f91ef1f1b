"""``sailfleet sim``: the simulator service, bus wiring and wall-clock pacing around :class:`SimCore`.

Publishes, per tick of simulation time (``1 / sensor_rate_hz``, 10 Hz by default):

- ``{prefix}/@v1/boat/{id}/sensors``: one SensorFrame per boat (``t`` = simulation seconds since start);
- ``{prefix}/@v1/ais/nmea/sim``: the AIS sentences due in this tick (text/plain, CR LF after each line), also
  sent as UDP datagrams to ``--udp HOST:PORT`` (or the scenario's ``ais.udp_target``), e.g. OpenCPN on 10110;
- ``{prefix}/@v1/sim/truth``: the ground truth every second of simulation time (:class:`common.messages.SimTruth`).
- ``{prefix}/@v1/encounters/sim``: an EncounterEvent per encounter, from the exact positions of every tick
  (docs/encounters.md).

Receives ``{prefix}/@v1/boat/{id}/command`` of each of its boats (one subscription per boat, into an inbox it
empties before every tick; see :meth:`SimService.subscribe_commands`). Declares the liveliness token
``alive/sim/{scenario}``. Stops at the end of ``--duration`` (simulation seconds) or on SIGINT/SIGTERM, exit
status 0; 2 for a bad scenario or usage, 1 if the bus fails.
"""

from __future__ import annotations

import argparse
import logging
import math
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

from common.ais.encode import join_lines
from common.errors import BusError, ConfigError, InvalidArgumentError
from common.keys import KeySpace
from common.pacing import PacingClock
from common.simcore import CoreOptions, SimCore, TickOutput
from services import runtime
from services.args import host_port_arg, positive_arg, positive_or_inf_arg, seed_arg
from services.bus.base import TEXT, Bus, Inbox, Sample
from services.files import load_scenario
from services.sim.nmea_out import frame_sentences, nmea_out_arg

__all__ = ["RunSummary", "SimService", "UdpSink", "build_parser", "main", "udp_target_arg"]

log = logging.getLogger("services.sim")

_UDP_CHUNK_BYTES = 1400  # below a typical MTU: one datagram per packet, lines never split
_MAX_SLICES = 50  # a tick's frames go out in at most this many slices
_MIN_SLICE_S = 0.0005  # sleeping less than this costs more (wake-ups, overshoot) than it smooths


#: ``--udp`` and a scenario's ``ais.udp_target``: HOST:PORT, port in [1, 65535] (argparse.ArgumentTypeError).
udp_target_arg: Final = host_port_arg()


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``sailfleet sim`` (docs/contract.md §3)."""
    parser = argparse.ArgumentParser(
        prog="sailfleet sim",
        description="The simulator: boats of the 5-state model, wind and sensor noise, AIS traffic, on Zenoh.",
    )
    parser.add_argument("--scenario", required=True, metavar="FILE", help="scenario TOML (deploy/scenarios/)")
    parser.add_argument(
        "--speed",
        type=positive_or_inf_arg,
        default=1.0,
        help="simulation seconds per wall second (default 1; inf = unpaced)",
    )
    parser.add_argument(
        "--duration",
        type=positive_arg,
        default=None,
        metavar="S",
        help="simulation seconds (default: the scenario's)",
    )
    parser.add_argument("--seed", type=seed_arg, default=None, help="random seed (default: the scenario's)")
    parser.add_argument(
        "--udp", type=udp_target_arg, default=None, metavar="HOST:PORT", help="also send AIS sentences as UDP datagrams"
    )
    parser.add_argument(
        "--nmea-out",
        type=nmea_out_arg,
        action="append",
        default=[],
        metavar="ID=HOST:PORT",
        help="play boat ID's instruments as NMEA 0183 over UDP instead of publishing its frames (repeatable)",
    )
    parser.add_argument(
        "--command-timeout-s",
        type=positive_arg,
        default=2.0,
        metavar="S",
        help="simulation seconds after which a boat's last command is stale (fail-safe: rudder 0, sail eased)",
    )
    parser.add_argument(
        "--max-lag-s",
        type=positive_arg,
        default=1.0,
        metavar="S",
        help="wall seconds the simulation may fall behind before its schedule slips (default 1)",
    )
    parser.add_argument(
        "--burst",
        action="store_true",
        help="publish every boat's frame at the start of its tick (default: spread over the tick)",
    )
    parser.add_argument(
        "--progress-s", type=positive_arg, default=5.0, metavar="S", help="wall seconds between progress lines"
    )
    runtime.add_encounter_arguments(parser)
    parser.add_argument(
        "--encounter-period-s",
        type=positive_arg,
        default=1.0,
        metavar="S",
        help="simulation seconds between two encounter samples of the exact positions (default 1; "
        "at most one tick: every tick)",
    )
    runtime.add_bus_arguments(parser)
    return parser


class UdpSink:
    """Sends NMEA text to one UDP target, in datagrams of whole lines; send errors are counted, not raised."""

    def __init__(self, host: str, port: int) -> None:
        self.target = (host, port)
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
        family, _, _, _, address = infos[0]
        self._address = address
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        self.errors = 0
        self.datagrams = 0

    def send(self, lines: list[str]) -> None:
        chunk: list[str] = []
        size = 0
        for line in lines:
            n = len(line) + 2
            if chunk and size + n > _UDP_CHUNK_BYTES:
                self._send(join_lines(chunk))
                chunk, size = [], 0
            chunk.append(line)
            size += n
        if chunk:
            self._send(join_lines(chunk))

    def _send(self, text: str) -> None:
        try:
            self._sock.sendto(text.encode("ascii"), self._address)
            self.datagrams += 1
        except OSError:
            self.errors += 1  # nobody listening (ICMP refused) or network down: AIS over UDP is best effort

    def close(self) -> None:
        self._sock.close()


class RunSummary:
    """Figures of a finished run (for the log and the bench)."""

    def __init__(self, *, sim_s: float, wall_s: float, ticks: int, slips: int, slipped_s: float) -> None:
        self.sim_s = sim_s
        self.wall_s = wall_s
        self.ticks = ticks
        self.slips = slips
        self.slipped_s = slipped_s

    @property
    def real_time_factor(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else 0.0


class SimService:
    """The paced loop: ticks the core, publishes its output, applies commands from the bus.

    ``clock`` is a monotonic wall clock in seconds and ``sleep`` its sleep (injectable for tests).
    """

    def __init__(
        self,
        core: SimCore,
        bus: Bus,
        keys: KeySpace,
        *,
        speed: float,
        duration_s: float,
        counters: runtime.Counters,
        stop: threading.Event,
        udp: UdpSink | None = None,
        nmea_out: dict[str, UdpSink] | None = None,
        max_lag_s: float = 1.0,
        progress_s: float = 5.0,
        spread: bool = True,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.core = core
        self.bus = bus
        self.keys = keys
        self.speed = speed
        self.duration_s = duration_s
        self.counters = counters
        self.stop = stop
        self.udp = udp
        self.nmea_out = nmea_out or {}
        self.max_lag_s = max_lag_s
        self.progress_s = progress_s
        self.spread = spread
        self.clock = clock
        self.sleep = sleep
        self._lock = threading.Lock()
        self._sensor_keys = {b: keys.sensors(b) for b in core.boat_ids}
        self._ais_key = keys.ais_nmea("sim")
        self._truth_key = keys.truth()
        self._encounters_key = keys.encounters("sim")
        self.encounters_published = 0
        self.publish_errors = 0
        self.frames_published = 0
        self._commands: Inbox | None = None
        self._command_keys = {keys.command(b): b for b in core.boat_ids}

    def subscribe_commands(self) -> None:
        """Queue every boat's ``boat/{id}/command`` in an inbox that the loop empties before every tick (no
        Python code runs on Zenoh's receiving thread). Raises BusError."""
        # One subscription per boat, not boat/*/command: Zenoh caches a route only for a declared key, and in a
        # session that declares 1,000 publishers (the frames) matching every undeclared key against all of
        # them costs so much that the router drops most of the commands toward us; with per-boat subscriptions
        # every one arrives (docs/benchmarks.md, "From the notes: the boat service").
        self._commands = self.bus.inbox(list(self._command_keys))

    def declare_publishers(self) -> None:
        """Declare the publishers of every boat's frames, the truth and the AIS key before the first tick.
        Raises BusError."""
        # Declared lazily, the first tick's 1,000 declarations (and the routes they set up) held the first
        # 0.3-1 s of frames back: they reached the boats in one burst, most of them already superseded.
        self.bus.declare_publishers([*self._sensor_keys.values(), self._truth_key, self._encounters_key])
        self.bus.declare_publishers([self._ais_key], encoding=TEXT)

    def take_commands(self) -> int:
        """Apply every queued command, oldest first; returns how many were taken."""
        if self._commands is None:
            return 0
        samples = self._commands.take()
        wall_s = self.clock()
        by_key = self._command_keys
        with self._lock:
            for sample in samples:
                boat_id = by_key.get(sample.key)
                try:
                    if boat_id is None:  # cannot happen with per-boat subscriptions; the general path names it
                        self._on_command(sample)
                    elif sample.kind != "put":
                        self.counters.count("bad ActuatorCommand", f"delete on {sample.key}")
                    else:
                        self.core.on_command(boat_id, sample.payload, wall_s=wall_s)
                except Exception as exc:  # one command must never stop the simulation (nor the other commands)
                    runtime.survive(self.counters, "the command handler", exc, log)
        return len(samples)

    def on_command(self, sample: Sample) -> None:
        """Bus callback for ``boat/*/command`` (runs on a Zenoh thread; never raises: bad input is counted, and
        so is an exception while handling it)."""
        try:
            with self._lock:
                self._on_command(sample)
        except Exception as exc:
            runtime.survive(self.counters, "the command handler", exc, log)

    def _on_command(self, sample: Sample) -> None:
        # With self._lock held.
        try:
            parsed = self.keys.parse(sample.key)
        except InvalidArgumentError:
            self.counters.count("command on a bad key", sample.key[:200])
            return
        if parsed.kind != "command" or parsed.id is None:
            self.counters.count("command on a bad key", sample.key[:200])
            return
        self.core.on_command(parsed.id, sample.payload, wall_s=self.clock())

    def _publish(self, key: str, payload: bytes, encoding: str = "application/json") -> None:
        try:
            self.bus.publish(key, payload, encoding=encoding)
        except BusError as exc:
            self.publish_errors += 1
            if self.bus.closed:
                raise
            if self.publish_errors == 1 or self.publish_errors % 1000 == 0:
                log.warning("publish failed (%d so far): %s", self.publish_errors, exc)

    def _publish_encounters(self, events: tuple[bytes, ...]) -> None:
        for payload in events:
            self._publish(self._encounters_key, payload)
            self.encounters_published += 1

    def publish_frames(self, frames: list[tuple[str, bytes]], *, until_s: float) -> None:
        """Publish a tick's SensorFrames ``(boat_id, payload)``, spread over the time left before the next tick
        (``until_s``, on :attr:`clock`); :meth:`run` calls it once a tick.

        All the frames of a tick carry the same ``t``; sent in one burst, a process serving many boats would
        queue them and the last boat's command would wait for every other boat's controller. Spread in at most
        :data:`_MAX_SLICES` slices (never closer than :data:`_MIN_SLICE_S`) over 80 % of the tick's wall
        time, each boat's frame arrives on a steady stream, as from unsynchronised real sensors. When the loop
        is late (or unpaced, or ``spread`` is off) everything goes out at once.
        """
        start = self.clock()
        span = 0.8 * (until_s - start)
        n = len(frames)
        slices = min(n, _MAX_SLICES, int(span / _MIN_SLICE_S)) if self.spread and span > 0 else 1
        if slices <= 1:
            for boat_id, payload in frames:
                self._publish(self._sensor_keys[boat_id], payload)
                self.frames_published += 1
            return
        for k in range(slices):
            if k:
                delay = start + span * k / slices - self.clock()
                if delay > 0:
                    self.sleep(delay)
            for boat_id, payload in frames[n * k // slices : n * (k + 1) // slices]:
                self._publish(self._sensor_keys[boat_id], payload)
                self.frames_published += 1

    def _send(self, out: TickOutput, *, until_s: float) -> None:
        if out.truth is not None:
            self._publish(self._truth_key, out.truth)
        self._publish_encounters(out.encounters)
        if out.nmea:
            self._publish(self._ais_key, join_lines(out.nmea).encode("ascii"), TEXT)
            if self.udp is not None:
                self.udp.send(out.nmea)
        sensors = out.sensors
        if self.nmea_out:
            # Boats whose instruments the simulator plays as NMEA (--nmea-out) get sentences, not frames.
            sensors = []
            for boat_id, payload in out.sensors:
                sink = self.nmea_out.get(boat_id)
                if sink is None:
                    sensors.append((boat_id, payload))
                else:
                    sink.send(frame_sentences(payload))
        self.publish_frames(sensors, until_s=until_s)

    def run(self) -> RunSummary:
        """Run until ``duration_s`` of simulation time have passed or ``stop`` is set."""
        core = self.core
        pace = PacingClock(speed=self.speed, tick_s=core.tick_s, start_s=self.clock(), max_lag_s=self.max_lag_s)
        end_ticks = max(1, round(self.duration_s / core.tick_s))
        next_progress = self.clock() + self.progress_s
        last_slips = 0
        last_warn = -math.inf
        last_report_sim, last_report_wall = 0.0, self.clock()
        log.info(
            "simulating %r: %d boats, %d traffic vessels, %.0f s at %sx (tick %.3f s), seed %d",
            core.scenario.name,
            len(core.boat_ids),
            len(core.traffic),
            self.duration_s,
            f"{self.speed:g}",
            core.tick_s,
            core.seed,
        )
        while pace.ticks < end_ticks and not self.stop.is_set():
            wait = pace.wait_s(self.clock())
            if wait > 0:
                self.stop.wait(wait)
                continue
            try:
                self.take_commands()
                with self._lock:
                    out = core.tick(wall_s=self.clock())
            except Exception as exc:  # fail-safe: a tick that fails is counted and skipped, the next one runs
                pace.tick_done()
                runtime.survive(self.counters, "the simulation tick", exc, log)
                continue
            pace.tick_done()
            try:
                self._send(out, until_s=pace.next_deadline_s())
            except BusError:
                raise  # only when the bus is closed (see _publish): the service cannot go on
            except Exception as exc:
                runtime.survive(self.counters, "publishing a tick", exc, log)
            now = self.clock()
            if pace.slips > last_slips and now - last_warn >= self.progress_s:
                log.warning(
                    "cannot keep up with %sx: %.1f s of wall time slipped so far (achieved %.1fx)",
                    f"{self.speed:g}",
                    pace.slipped_s,
                    pace.real_time_factor(now),
                )
                last_slips = pace.slips
                last_warn = now
            if now >= next_progress:
                window_rtf = (out.t_s - last_report_sim) / max(now - last_report_wall, 1e-9)
                states = core.command_states()
                log.info(
                    "t=%.1f s sim, real-time factor %.1fx (asked %sx), commands fresh %d / none %d / stale %d, "
                    "bad input %d",
                    out.t_s,
                    window_rtf,
                    f"{self.speed:g}",
                    states["fresh"],
                    states["none"],
                    states["stale"],
                    self.counters.total,
                )
                last_report_sim, last_report_wall = out.t_s, now
                next_progress = now + self.progress_s
        with self._lock:
            self._publish_encounters(core.finish_encounters())
        summary = RunSummary(
            sim_s=pace.sim_time_s,
            wall_s=pace.elapsed_wall_s(self.clock()),
            ticks=pace.ticks,
            slips=pace.slips,
            slipped_s=pace.slipped_s,
        )
        log.info(
            "simulation %s at t=%.1f s sim after %.1f s wall: real-time factor %.2fx (asked %sx), %d slips; "
            "%d commands received for %d sensor frames published",
            "stopped" if self.stop.is_set() else "finished",
            summary.sim_s,
            summary.wall_s,
            summary.real_time_factor,
            f"{self.speed:g}",
            summary.slips,
            core.commands_received,
            self.frames_published,
        )
        return summary


def main(argv: list[str] | None = None) -> int:
    """``sailfleet sim``: run the scenario; exit 0 at its end or on SIGINT/SIGTERM."""
    return runtime.run_service("sim", build_parser().parse_args(argv), _serve, prepare=_prepare, logger=log)


@dataclass
class _Prepared:
    core: SimCore
    udp: UdpSink | None
    nmea_out: dict[str, UdpSink]


def _prepare(svc: runtime.Service) -> _Prepared:
    args = svc.args
    scenario = load_scenario(args.scenario)
    core = SimCore(
        scenario,
        seed=args.seed,
        options=CoreOptions(
            command_timeout_s=args.command_timeout_s,
            speed=args.speed,
            encounters=runtime.encounter_params(args),
            encounter_period_s=args.encounter_period_s,
        ),
        counters=svc.counters,
    )
    unknown = {boat_id for boat_id, _, _ in args.nmea_out} - set(core.boat_ids)
    if unknown:
        raise ConfigError(f"--nmea-out names boats not in the scenario: {', '.join(sorted(unknown))}")
    udp_target = args.udp
    if udp_target is None and scenario.ais.udp_target is not None:
        udp_target = udp_target_arg(scenario.ais.udp_target)
    udp = UdpSink(*udp_target) if udp_target is not None else None
    if udp is not None:
        svc.on_exit(udp.close, "the AIS UDP sink")
    nmea_out = {boat_id: UdpSink(host, port) for boat_id, host, port in args.nmea_out}
    for sink in nmea_out.values():
        svc.on_exit(sink.close, "an NMEA UDP sink")
    return _Prepared(core, udp, nmea_out)


def _serve(svc: runtime.Service, p: _Prepared) -> None:
    args = svc.args
    service = SimService(
        p.core,
        svc.bus,
        svc.keys,
        speed=args.speed,
        duration_s=args.duration if args.duration is not None else p.core.scenario.duration_s,
        counters=svc.counters,
        stop=svc.stop,
        udp=p.udp,
        nmea_out=p.nmea_out,
        max_lag_s=args.max_lag_s,
        progress_s=args.progress_s,
        spread=not args.burst,
    )
    svc.declare_alive("sim", _service_id(p.core.scenario.name))
    service.subscribe_commands()
    service.declare_publishers()
    if p.udp is not None:
        log.info("AIS also over UDP to %s:%d", *p.udp.target)
    service.run()


def _service_id(name: str) -> str:
    safe = "".join(ch if ch.isalnum() or ch in "_.-" else "_" for ch in name)[:64].lstrip(".-")
    return safe or "sim"
